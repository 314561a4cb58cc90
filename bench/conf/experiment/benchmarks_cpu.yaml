# @package _global_
# experiment=benchmarks at a size a 2-core CPU carries in about half an hour: 32 nodes a cloud (street scans hold
# about 36 objects; a random subset of them is kept) and 32 synthetic points. Run the two datasets side by side:
#   bench run -m experiment=benchmarks_cpu 'datasets=[street_sim],[synthetic]' hydra/launcher=joblib
defaults:
  - benchmarks
  - _self_
name: benchmarks_cpu
data_overrides:
  street_sim: {protocol: geotransformer, fixed_nodes: {n: 32, mode: repeat}}
  synthetic: {num_points: 32}
