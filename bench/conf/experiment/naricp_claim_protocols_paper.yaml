# @package _global_
# Issue 12: the `+` claim under the calibrated paper protocol (reports/calibration.md): both scans in the target's
# frame, the source perturbed by at most 5 deg and 1 m (frame_protocol: paper; variant street_sim-kitti00-paper@11.3),
# and the paper regime's teacher settings, a 6 m correspondence cut-off, for the teacher row and the model's hints
# alike (bench/conf/protocol/). Otherwise naricp_claim_protocols (its realistic twin): run both at seeds 0-2.
defaults:
  - naricp_claim_protocols
  - /protocol/centroids@data_overrides.street_sim: paper
  - /protocol/teacher@method_overrides.p2p_icp: paper
  - /protocol/teacher@method_overrides.naricp_p2pv2_plus: paper
  - /protocol/teacher@method_variants.naricp_p2pv2_plus_robust: paper
  - /protocol/teacher@method_variants.naricp_p2pv2_plus_offset: paper
  - /protocol/teacher@method_variants.naricp_p2pv2_plus_offset_robust: paper
  - _self_
name: naricp_claim_protocols_paper
# _robust: the same trained model read off with the robust Geman-McClure read-out (readout: geman_mcclure, sigma
# 1 m; not in the paper; inference only, one training serves both); _offset: the paper's regressed output probe
# (out_positions: offset), with and without the robust read-out. Two trainings per seed.
methods: [identity, constant_motion, icp_one_step, p2p_icp, naricp_p2pv2_plus, naricp_p2pv2_plus_robust, naricp_p2pv2_plus_offset,
          naricp_p2pv2_plus_offset_robust]
method_variants:
  naricp_p2pv2_plus_offset: {base: naricp_p2pv2_plus, use_features: true, out_positions: offset}
  naricp_p2pv2_plus_offset_robust: {base: naricp_p2pv2_plus, use_features: true, out_positions: offset,
                                    readout: geman_mcclure, model_of: naricp_p2pv2_plus_offset}
