# @package _global_
# Sim-to-real with semantics (issue 26 item 4): the + NAR-*ICP models (coordinates plus the one-hot class feature, as
# the paper trains them on real data) and the five learned baselines, trained on the simulator fitted to the semantic
# objects of the paper's four sequences (street_sim profile semantic4) and nothing else, then tested on the real
# semantic pairs of sequences 00, 02, 04 and 06 (SGPR's rules; split all: every pair is a test pair; stride 1: every
# scan), beside the teachers, the floors, KISS-ICP and Open3D on the same pairs. Per distance band a model trains on
# the simulator's band of the same name; a band the real scans have no pair in is reported and left out (frames 0-9 of
# ../shared/data/semantickitti_paper have none 24 m apart). On the labelled frames in ../shared/data:
#   bench run experiment=sim_to_real_semantic kitti_root=../shared/data/semantickitti_paper
# On a full SemanticKITTI copy: kitti_root=/data/SemanticKITTI/dataset (every band, 4 x ~1100-4500 scans).
name: sim_to_real_semantic
methods: [identity, constant_motion, descriptor_match, icp_one_step, p2p_icp, p2l_icp, g_icp, kiss_icp, o3d_p2p,
          o3d_p2l, o3d_gicp, dcp, difficp, dgr, geotransformer_lite, predator_lite, naricp_p2pv1_plus, naricp_p2pv2_plus,
          naricp_p2l_plus, naricp_gicp_plus]
datasets: [kitti_objects]
train_data: street_sim
data_overrides:
  kitti_objects: {split: all, geometry_only: false, sequences: ["00", "02", "04", "06"], stride: 1}
  street_sim: {profile: semantic4}
