# SoftMatch (tests/plugins/soft_match): found beside its module, as a plugin's config is.
hidden: 32
temperature: 0.1
steps: 150
batch_size: 8
lr: 1.0e-2
optimizer: adamw
weight_decay: 1.0e-4
schedule: cosine
val_every: 50
checkpoint_every: 50
