# @package _global_
# Every table and figure of the paper, one command (bench/runner/tables.py):
#   bench run experiment=paper                 # preset=quick: the CPU scale below
#   bench run experiment=paper preset=paper    # the paper's scale, for a GPU (device=cuda)
#   bench report --experiment paper            # reports/: every table (Markdown, LaTeX, CSV), figure, index.html
# One suite per table experiment, run in this order; a model trained for one table serves every later table that
# evaluates it (same config, data, seed and commit: bench/runner/models.py), so naricp_p2pv2 on the synthetic set is
# trained once for tables I, III, VI, VII, the termination table and three ablations (the contrastive tables' data
# carry object points, so their coordinate models train on their own). Run it again to continue it:
# finished tables are kept, a killed one is resumed. jobs=2 runs two tables at once (a model both need is trained
# once, the other waits).
name: paper
tables:
  - algorithms                     # Tables I, III, VI, VII (and the per-step box plots)
  - ground_truth_step              # Tables II, VIII, IX
  - experiment: termination        # Tables X and "time"; at quick on the synthetic set, last twins of P2Pv1/P2Pv2 only
    preset: quick
    overrides: ["datasets=[synthetic]", "methods=[identity,constant_motion,descriptor_match,icp_one_step,p2p_icp,naricp_p2pv1,naricp_p2pv1_last,naricp_p2pv2,nar_clrs,p2l_icp,naricp_p2l,g_icp,naricp_gicp]"]
  - {experiment: termination, preset: paper}
  - ablation_processors            # table and figure "ablation: processors"
  - experiment: ablation_hints     # table "ablation: hints"; at quick P2 and P12 only (P1I/P1I2 train 2.5-3x longer)
    preset: quick
    overrides: ["methods=[p2p_icp,naricp_p2pv1,naricp_p2pv2]"]
  - {experiment: ablation_hints, preset: paper}
  - experiment: ablation_teacher_forcing   # figure "ablation: teacher forcing"; at quick P_T = 0, 0.1, 0.5
    preset: quick
    overrides: ["methods=[p2p_icp,naricp_p2pv2_tf0,naricp_p2pv2,naricp_p2pv2_tf05]"]
  - {experiment: ablation_teacher_forcing, preset: paper}
  - benchmarks                     # the learned baselines: tables "benchmarks" and "runtime / parameters"
  - experiment: contrastive        # Tables XV, XVI (the integration tables): at quick the P2Pv2 family only (each
    preset: quick                  # _contrastive cell trains its encoder, ~2 min, before its NAR model)
    overrides: ["methods=[naricp_p2pv2,naricp_p2pv2_contrastive,naricp_p2pv2_plus,naricp_p2pv2_plus_contrastive]"]
  - {experiment: contrastive, preset: paper}
  - experiment: contrastive_semantic   # ... on the real semantic pairs, trained on the simulator's 1.6 m band (its
    preset: quick                      # paper protocol); at quick the P2Pv2 family, 32 nodes a scan as the simulator
    overrides: ["methods=[naricp_p2pv2,naricp_p2pv2_contrastive,naricp_p2pv2_plus,naricp_p2pv2_plus_contrastive]",
                "++data_overrides.street_sim.protocol=paper", "++data_overrides.kitti_objects.fixed_nodes={n: 32, mode: repeat}"]
  - {experiment: contrastive_semantic, preset: paper}
  - experiment: robustness         # RR against the initial rotation and against noise (figures the paper lacks)
    preset: quick
    sweep: {data_overrides.synthetic.noise_std_m: [0.0, 2.0]}
  - experiment: robustness
    preset: paper
    sweep: {data_overrides.synthetic.noise_std_m: [0.0, 0.5, 1.0, 2.0, 4.0]}
# applied to every table. quick: the CPU scale of experiment=benchmarks_cpu (32 points a synthetic cloud; street_sim
# under GeoTransformer's pair rule, 32 nodes), the same data in every table so that models are shared
table_overrides:
  quick:
    - ++data_overrides.synthetic.num_points=32
    - ++data_overrides.street_sim.protocol=geotransformer
    - "++data_overrides.street_sim.fixed_nodes={n: 32, mode: repeat}"
  paper: []
