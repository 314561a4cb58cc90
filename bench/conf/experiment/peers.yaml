# @package _global_
# Our teachers against the trusted implementations and KISS-ICP, from the identity.
name: peers
methods: [identity, constant_motion, descriptor_match, p2p_icp, o3d_p2p, p2l_icp, o3d_p2l, g_icp, o3d_gicp,
          kiss_icp]
datasets: [synthetic, street_sim]
