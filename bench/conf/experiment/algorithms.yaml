# @package _global_
# Paper Tables I, III, VI, VII: each algorithm (teacher) against its neural execution, RTE/RRE^GT and ^T,
# MSE^T and correspondence scores. Synthetic, and the street simulator as the CPU stand-in for KITTI
# (datasets=[synthetic,kitti_objects] kitti_root=PATH for the real thing). nar_clrs_reference, CLRS's own learner on
# the P2P trajectories, is the reference learner, as Open3D is the reference ICP (needs the clrs extra; without it
# its cells fail at once with the install line).
name: algorithms
methods: [identity, constant_motion, descriptor_match, icp_one_step, p2p_icp, naricp_p2pv1, naricp_p2pv2, p2l_icp,
          naricp_p2l, g_icp, naricp_gicp, nar_clrs_reference]
datasets: [synthetic, street_sim]
