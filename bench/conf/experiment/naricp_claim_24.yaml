# @package _global_
# As naricp_claim, at the 24 m band (reports/naricp_claim.md): naricp_p2pv2_plus with the semantic one-hot
# classes as node features against p2p_icp (same 10 iterations, same test pairs). SIMULATED street scenes.
# Won here (seed 0): 7.95 m / 5.86 deg against the teacher's 23.70 m / 6.65 deg; constant-motion prior 1.07 m / 5.28 deg.
name: naricp_claim_24
methods: [identity, constant_motion, descriptor_match, icp_one_step, p2p_icp, naricp_p2pv2_plus]
datasets: [street_sim]
data_overrides:
  street_sim:
    bands: {"1.6": null, "11.3": null}
    fixed_nodes: {n: 32, mode: repeat}
method_overrides:
  naricp_p2pv2_plus: {use_features: true}
