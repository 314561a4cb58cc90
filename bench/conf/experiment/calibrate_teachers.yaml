# @package _global_
# Issue 12: the teachers' rows in the calibrated "paper" frame protocol beside the realistic one.
# The sweep over candidate protocols (frame, perturbation, object mode, node cap, synthetic ranges) that chose
# it, with each candidate's distance to the paper's Table I rows, is `python -m bench.data.calibrate`
# (reports/calibration.md). This suite reruns the chosen protocol through the runner:
#   bench run experiment=calibrate_teachers                                  # simulator + synthetic
#   bench run experiment=calibrate_teachers 'datasets=[kitti_objects]' kitti_root=PATH \
#       '+data_overrides.kitti_objects={frame_protocol: paper, geometry_only: true, split: all}'
# Tables name the protocol: the variants are street_sim-paper@1.6 etc. (the realistic ones keep their names).
name: calibrate_teachers
methods: [identity, p2p_icp, p2l_icp, g_icp]
datasets: [synthetic, street_sim]
data_overrides:
  street_sim: {frame_protocol: paper}
