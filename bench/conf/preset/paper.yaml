# The paper's sizes (learned methods: a GPU job).
name: paper
eval_batch_size: 64
