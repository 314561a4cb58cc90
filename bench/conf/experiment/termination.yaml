# @package _global_
# Paper Tables "terminations" and "time": each NAR model with its learned termination (stop) against its twin
# without it (last: NAR-CLRS, as many processor steps as the teacher's trajectory), and the algorithms' runtime and
# steps beside both. nar_clrs is NAR-P2Pv2's last twin.
name: termination
methods: [identity, constant_motion, descriptor_match, icp_one_step, p2p_icp, naricp_p2pv1, naricp_p2pv1_last, naricp_p2pv2,
          nar_clrs, p2l_icp, naricp_p2l, naricp_p2l_last, g_icp, naricp_gicp, naricp_gicp_last]
datasets: [synthetic, street_sim]
method_variants:
  naricp_p2pv1_last: {base: naricp_p2pv1, termination: false}
  naricp_p2l_last: {base: naricp_p2l, termination: false}
  naricp_gicp_last: {base: naricp_gicp, termination: false}
