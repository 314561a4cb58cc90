# @package _global_
# Paper Tables II, VIII, IX: the "+" models, trained with the ground-truth step T+1, against their teachers.
name: ground_truth_step
methods: [identity, constant_motion, descriptor_match, icp_one_step, p2p_icp, naricp_p2pv1_plus, naricp_p2pv2_plus,
          p2l_icp, naricp_p2l_plus, g_icp, naricp_gicp_plus]
datasets: [synthetic, street_sim]
