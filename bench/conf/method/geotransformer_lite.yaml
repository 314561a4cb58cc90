# GeoTransformer adapted to object centroids as the paper's "Learned Baselines" says (bench/methods/geotransformer_lite).
# Every point a superpoint, direct point-to-point matching.
# Base keys = the paper preset's model; `presets.quick` shrinks it to a few CPU minutes.
describe: {label: 'GeoTransformer (lite)', group: learned, order: 400}
# model
backbone_hidden: 64          # 3-layer linear encoder (LN, ReLU, dropout): hidden / output widths (paper: 64/256)
backbone_out: 256
hidden: 128                  # transformer width (paper: 128/256 = hidden/output)
out_dim: 256
num_heads: 8
blocks: 8                    # alternating self (geometric RPE) / cross blocks, self first
sigma_d: 3.0                 # distance temperature, in units of each cloud's RMS radius (embed_units: normalised)
sigma_a: 8.0                 # angle temperature in DEGREES (the paper's 8; the original GeoTransformer: 15 deg)
angle_k: 5                   # angular neighbours (paper: 5; original: 3)
embed_units: normalised      # normalised (the clouds the network sees) | metres (the original's unit)
dropout: 0.1                 # encoder dropout
sinkhorn_iterations: 100     # as the original
# loss: overlap-aware circle loss (features) + NLL of the GT assignment under the Sinkhorn plan
circle_weight: 1.0
matching_weight: 1.0
positive_radius_m: 1.0       # GT correspondence radius (moved source to target), metres
negative_radius_m: 2.0       # circle-loss negatives: pairs farther apart than this
pos_margin: 0.1              # the original's margins (= optimal values) and log scale
neg_margin: 1.4
log_scale: 24.0
# inference: mutual best matches of the plan, confidence >= threshold, weighted Procrustes,
# local-to-global refinement, proximity fallback under min_matches
confidence_threshold: 0.05
mutual: true
min_matches: 3
acceptance_radius_m: 1.0
refine_steps: 5
fallback_steps: 5
svd_reg: 1.0e-6              # Tikhonov regulariser of the Procrustes cross-covariance (relative)
use_features: false
# training (the paper's: lr 1e-6, weight decay 1e-4, grad clip 0.5, 300 epochs)
optimizer: adam                # as the original GeoTransformer (torch.optim.Adam with L2 weight decay)
lr: 1.0e-6
weight_decay: 1.0e-4
grad_clip: 0.5
batch_size: 8
schedule: constant
steps: 1000
val_every: 100
checkpoint_every: 100
presets:
  quick:
    # small model; lr 1e-3, NOT the paper's 1e-6: at 1e-6 nothing is learned in a few hundred CPU steps
    backbone_hidden: 32
    backbone_out: 64
    hidden: 64
    out_dim: 64
    num_heads: 4
    blocks: 4
    dropout: 0.0
    lr: 1.0e-3
    schedule: cosine
    grad_clip: 1.0
    steps: 200
    val_every: 100
    checkpoint_every: 100
  paper:
    epochs: 300              # over the training split (steps ignored); a GPU job
    val_every: 500
    checkpoint_every: 500
