# @package _global_
# Issue 25's learner ablation through the runner (MLflow): NAR-P2Pv1 on 16 + 16 synthetic points, 200 steps at the
# quick preset's size (hidden 32, batch 8), one learner setting at a time against the settings before issue 25
# (`before`: the additive correspondence decoder, pdist in span units, the regressed moved source) and against the
# defaults since (naricp_p2pv1 itself), beside the floors. reports/learner.md holds the same rows measured with
# scripts/learner_probe.py (which also scores the final correspondences against the teacher's); run three seeds with
#   bench run experiment=learner_ablation -m seed=0,1,2
# Setting names: CLRS's where CLRS has the setting (pointer_head: clrs, adj_loss: ce, hint_repred_mode: soft,
# msg_passing_steps, alpha 1), the paper's where it has it (stop_loss: mask, alpha 100); pdist_unit, graph_alpha,
# zero_init_offsets and hint_positions are in neither.
name: learner_ablation
methods: [identity, icp_one_step, p2p_icp, nar_before, nar_before_clrs_pointer, nar_before_ce, nar_before_soft,
          nar_before_alpha1, nar_before_msg2, nar_before_mean, nar_before_pdist_nn, nar_before_graph_alpha1,
          nar_before_zero_offsets, nar_before_procrustes, naricp_p2pv1, nar_stop_categorical, nar_alpha1, nar_ce,
          nar_soft, nar_msg2, nar_last]
datasets: [synthetic]
data_overrides:
  synthetic:
    num_points: 16
method_overrides:
  naricp_p2pv1: {steps: 200}
method_variants:
  nar_before: {base: naricp_p2pv1, steps: 200, pointer_head: additive, pdist_unit: span, hint_positions: regressed}
  nar_before_clrs_pointer: {base: naricp_p2pv1, steps: 200, pointer_head: clrs, pdist_unit: span, hint_positions: regressed}
  nar_before_ce: {base: naricp_p2pv1, steps: 200, pointer_head: additive, pdist_unit: span, hint_positions: regressed, adj_loss: ce}
  nar_before_soft: {base: naricp_p2pv1, steps: 200, pointer_head: additive, pdist_unit: span, hint_positions: regressed, hint_repred_mode: soft}
  nar_before_alpha1: {base: naricp_p2pv1, steps: 200, pointer_head: additive, pdist_unit: span, hint_positions: regressed, alpha: 1.0}
  nar_before_msg2: {base: naricp_p2pv1, steps: 200, pointer_head: additive, pdist_unit: span, hint_positions: regressed, msg_passing_steps: 2}
  nar_before_mean: {base: naricp_p2pv1, steps: 200, pointer_head: additive, pdist_unit: span, hint_positions: regressed, aggregation: mean}
  nar_before_pdist_nn: {base: naricp_p2pv1, steps: 200, pointer_head: additive, pdist_unit: nn, hint_positions: regressed}
  nar_before_graph_alpha1: {base: naricp_p2pv1, steps: 200, pointer_head: additive, pdist_unit: span, hint_positions: regressed, graph_alpha: 1.0}
  nar_before_zero_offsets: {base: naricp_p2pv1, steps: 200, pointer_head: additive, pdist_unit: span, hint_positions: regressed, zero_init_offsets: true}
  nar_before_procrustes: {base: naricp_p2pv1, steps: 200, pointer_head: additive, pdist_unit: span, hint_positions: procrustes}
  nar_stop_categorical: {base: naricp_p2pv1, steps: 200, stop_loss: categorical}
  nar_alpha1: {base: naricp_p2pv1, steps: 200, alpha: 1.0}
  nar_ce: {base: naricp_p2pv1, steps: 200, adj_loss: ce}
  nar_soft: {base: naricp_p2pv1, steps: 200, hint_repred_mode: soft}
  nar_msg2: {base: naricp_p2pv1, steps: 200, msg_passing_steps: 2}
  nar_last: {base: naricp_p2pv1, steps: 200, termination: false}
