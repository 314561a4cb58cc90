# Minutes on a 2-core CPU. Method and data files add their own `presets.quick` overlays.
name: quick
eval_batch_size: 64
