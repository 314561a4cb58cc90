# @package _global_
# Sim-to-real (issue 12): the + NAR-*ICP models (and the constant-motion prior) trained on the simulator calibrated on
# SemanticKITTI sequence 00 (street_sim profile kitti00) only, tested on real scans that nothing trained on (every
# pair of the set is a test pair: split all), against the teachers on the same pairs. Per distance band, a model
# trains on the simulator's band of the same name. On the 31 scans of sequence 00 in ../shared/data:
#   bench run experiment=sim_to_real kitti_root=../shared/data/semantickitti
# (their labels cover three scans only, so objects are geometry-only: ground removed, Euclidean clusters).
name: sim_to_real
methods: [identity, constant_motion, icp_one_step, p2p_icp, p2l_icp, g_icp, naricp_p2pv1_plus, naricp_p2pv2_plus]
datasets: [kitti_objects]
train_data: street_sim
data_overrides:
  kitti_objects: {split: all, geometry_only: true, sequences: ["00"]}
  street_sim: {profile: kitti00}
