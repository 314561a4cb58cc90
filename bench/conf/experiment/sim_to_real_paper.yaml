# @package _global_
# Sim-to-real under the calibrated paper protocol (issue 12; reports/naricp_claim.md): sim_to_real's cells with both
# datasets in frame_protocol paper (aligned, source perturbed <= 5 deg, <= 1 m) and the paper regime's teacher settings
# (a 6 m cut-off; G-ICP epsilon 0.1; bench/conf/protocol/), for the teacher rows and the model's hints alike.
# naricp_p2pv2_plus trains on the calibrated simulator's band only and is tested on every pair of the real scans
# (split all); _robust is the same trained model read off with the robust Geman-McClure read-out (not in the paper;
# inference only, model_of), and kiss_icp is the classical robust-kernel control for it. On the 31 scans of
# sequence 00 in ../shared/data:
#   bench run experiment=sim_to_real_paper kitti_root=../shared/data/semantickitti
defaults:
  - sim_to_real
  - /protocol/centroids@data_overrides.kitti_objects: paper
  - /protocol/centroids@data_overrides.street_sim: paper
  - /protocol/teacher@method_overrides.p2p_icp: paper
  - /protocol/teacher@method_overrides.p2l_icp: paper
  - /protocol/g_icp@method_overrides.g_icp: paper
  - /protocol/teacher@method_overrides.naricp_p2pv2_plus: paper
  - /protocol/teacher@method_variants.naricp_p2pv2_plus_robust: paper
  - _self_
name: sim_to_real_paper
methods: [identity, constant_motion, icp_one_step, p2p_icp, p2l_icp, g_icp, kiss_icp, naricp_p2pv2_plus, naricp_p2pv2_plus_robust]
data_overrides:
  # stride 1: every scan of the 31 (29 / 21 / 7 test pairs); nothing trains on them, so the quick preset's stride 5 saves nothing
  kitti_objects: {stride: 1}
method_variants:
  naricp_p2pv2_plus_robust: {base: naricp_p2pv2_plus, readout: geman_mcclure, model_of: naricp_p2pv2_plus}
