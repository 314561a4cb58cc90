# @package _global_
# One candidate of the calibration sweep on the synthetic set (experiment=calibration lists the candidates): the three
# teachers as the registry builds them (on the synthetic set the paper's rows are the plain teachers), point-to-plane
# also without its stability fallback, on the 64 test pairs at the paper preset (30 iterations). The ranges are the
# candidate's: +data_overrides.synthetic.rotation_max_deg=35 ...
defaults:
  - override /preset: paper
  - _self_
name: calibration_synthetic
methods: [p2p_icp, p2l_icp, g_icp, p2l_icp_open3d]
datasets: [synthetic]
data_overrides:
  synthetic:
    sizes: {train: 1, val: 1}                 # teachers only: only test pairs are scored (the paper preset's 64)
method_variants:
  p2l_icp_open3d: {base: p2l_icp, p2l_stability: null}
