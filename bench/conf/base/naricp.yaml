# Shared by every NAR-*ICP variant (bench/conf/method/naricp_*.yaml, nar_clrs.yaml: `include: base/naricp.yaml`).
# Teacher, model and training keys: see NARICP's docstring (bench/methods/naricp/method.py).
describe: {group: nar}   # how tables show a method (bench.config.Description); each variant adds its label and order
max_iterations: 15
tolerance: 1.0e-10
direction: tgt_to_src
max_correspondence_distance: null   # the teacher's cut-off (metres; null: none, the paper's); the calibrated paper regime uses 6 (reports/calibration.md)
gicp_epsilon: null        # G-ICP teacher's covariance regulariser (null: TeacherConfig's 1e-3, Open3D's); the paper regime uses 0.1 on centroids
hidden: 64
processor: triplet_mpnn   # triplet_mpnn | mpnn | pgn | gat | gatv2 (the paper's ablation)
triplet_fts: 8
use_ln: true
aggregation: max          # node-message reduction: max (CLRS, the paper) | mean (ablation)
graph: full               # full (CLRS's triplet_mpnn graph: every node receives from every node, triplets over all) | bipartite (messages across the clouds only; a departure)
# stop flag: categorical (CE over stop / go: the paper's probe table, where stop is a 2-class graph probe) | mask
# (weighted BCE, the paper's termination paragraph: "a separate mask probe"; the default before issue 25, when with
# the learner's other defaults it stopped early at all three seeds measured, reports/learner.md)
stop_loss: categorical
use_pos: false            # CLRS node positions; off: the synthetic builder keeps target order = source order, so index positions would leak the correspondences
adj_decoder: pointer      # pointer (softmax over sources per target) | mask (sigmoids)
# The learner (issue 25, reports/learner.md): with the settings before them (additive, span, regressed) a quick model
# copied its input correspondences (every final correspondence the initial nearest neighbour: one ICP step) because
# its regressed moved source was worse than not moving at all. These three close that:
pointer_head: clrs        # clrs (CLRS's node-pointer decoder, w.max(p1(h_a), p2(h_b) + p3(e_ab))) | additive (l1(h_a) + l2(h_b) + l3(e_ab): node terms cancel in the softmax)
pdist_unit: nn            # nn (the current source-target distances over the pair's mean initial nearest-neighbour distance; not in the paper or CLRS) | span (min-max units, as the coordinates)
hint_positions: procrustes # procrustes (the moved source fitted by weighted SVD through the step's decoded correspondences; not in the paper or CLRS) | regressed (the paper's scalar node probe)
adj_loss: weighted_bce    # weighted_bce (the paper's mask loss on the pointer) | ce (CLRS's pointer loss)
hint_repred_mode: detach  # detach | soft (CLRS's default: gradients through the fed-back hints)
msg_passing_steps: 1      # processor rounds per hint step (CLRS's nb_msg_passing_steps)
graph_alpha: null         # MSE scale of the error/iteration probes; null: alpha, the paper's one alpha
zero_init_offsets: false  # regressed positions only: start the offset decoder at zero (no move)
residual_positions: true
descriptor_k: 0            # > 0: rotation-invariant shape descriptors (centroid + k-NN distances) as input node probes (not in the paper)
descriptor_edges: false   # with descriptor_k > 0: their per-edge differences |d_i - d_j| as a static edge probe (not in the paper)
# out_positions: pointer (the final moved source read off the final correspondences, then the SVD; not in the paper) |
# offset (regressed, the paper's output probe). Pointer for every variant since 2026-12-17: with the regressed output
# a quick model ends worse than the identity, + models (issue 11 item 5) and the others alike: NAR-P2Pv2 on the 32-point
# synthetic set 12.41 m / 23.54 deg with offset, 4.12 / 14.17 with pointer, identity 7.50 / 23.52 (reports/paper.md)
out_positions: pointer
# readout: how T is read off the final positions. procrustes (the paper's weighted SVD) | geman_mcclure | cauchy
# (robust IRLS with scale readout_sigma_m metres, not in the paper: nodes moved onto no counterpart stop pulling the
# fit; reports/naricp_claim.md). Inference only: a variant that changes just these reuses the trained model.
readout: procrustes
readout_sigma_m: 1.0
# MSE scale (the paper's alpha, its value unstated; CLRS's plain MSE is 1). 100 before issue 25, when the moved source
# was regressed; with it fitted through the correspondences, 1 is better at every seed measured (reports/learner.md)
alpha: 1.0
teacher_forcing: 0.1       # P_T
lr: 1.0e-3
batch_size: 8
grad_clip: 1.0
use_features: false
presets:
  quick:
    hidden: 32
    max_iterations: 10
    steps: 400
    val_every: 200
    checkpoint_every: 200
  paper:
    hidden: 256
    grad_checkpoint: true   # 61 steps x (8, 64, 64, 256) activations: recompute per step instead of holding all
    max_iterations: 30
    steps: 10000
    val_every: 500
    checkpoint_every: 500
