# @package _global_
# Paper "Ablation: teacher-forcing probability" (figure fig:ablation_teacher): NAR-P2Pv2 on the synthetic set
# trained with P_T = 0 (never fed the teacher's hints), 0.1 (the paper's choice, the default: naricp_p2pv2 itself),
# 0.5 and 1.0 (always fed them), compared by their per-step MSE^t distributions.
name: ablation_teacher_forcing
methods: [icp_one_step, p2p_icp, naricp_p2pv2_tf0, naricp_p2pv2, naricp_p2pv2_tf05, naricp_p2pv2_tf1]
datasets: [synthetic]
method_variants:
  naricp_p2pv2_tf0: {base: naricp_p2pv2, teacher_forcing: 0.0}
  naricp_p2pv2_tf05: {base: naricp_p2pv2, teacher_forcing: 0.5}
  naricp_p2pv2_tf1: {base: naricp_p2pv2, teacher_forcing: 1.0}
