# @package _global_
# P2-hints counterpart of naricp_claim. The "+" claim at CPU scale on the SIMULATED street (reports/naricp_claim.md): naricp_p2pv1_plus with the
# semantic one-hot classes as node features against its teacher p2p_icp (same 10 iterations, same test pairs),
# at 11.3 m only, where ICP from the identity barely moves. Other bands dropped (null) to keep it to one
# training; 32 nodes per scan (scans hold ~36 objects; a random subset is kept) so that it trains in minutes.
# Lost here (seed 0): 13.19 m / 6.22 deg against the teacher's 10.57 m / 6.46 deg (kept as the P2-hints counterpart).
# (Not `defaults: [naricp_claim]`: that would add naricp_claim's method_overrides.naricp_p2pv2_plus, which this
# suite does not run.)
defaults:
  - /bands@data_overrides.street_sim.bands: "11.3"
  - _self_
name: naricp_claim_p2pv1
methods: [identity, constant_motion, descriptor_match, icp_one_step, p2p_icp, naricp_p2pv1_plus]
datasets: [street_sim]
data_overrides:
  street_sim:
    fixed_nodes: {n: 32, mode: repeat}
method_overrides:
  naricp_p2pv1_plus: {use_features: true}
