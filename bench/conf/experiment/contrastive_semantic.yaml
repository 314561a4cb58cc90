# @package _global_
# Paper Tables XV and XVI on the real semantic pairs (experiment=contrastive has the synthetic set and the simulator):
# the models of experiment=contrastive trained on the simulator fitted to the semantic objects of the paper's four
# sequences (street_sim profile semantic4; every _contrastive encoder too, on its objects) and tested on the real
# SemanticKITTI pairs of sequences 00, 02, 04 and 06 (SGPR's rules; split all: every pair is a test pair), as
# experiment=sim_to_real_semantic; every object keeps 32 of its points. The band is 1.6 m (the 40 labelled scans have
# 9 pairs about 11.3 m apart and none 24 m apart), where a model trains on the simulator's band of the same name. The
# root is those scans, in ../shared/data (run from the project's root); a full SemanticKITTI copy: kitti_root=PATH.
name: contrastive_semantic
methods: [naricp_p2pv1, naricp_p2pv1_contrastive, naricp_p2pv2, naricp_p2pv2_contrastive,
          naricp_p2l, naricp_p2l_contrastive, naricp_gicp, naricp_gicp_contrastive,
          naricp_p2pv1_plus, naricp_p2pv1_plus_contrastive, naricp_p2pv2_plus, naricp_p2pv2_plus_contrastive,
          naricp_p2l_plus, naricp_p2l_plus_contrastive, naricp_gicp_plus, naricp_gicp_plus_contrastive]
datasets: [kitti_objects]
train_data: street_sim
data_overrides:
  kitti_objects: {root: ../shared/data/semantickitti_paper, split: all, geometry_only: false,
                  sequences: ["00", "02", "04", "06"], stride: 1, object_points: 32, bands: {"11.3": null, "24": null}}
  street_sim: {profile: semantic4, object_points: 32, bands: {"11.3": null, "24": null}}
