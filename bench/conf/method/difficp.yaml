# DiffICP, the paper's one-pass differentiable ICP: MLP features, softmax matching, weighted SVD (bench/methods/difficp).
describe: {label: DiffICP, group: learned, order: 420}
hidden: 64               # MLP widths hidden / 2*hidden: the paper's 64 / 128
k: 8                     # neighbours of the k-NN channels
inputs: xyz+dist+knn+rel # channel groups joined by +: xyz dist knn mean cov rel (bench/methods/difficp/inputs.py)
global_feat: false       # true: the head also sees the cloud's max-pooled feature
temperature: 0.1         # initial softmax temperature (learned)
learn_temperature: true
consistency_sigma: 0.1   # pairwise-length consistency as confidence evidence (pair-scale units); 0: off
bce_weight: 0.05         # loss = MSE(moved source, normalised units) + bce_weight * BCE(correspondences)
corr_gate_m: 1.0         # ground-truth correspondences further apart than this after T_gt are dropped; null: keep all
augment_rotation_deg: 10.0  # training: the source turned about its centroid by up to this angle
augment_drop: 0.1       # training: each real point masked out with this probability
use_features: false
optimizer: adam
lr: 1.0e-3
weight_decay: 1.0e-4
schedule: constant
grad_clip: 1.0
batch_size: 8
steps: 5000
val_every: 1000
checkpoint_every: 1000
presets:
  quick:
    steps: 5000
  paper:
    steps: 20000
