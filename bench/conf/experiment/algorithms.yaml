# @package _global_
# Paper Tables I, III, VI, VII: each algorithm (teacher) against its neural execution, RTE/RRE^GT and ^T,
# MSE^T and correspondence scores. Synthetic, and the street simulator as the CPU stand-in for KITTI
# (datasets=[synthetic,kitti_objects] kitti_root=PATH for the real thing).
name: algorithms
methods: [identity, constant_motion, descriptor_match, icp_one_step, p2p_icp, naricp_p2pv1, naricp_p2pv2, p2l_icp,
          naricp_p2l, g_icp, naricp_gicp]
datasets: [synthetic, street_sim]
