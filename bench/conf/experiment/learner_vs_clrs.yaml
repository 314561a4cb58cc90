# @package _global_
# Issue 25: the project's learner against CLRS's own (nar_clrs_reference, dm-clrs's BaselineModel; needs
# pip install -e '.[clrs]', without it its cells fail with that line and the suite goes on), on the same P2P-ICP
# (P2) trajectories, batch order, hidden size (32), steps (200), batch (8), learning rate, clipping and P_T, beside
# the floors (the identity, one ICP step from the identity) and the teacher. CLRS has no node masks, so every
# node is real (the synthetic set's repeat mode) and N == M. Both sizes, three seeds:
#   bench run -m experiment=learner_vs_clrs seed=0,1,2 data_overrides.synthetic.num_points=16,32
# Logged per cell: RTE/RRE against the teacher (teacher/*) and the ground truth (gt/*), the final correspondences
# against the teacher's (teacher/precision), and the per-step position error against the teacher (step/mse_*).
# Each NAR row is read out twice: on its own read-out (the fit of its final positions) and on the shared one (the
# *_shared rows: CLRS's, the fit of each target's most likely source; the same trained model). bench report
# --experiment learner_vs_clrs renders the tables (mean and std over seeds) and the MSE^t curve figure.
name: learner_vs_clrs
cell_seeds: suite   # every learner at a suite seed takes that seed: the same batch order (bench.train.sample_indices)
methods: [identity, icp_one_step, p2p_icp, naricp_p2pv1, nar_p2pv1_last, nar_p2pv1_shared, nar_p2pv1_last_shared,
          nar_clrs_reference]
datasets: [synthetic]
data_overrides:
  synthetic:
    num_points: 16   # fixed_nodes: repeat, the synthetic set's default (every node real)
method_overrides:
  naricp_p2pv1: {steps: 200, hidden: 32}
  nar_clrs_reference: {steps: 200, hidden: 32}
method_variants:
  # the teacher's step count, as the reference runs (no learned stop): the like-for-like row; termination is
  # inference only, so it is naricp_p2pv1's trained model run for the teacher's step count
  nar_p2pv1_last: {base: naricp_p2pv1, steps: 200, hidden: 32, termination: false, model_of: naricp_p2pv1}
  # the shared read-out, CLRS's (each target's most likely source, then the SVD fit): the same trained models as the
  # two rows above (readout is inference only), read out as the reference is
  nar_p2pv1_shared: {base: naricp_p2pv1, steps: 200, hidden: 32, readout: correspondences, model_of: naricp_p2pv1}
  nar_p2pv1_last_shared: {base: naricp_p2pv1, steps: 200, hidden: 32, termination: false, readout: correspondences,
                          model_of: naricp_p2pv1}
