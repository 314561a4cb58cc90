# DCP (Wang & Solomon 2019), DCP-v2 as the NAR-*ICP paper adapts it (bench/methods/dcp/method.py).
# Keys marked "not in DCP" are this adaptation's, measured on street_sim@10 (reports/baselines/dcp.md).
describe: {label: DCP, group: learned, order: 440}
hidden: 512                  # emb_dims: DGCNN output and Transformer width
channels: [64, 64, 128, 256] # EdgeConv widths (DCP's DGCNN)
k: 20                        # neighbours at most; each cloud uses min(k, real points - 1)
n_blocks: 1
n_heads: 4
ff_dims: 1024
iterations: 5                # circular passes on the progressively moved source
detach: true                 # not in DCP: stop gradients through the earlier passes' estimate (measured: equal within noise)
weighting: confidence        # not in DCP: learned per-point Procrustes weight | mask: DCP's (all alike) | slack
proximity: true              # not in DCP: learned -beta_k |x - y|^2 in pass k's match logits
norm: pair                   # not in DCP: per-pair statistics | instance: per cloud | batch: DCP's batch norm (masked)
augment_mirror: false        # not in DCP: training pairs mirrored (y -> -y) half the time (measured: no gain)
augment_yaw_deg: 0.0         # not in DCP: training pairs turned about z by up to this
augment_rotation_deg: 0.0    # not in DCP: training sources turned alone by up to this
augment_drop: 0.0            # not in DCP: training drops each real point with this probability (measured: no gain)
rotation_weight: 4.0         # not in DCP (1): the loss's rotation term weighted 4x (identity: rotation term ~16x smaller)
use_features: false
lr: 2.0e-3
optimizer: adam
weight_decay: 1.0e-4
batch_size: 8
grad_clip: 1.0
schedule: cosine
presets:
  quick:
    hidden: 64
    channels: [32, 32, 64, 128]
    k: 10
    n_heads: 4
    ff_dims: 128
    steps: 400               # ~95 s of single-thread CPU (time.process_time) per fit
    val_every: 100
    checkpoint_every: 100
  paper:
    lr: 1.0e-3               # DCP: Adam 1e-3, divided by 10 late in training
    steps: 10000             # DCP trains 250 epochs on ModelNet40; here ~80 epochs of 1000 pairs
    schedule: step
    lr_step_every: 5000
    lr_gamma: 0.1
    val_every: 500
    checkpoint_every: 500
