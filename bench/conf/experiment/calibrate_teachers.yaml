# @package _global_
# Issue 12: the teachers' rows in the calibrated paper regime (reports/calibration.md) through the runner.
# The sweep over candidate protocols (frame, perturbation, object mode, node cap, synthetic ranges, teacher
# cut-off and G-ICP regulariser) that chose it, with each candidate's distance to the paper's Table I rows, is
# experiment=calibration (`bench calibrate`). The paper regime is two parts (bench/conf/protocol/):
#  * the data's protocol: synthetic `protocol: paper` (rotations <= 35 deg, overlap 0.9; variant synthetic-paper);
#    street_sim / kitti_objects `frame_protocol: paper` (aligned frame, source perturbed <= 5 deg, <= 1 m;
#    variants street_sim-paper@1.6 etc.);
#  * the teachers' settings on object centroids: a 6 m correspondence cut-off, and G-ICP's covariance regulariser
#    0.1 (the *_paper rows; the plain rows are the teachers as every other table runs them). On the synthetic
#    set the paper's rows are the plain teachers (no cut-off).
#   bench run experiment=calibrate_teachers preset=paper                     # synthetic + simulator (30 iterations)
#   bench run experiment=calibrate_teachers preset=paper 'datasets=[kitti_objects]' kitti_root=PATH \
#       '+data_overrides.kitti_objects={frame_protocol: paper, geometry_only: true, split: all}'
defaults:
  - /protocol/synthetic@data_overrides.synthetic: paper
  - /protocol/centroids@data_overrides.street_sim: paper
  - /protocol/teacher@method_variants.p2p_icp_paper: paper
  - /protocol/teacher@method_variants.p2l_icp_paper: paper
  - /protocol/g_icp@method_variants.g_icp_paper: paper
  - _self_
name: calibrate_teachers
methods: [identity, p2p_icp, p2l_icp, g_icp, p2p_icp_paper, p2l_icp_paper, g_icp_paper]
datasets: [synthetic, street_sim]
data_overrides:
  street_sim:
    profile: kitti00                          # the simulator calibrated on sequence 00 (section 4)
    sizes: {train: 1, val: 1, test: 128}      # teachers only: only test pairs are scored
method_variants:
  p2p_icp_paper: {base: p2p_icp}
  p2l_icp_paper: {base: p2l_icp}
  g_icp_paper: {base: g_icp}
