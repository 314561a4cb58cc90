# @package _global_
# Paper "Ablation: hint configuration" (table tab:ablation_hints): NAR-P2P on the synthetic set with the hints
# P2 (the phase-2 output only: naricp_p2pv1), P12 (both phases: naricp_p2pv2), P1I (the correspondence search's
# intermediate steps) and P1I2 (those and the phase-2 output). P1I and P1I2 run 5 and 6 processor steps per ICP
# iteration (P12: 2), so they cost 2.5-3x as much to train.
name: ablation_hints
methods: [icp_one_step, p2p_icp, naricp_p2pv1, naricp_p2pv2, naricp_p2p_p1i, naricp_p2p_p1i2]
datasets: [synthetic]
method_variants:
  naricp_p2p_p1i: {base: naricp_p2pv2, hints: P1I}
  naricp_p2p_p1i2: {base: naricp_p2pv2, hints: P1I2}
