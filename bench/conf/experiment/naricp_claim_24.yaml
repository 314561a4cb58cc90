# @package _global_
# As naricp_claim, at the 24 m band (reports/naricp_claim.md): naricp_p2pv2_plus with the semantic one-hot
# classes as node features against p2p_icp (same 10 iterations, same test pairs). SIMULATED street scenes.
# Won here (seed 0): 7.95 m / 5.86 deg against the teacher's 23.70 m / 6.65 deg; constant-motion prior 1.07 m / 5.28 deg.
defaults:
  - naricp_claim
  - override /bands@data_overrides.street_sim.bands: "24"
  - _self_
name: naricp_claim_24
