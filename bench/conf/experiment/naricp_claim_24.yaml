# @package _global_
# As naricp_claim, at the 24 m band (reports/naricp_claim.md): naricp_p2pv2_plus with the semantic one-hot
# classes as node features against p2p_icp (same 10 iterations, same test pairs). SIMULATED street scenes.
methods: [p2p_icp, naricp_p2pv2_plus]
datasets: [street_sim]
data_overrides:
  street_sim:
    bands: {"1.6": null, "11.3": null}
    fixed_nodes: {n: 32, mode: repeat}
method_overrides:
  naricp_p2pv2_plus: {use_features: true}
