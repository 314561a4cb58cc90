# @package _global_
# Issue 11 item 4 on the SIMULATED street (reports/naricp_claim.md, "Both graphs"): naricp_p2pv2_plus with the
# paper's inputs (xyz and the semantic one-hot class, use_features) on CLRS's full graph (the default), against
# the same model on the bipartite graph (graph: bipartite, a departure kept as an ablation) and each with the
# descriptor options (not in the paper), at 11.3 m and 24 m, beside the teacher p2p_icp (same 10 iterations,
# same test pairs), the identity and the constant-motion prior. As naricp_claim / naricp_claim_24: 32 nodes per
# scan, legacy street profile. Four trainings per band; run it at seeds 0-3 (seed=S).
defaults:
  - naricp_claim
  - override /bands@data_overrides.street_sim.bands: "11.3_24"
  - _self_
name: naricp_claim_graphs
methods: [identity, constant_motion, descriptor_match, icp_one_step, p2p_icp, naricp_p2pv2_plus, naricp_p2pv2_plus_desc,
          naricp_p2pv2_plus_bip, naricp_p2pv2_plus_bip_desc]
method_variants:
  naricp_p2pv2_plus_desc: {base: naricp_p2pv2_plus, use_features: true, descriptor_k: 8, descriptor_edges: true}
  naricp_p2pv2_plus_bip: {base: naricp_p2pv2_plus, use_features: true, graph: bipartite}
  naricp_p2pv2_plus_bip_desc: {base: naricp_p2pv2_plus, use_features: true, graph: bipartite, descriptor_k: 8,
                               descriptor_edges: true}
