# @package _global_
# The "+" claim at CPU scale on the SIMULATED street (reports/naricp_claim.md): naricp_p2pv2_plus with the
# semantic one-hot classes as node features against its teacher p2p_icp (same 10 iterations, same test pairs),
# at 11.3 m only, where ICP from the identity barely moves. Other bands dropped (null) to keep it to one
# training; 32 nodes per scan (scans hold ~36 objects; a random subset is kept) so that it trains in minutes.
# Won here (2-core CPU, seed 0, ~5 min): 3.28 m / 3.59 deg against the teacher's 10.57 m / 6.46 deg; read it with
# the constant-motion prior (0.39 m / 2.74 deg, the constant_motion row): see the report.
# Not robust: seed=1 gives 8.52 m / 6.50 deg against 11.01 m / 5.76 deg (RTE lower, RRE higher), seed=2 wins
# (5.13 m / 2.87 deg against 10.41 m / 5.82 deg), seed=3 loses both (13.04 m / 12.91 deg against 10.07 m / 5.86 deg).
defaults:
  - /bands@data_overrides.street_sim.bands: "11.3"
  - _self_
name: naricp_claim
methods: [identity, constant_motion, descriptor_match, icp_one_step, p2p_icp, naricp_p2pv2_plus]
datasets: [street_sim]
data_overrides:
  street_sim:
    fixed_nodes: {n: 32, mode: repeat}
method_overrides:
  naricp_p2pv2_plus: {use_features: true}
