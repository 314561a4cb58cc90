# @package _global_
# Paper Tables X and runtime: learned termination (stop) against NAR-CLRS (last: as many steps as the teacher).
name: termination
methods: [identity, constant_motion, descriptor_match, p2p_icp, naricp_p2pv2, nar_clrs]
datasets: [synthetic]
