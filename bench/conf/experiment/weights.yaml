# @package _global_
# Issue 30: the shipped weights. Trains every learned method (the NAR-*ICP variants with and without the ground-truth
# step, their contrastive-feature versions, nar_clrs and the five learned baselines; not the CLRS reference, which
# needs the clrs extra and is a reference, not a method users run) at the quick preset on the default datasets, and
# writes each model with its manifest entry (config, data, seed, commit, training seconds, checksum, test metrics)
# into weights/ (weights_dir=, $BENCH_WEIGHTS: another folder). Run it from a clean tree so each entry names a commit:
#   bench run experiment=weights
# A later `bench run` (make bench) whose cell matches an entry loads it instead of training. `train=false` trains and
# ships only the models that have no matching entry yet (a run cut short, a method added).
name: weights
methods: [naricp_p2pv1, naricp_p2pv2, naricp_p2l, naricp_gicp,
          naricp_p2pv1_plus, naricp_p2pv2_plus, naricp_p2l_plus, naricp_gicp_plus,
          naricp_p2pv1_contrastive, naricp_p2pv2_contrastive, naricp_p2l_contrastive, naricp_gicp_contrastive,
          naricp_p2pv1_plus_contrastive, naricp_p2pv2_plus_contrastive, naricp_p2l_plus_contrastive,
          naricp_gicp_plus_contrastive,
          nar_clrs, dcp, difficp, dgr, geotransformer_lite, predator_lite]
train: true          # every model trained again; train=false: only those without a matching entry (the rest loaded)
ship_weights: true
