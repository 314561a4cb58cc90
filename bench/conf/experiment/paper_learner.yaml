# @package _global_
# The paper's Tables II-IV (with I, VIII, IX, XI, XII, which the same two suites feed) on the synthetic set at the
# quick preset: the tables that show what NAR-*ICP learns, in the time a 2-core CPU has (about two hours; the whole
# experiment=paper at quick takes most of a day there). experiment=paper with two of its table suites (its
# table_overrides come with it), so a model trained here serves experiment=paper later (bench/runner/models.py),
# without street_sim and without nar_clrs_reference (its comparison is experiment=learner_vs_clrs):
#   bench run experiment=paper_learner [seed=1]
#   bench report --experiment paper_learner --out reports/paper_learner
defaults:
  - paper
  - _self_
name: paper_learner
tables:
  - experiment: algorithms
    overrides: ["datasets=[synthetic]", "methods=[identity,constant_motion,descriptor_match,icp_one_step,p2p_icp,naricp_p2pv1,naricp_p2pv2,p2l_icp,naricp_p2l,g_icp,naricp_gicp]"]
  - experiment: ground_truth_step
    overrides: ["datasets=[synthetic]"]
