# @package _global_
# The paper's real-world comparison on SemanticKITTI object centroids at 1.6 / 11.3 / 24 m
# (needs kitti_root=PATH to a SemanticKITTI copy holding sequences/).
name: kitti
methods: [identity, constant_motion, descriptor_match, icp_one_step, p2p_icp, naricp_p2pv2_plus, p2l_icp, naricp_p2l_plus,
          g_icp, naricp_gicp_plus]
datasets: [kitti_objects]
