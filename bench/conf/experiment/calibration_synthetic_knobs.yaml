# @package _global_
# The synthetic set's knob left (reports/calibration.md, "The knobs left"): G-ICP's covariance regulariser (epsN:
# N / 1000), beside the plain teachers; experiment=calibration runs it over the points per cloud x the rotation range.
defaults:
  - calibration_synthetic
  - _self_
name: calibration_synthetic_knobs
methods: [p2p_icp, p2l_icp, g_icp, g_icp_eps10, g_icp_eps100]
method_variants:
  g_icp_eps10: {base: g_icp, gicp_epsilon: 0.01}
  g_icp_eps100: {base: g_icp, gicp_epsilon: 0.1}
