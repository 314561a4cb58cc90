# Shared by the contrastive NAR-*ICP variants (bench/conf/method/naricp_*_contrastive.yaml: `include:
# [method/<coordinate model>.yaml, base/contrastive.yaml]`): the paper's integration experiment. Each node's input is
# the embedding of its object's points by a SimCLR-trained EdgeConv encoder (bench/methods/contrastive/), trained
# first on the training split's objects; the teacher runs on the centroids as for the coordinate model.
# Needs datasets with object points: +data_overrides.<dataset>.object_points=32.
describe: {group: nar}
use_coords: false              # the embeddings alone are the input nodes (the paper); true: coordinates as well
contrastive_dim: 32            # embedding width (the NAR model's node features)
contrastive_channels: [32, 32, 64]   # EdgeConv widths
contrastive_k: 8               # neighbours of each point in its object
contrastive_proj_dim: 32       # SimCLR projection head
contrastive_temperature: 0.2   # NT-Xent
contrastive_batch_size: 64     # objects a step (two views each)
contrastive_lr: 1.0e-3
contrastive_weight_decay: 1.0e-4
contrastive_yaw: true          # views: a turn about z, uniform in [0, 360) deg
contrastive_tilt_deg: 5.0      # ... a tilt about a random horizontal axis, up to this
contrastive_jitter_m: 0.01     # ... Gaussian jitter (clipped at 3 sigma)
contrastive_drop: 0.2          # ... each point dropped with this probability (replaced by a kept one)
contrastive_scale_lo: 0.9      # ... isotropic scale, uniform in [lo, hi]
contrastive_scale_hi: 1.1
contrastive_finetune: false    # false: the encoder is frozen after its own training; true: trained on with NAR-*ICP
presets:
  quick:
    contrastive_steps: 300     # ~2 min on one CPU thread
  paper:
    contrastive_dim: 64
    contrastive_channels: [64, 64, 128]
    contrastive_k: 16
    contrastive_proj_dim: 64
    contrastive_batch_size: 256
    contrastive_steps: 5000
