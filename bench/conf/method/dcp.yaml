# DCP (Wang & Solomon 2019), DCP-v2 as the NAR-*ICP paper adapts it (bench/methods/dcp/method.py).
hidden: 512                  # emb_dims: DGCNN output and Transformer width
channels: [64, 64, 128, 256] # EdgeConv widths (DCP's DGCNN)
k: 20                        # neighbours at most; each cloud uses min(k, real points - 1)
n_blocks: 1
n_heads: 4
ff_dims: 1024
iterations: 5                # circular passes on the progressively moved source
detach: false                # stop gradients through earlier iterations' estimate
use_features: false
lr: 1.0e-3
optimizer: adam
weight_decay: 1.0e-4
batch_size: 8
grad_clip: 1.0
presets:
  quick:
    hidden: 64
    channels: [32, 32, 64, 128]
    k: 10
    n_heads: 4
    ff_dims: 128
    steps: 300
    schedule: cosine
    val_every: 100
    checkpoint_every: 100
  paper:
    steps: 10000             # DCP trains 250 epochs on ModelNet40; here ~80 epochs of 1000 pairs
    schedule: step
    lr_step_every: 5000
    lr_gamma: 0.1
    val_every: 500
    checkpoint_every: 500
