# @package _global_
# Issue 11 item 4 on the synthetic set (reports/naricp_claim.md, "Both graphs"): the two `+` variants with the
# paper's inputs (xyz) on CLRS's full graph (the default), on the bipartite graph (graph: bipartite, a departure
# kept as an ablation), and each with the descriptor options (not in the paper), beside their teacher p2p_icp
# (same 10 iterations, same test pairs) and the floors. The data of naricp_claim_synthetic: 32 points, rotations
# up to 90 deg (the 45-deg set: +data_overrides.synthetic.rotation_max_deg=45), translations up to 10 m.
# Eight trainings; run at seeds 0-2 (seed=S), or name the rows wanted with methods=[...].
name: naricp_claim_graphs_synthetic
methods: [identity, constant_motion, descriptor_match, icp_one_step, p2p_icp,
          naricp_p2pv2_plus, naricp_p2pv2_plus_desc, naricp_p2pv2_plus_bip, naricp_p2pv2_plus_bip_desc,
          naricp_p2pv1_plus, naricp_p2pv1_plus_desc, naricp_p2pv1_plus_bip, naricp_p2pv1_plus_bip_desc]
datasets: [synthetic]
data_overrides:
  synthetic:
    num_points: 32
    rotation_max_deg: 90.0
method_variants:
  naricp_p2pv2_plus_desc: {base: naricp_p2pv2_plus, descriptor_k: 8, descriptor_edges: true}
  naricp_p2pv2_plus_bip: {base: naricp_p2pv2_plus, graph: bipartite}
  naricp_p2pv2_plus_bip_desc: {base: naricp_p2pv2_plus, graph: bipartite, descriptor_k: 8, descriptor_edges: true}
  naricp_p2pv1_plus_desc: {base: naricp_p2pv1_plus, descriptor_k: 8, descriptor_edges: true}
  naricp_p2pv1_plus_bip: {base: naricp_p2pv1_plus, graph: bipartite}
  naricp_p2pv1_plus_bip_desc: {base: naricp_p2pv1_plus, graph: bipartite, descriptor_k: 8, descriptor_edges: true}
