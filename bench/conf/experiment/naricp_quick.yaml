# @package _global_
# The NAR-*ICP quick study on this CPU (reports/naricp.md): variants trained on the synthetic set at rotations up
# to 90 deg, against their teacher on the same test pairs (RTE/RRE^GT, ^T, MSE^T, steps, per-step MSE^t). nar_clrs
# is NAR-P2Pv2 run for the teacher's trajectory length ("last"); here it trains its own weights in its own cell.
# One option of the study at a time, e.g.:
#   bench run experiment=naricp_quick '+method_overrides.naricp_p2pv2_plus.stop_loss=categorical'
#   bench run experiment=naricp_quick '+data_overrides.synthetic.shuffle_targets=true'   (the index-leak check)
#   bench run experiment=naricp_quick 'methods=[p2p_icp,naricp_p2pv2]' data_overrides.synthetic.rotation_max_deg=10.0
name: naricp_quick
methods: [identity, constant_motion, descriptor_match, icp_one_step, p2p_icp, naricp_p2pv2_plus, naricp_p2pv1_plus, naricp_p2pv2,
          nar_clrs]
datasets: [synthetic]
data_overrides:
  synthetic:
    num_points: 32
    rotation_max_deg: 90.0
    translation_max_m: 10.0
    sizes: {train: 512, val: 32, test: 64}
