# @package _global_
# The paper's benchmark against the learned baselines (Table "benchmarks" and the runtime/parameters table):
# the five learned baselines and the four "+" NAR-*ICP variants, trained and tested on the same splits, with
# the identity floor and the P2P-ICP / G-ICP teachers in the same table, and CLRS's own learner (nar_clrs_reference,
# the reference learner; needs the clrs extra). RR: the paper's (RTE < 2 m, RRE < 0.6 deg).
# Datasets: street_sim with GeoTransformer's pair rule (pairs about 10 m apart, separate train/val/test streets;
# SIMULATED) and the synthetic set. On a real SemanticKITTI copy add the real protocol:
#   bench run experiment=benchmarks kitti_root=/data/SemanticKITTI/dataset 'datasets=[kitti_objects]'
# (train 00-05, val 06-07, test 08-10, pairs about 10 m apart).
name: benchmarks
methods: [identity, constant_motion, descriptor_match, icp_one_step, p2p_icp, g_icp, dcp, difficp, dgr,
          geotransformer_lite, predator_lite, naricp_p2pv1_plus, naricp_p2pv2_plus, naricp_p2l_plus,
          naricp_gicp_plus, nar_clrs_reference]
datasets: [street_sim, synthetic]
rr_protocol: paper
data_overrides:
  street_sim: {protocol: geotransformer}
  kitti_objects: {protocol: geotransformer}
# On a 2-core CPU: experiment=benchmarks_cpu (the same, 32 nodes a cloud).
