# DGR (Choy et al. 2020), Deep Global Registration adapted to tens of points (bench/methods/dgr).
# Point-based k-NN features in FCGF's role (MinkowskiEngine unavailable), mutual matches (>= 10 or 10%), 6-D inlier
# net, weighted Procrustes + safeguard.
describe: {label: DGR, group: learned, order: 430}
hidden: 32                 # feature network width
blocks: 2                  # residual k-NN blocks
feat_out: 32               # FCGF's descriptor dimension
k: 16                      # neighbours per point (feature network)
inlier_hidden: 64
inlier_blocks: 2
inlier_k: 8                # neighbours in the 6-D correspondence space
pos_radius: 0.05           # normalised units (pair scale = mean RMS radius of the two clouds)
neg_radius: 0.1
pos_margin: 0.1            # FCGF's hardest-contrastive margins
neg_margin: 1.4
hn_samples: 0              # hardest-negative candidates per step (0: all)
inlier_threshold: 0.05     # a match is an inlier within this distance (normalised) of the GT-moved source
feature_weight: 1.0
inlier_weight: 1.0
transform_weight: 0.0      # DGR's loss on the final transform (through weighted Procrustes)
augment_rotation_deg: 30.0  # extra random source rotation per training pair (FCGF/DGR train with rotation augmentation)
min_matches: 10            # at least max(min_matches, ceil(min_fraction * n)) correspondences (the original: 200)
min_fraction: 0.1
few_matches: 10            # fewer selected matches: uniform fallback confidence
fallback_confidence: 0.5
clip_weight: 0.05          # inlier probabilities under this count 0 (DGR's weight clipping)
weight_floor: 1.0e-3       # added to every selected match's weight
safeguard_wsum: 2.0        # weight sum under this (or a degenerate solve): unweighted Procrustes over all matches
use_features: false
steps: 1000
batch_size: 8
lr: 1.0e-3
optimizer: adamw
weight_decay: 1.0e-4
schedule: cosine
grad_clip: 1.0
val_every: 250
checkpoint_every: 250
log_every: 10
presets:
  quick:
    steps: 1000
  paper:                   # FCGF-size feature network (~8M, FCGF: 8.75M), larger inlier network; a GPU job
    hidden: 512
    blocks: 5
    inlier_hidden: 256
    inlier_blocks: 6
    hn_samples: 50
    transform_weight: 1.0
    steps: 20000
    val_every: 1000
    checkpoint_every: 1000
