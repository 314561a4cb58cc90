# @package _global_
# Issue 12: the `+` claim under the realistic protocol (each scan in its own sensor frame, ICP from the identity),
# the twin of naricp_claim_protocols_paper (the calibrated paper protocol and teacher settings). The calibrated
# simulator (street_sim profile kitti00, reports/calibration.md section 4) at 11.3 m, 32 nodes per scan (a random
# subset of the ~62 objects, as naricp_claim), naricp_p2pv2_plus with the paper's inputs (xyz and the semantic
# one-hot class) against its teacher p2p_icp (same 10 iterations, same test pairs), the identity and the
# constant-motion prior. Run at seeds 0-2 (seed=S); reports/naricp_claim.md, "The `+` claim under the realistic and the paper protocol".
defaults:
  - naricp_claim
  - _self_
name: naricp_claim_protocols
# naricp_p2pv2_plus_robust: the same trained model (readout is inference only, one training serves both), its
# transform read off with the robust Geman-McClure read-out (readout: geman_mcclure, sigma 1 m; not in the paper).
methods: [identity, constant_motion, icp_one_step, p2p_icp, naricp_p2pv2_plus, naricp_p2pv2_plus_robust]
data_overrides:
  street_sim:
    profile: kitti00
method_variants:
  naricp_p2pv2_plus_robust: {base: naricp_p2pv2_plus, use_features: true, readout: geman_mcclure,
                             model_of: naricp_p2pv2_plus}
