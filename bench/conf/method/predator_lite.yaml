# Predator (Huang et al. 2021) adapted to tens of points (bench/methods/predator_lite).
# KPFCNN encoder without subsampling, overlap-attention GNN (self, cross, self), overlap + saliency scores, circle + BCE losses with
# closest-match labels; inference: overlap*saliency sampling, mutual descriptor matches, weighted Procrustes + IRLS
# (in place of RANSAC).
describe: {label: 'Predator (lite)', group: learned, order: 410}
hidden: 32                 # first KPFCNN width (doubles per stage)
stages: 2
blocks: 1                  # resnetb blocks after each "strided" one (original: 2)
gnn_dim: 64
out_dim: 32                # final descriptor (paper: 32)
gnn_layers: [self, cross, self]
gnn_k: 10
heads: 4
num_kernel: 15
kp_ratio: 0.6              # kernel sphere radius / neighbourhood radius
sigma_ratio: 0.5           # kernel point influence / neighbourhood radius
radius_mult: 2.5           # neighbourhood radius = radius_mult x median nearest-neighbour spacing
radius_growth: 2.0         # per stage (the original's subsampling doubled it)
norm: batch                # batch (KPConv's, masked) | instance (masked, per cloud)
w_circle: 1.0
w_overlap: 1.0
w_saliency: 1.0
log_scale: 24.0
pos_margin: 0.1
neg_margin: 1.4
pos_optimal: 0.1
neg_optimal: 1.4
safe_ratio: 0.25           # negatives lie beyond the closest match + safe_ratio x spacing
augment_rotation_deg: 20.0  # training: the source turned about its centroid by up to this (Predator's augmentation)
augment_rotation_axis: any  # any | z
augment_noise: 0.0         # training jitter, x the point spacing
augment_drop: 0.15         # training: each real point masked out with this probability (missed detections)
num_samples: 256           # points sampled by overlap*saliency; clouds with fewer keep every point
matching: mutual           # mutual | both
score_power: 0.5           # correspondence weight = (overlap*saliency of both points) ** score_power (0: uniform)
robust_iters: 5
robust_min_ratio: 0.05
use_features: false
# Predator's optimiser: SGD, momentum 0.98; lr 0.01 (the paper)
optimizer: sgd
lr: 1.0e-2
momentum: 0.98
weight_decay: 1.0e-6
schedule: cosine
grad_clip: 1.0
batch_size: 8
steps: 600
val_every: 200
checkpoint_every: 200
presets:
  quick:
    steps: 600               # ~100 s of one CPU core
  paper:
    hidden: 256
    stages: 4
    blocks: 1              # 22.5M parameters (paper: 22.8M)
    gnn_dim: 256
    out_dim: 32
    steps: 20000
    val_every: 1000
    checkpoint_every: 1000
