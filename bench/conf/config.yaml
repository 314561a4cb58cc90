# The suite. `bench run key=value ...` overrides any of these (hydra syntax).
defaults:
  - preset: quick
  - _self_
  # one file per paper table: bench run experiment=algorithms
  - experiment: null

# registry names (bench list); each has bench/conf/method/<name>.yaml. The default quick suite:
# the floors (identity, the training split's mean motion, a descriptor matcher that learns nothing), the trusted
# peers, our teachers, and the five learned baselines, which load their shipped weights (weights/manifest.json;
# train=true trains them). The NAR-*ICP models have no shipped weights yet and train in experiment=...
methods: [identity, constant_motion, descriptor_match, o3d_p2p, o3d_p2l, o3d_gicp, kiss_icp, p2p_icp, p2l_icp, g_icp,
          dcp, difficp, dgr, geotransformer_lite, predator_lite]
# dataset names; each has bench/conf/data/<name>.yaml (street_sim: simulated KITTI-like centroid pairs)
datasets: [synthetic, street_sim]
# train on one dataset, test on another: learned methods fit on train_data's train/val splits (the variant of the
# same band where there is one) and every dataset above is tested (test_data: another name for datasets)
train_data: null
test_data: null
seed: 0
# what this suite is (experiment files set it): the first part of its MLflow run name
name: null
device: cpu
# root of a SemanticKITTI copy (folder holding sequences/), for datasets=[kitti_objects]
kitti_root: null
# continue a killed suite: its suite_run_id, or "last"
resume: null
# registration recall protocol of the headline `gt/rr` column: paper (RTE<2 m, RRE<0.6 deg)
# or geotransformer (RTE<2 m, RRE<5 deg); both are always logged as gt/rr_paper, gt/rr_geotransformer
rr_protocol: paper
experiment_name: bench
# where the embedded store (mlflow.db, mlartifacts/) and caches (.bench/) live
workdir: .
# MLflow tracking URI; null: $MLFLOW_TRACKING_URI if set, else sqlite:///<workdir>/mlflow.db
tracking_uri: null
progress: true
# at the suite's end, render its report (bench report's page) and attach it to the suite's MLflow run (report/);
# false skips it (a few seconds); $BENCH_ATTACH_REPORT sets the default (the tests set false)
attach_report: ${oc.decode:${oc.env:BENCH_ATTACH_REPORT,true}}
# per-method / per-dataset config overrides: +method_overrides.o3d_gicp.max_iterations=50
method_overrides: {}
data_overrides: {}
# methods that are another method with some settings changed (ablation rows), usable in `methods`:
# method_variants: {naricp_p2pv2_mpnn: {base: naricp_p2pv2, processor: mpnn}}; a variant's `train_data: <dataset>`
# trains that one method on another dataset than it is tested on (per cell; the suite-wide key is train_data)
method_variants: {}
# a model trained once serves every suite that would train the same one (same config, data, seed and git commit):
# auto (only from a clean git tree) | always (also from a dirty one) | never; $BENCH_SHARE_MODELS sets the default
share_models: ${oc.env:BENCH_SHARE_MODELS,auto}
# each cell's seed: per_cell (derived from seed, the method and the dataset) or suite (every cell takes seed itself:
# learners compared at one seed then see the same batch order)
cell_seeds: per_cell
# shipped weights (weights/manifest.json, bench.runner.weights): a learned cell whose method, config, data, seed and
# device match a shipped model loads it instead of training (and says so; where none matches it says why it trains).
# train=true trains anyway; ship_weights=true writes each model the suite trains, with its entry (experiment=weights);
# weights_dir: the folder (null: $BENCH_WEIGHTS, else the repository's weights/)
train: false
ship_weights: false
weights_dir: null
# experiment=paper: the table experiments run one after another (see bench/conf/experiment/paper.yaml), with
# table_overrides.<preset> applied to each, `jobs` of them at once
tables: null
table_overrides: {}
jobs: 1

hydra:
  # `bench run --help`: the project's own page first, then hydra's ($APP_CONFIG_GROUPS, $CONFIG: hydra fills
  # them in; ${bench_experiments:} is bench run's list of experiments with what each is)
  help:
    app_name: bench run
    template: |-
      bench run [KEY=VALUE ...]: one suite, every method on every dataset, logged to MLflow (one parent run,
      one child run per method and dataset); `bench run -m KEY=A,B ...` runs a sweep of suites.

      == Five commands to start with ==
        bench run                              the quick suite: the floors, the Open3D peers and our teachers
                                               on synthetic and street_sim (minutes on a CPU)
        bench run experiment=algorithms        one paper table (the experiments below; preset=paper: the
                                               paper's sizes, a GPU job)
        bench report                           the last suite's tables and figures, into reports/ (index.html)
        bench list                             the registered methods (names for methods=[...])
        bench register src.ply tgt.ply --method o3d_gicp   your own scans: prints T_tgt_src

      == What a suite is made of (KEY=VALUE) ==
        experiment=NAME        a study or paper table, bench/conf/experiment/NAME.yaml (listed below)
        preset=quick|paper     the sizes: quick (a CPU, the default) or the paper's
        methods=[a,b]          registry names (bench list); each has bench/conf/method/<name>.yaml
        datasets=[a,b]         synthetic, street_sim (simulated), kitti_objects (with kitti_root=PATH);
                               each has bench/conf/data/<name>.yaml
        seed=N  workdir=DIR  device=cpu|cuda  resume=last  attach_report=false  tracking_uri=URI
        +method_overrides.<method>.<key>=VALUE    one method's setting, e.g. +method_overrides.o3d_gicp.max_iterations=50
        +data_overrides.<dataset>.<key>=VALUE     one dataset's, e.g. +data_overrides.synthetic.num_points=128

      == Experiments (experiment=NAME) ==
      ${bench_experiments:}

      == Hydra's page ==
      Config groups (group=option; bands, base, calibration, method and protocol are files the experiments
      include, not choices of their own):

      $APP_CONFIG_GROUPS

      The composed config (override anything: key=value):

      $CONFIG
      Powered by Hydra (https://hydra.cc); `bench run --hydra-help` shows hydra's own flags.
  # hydra's own log lines go to stderr: stdout holds the JSON result lines only
  hydra_logging:
    handlers:
      console:
        stream: ext://sys.stderr
  job_logging:
    handlers:
      console:
        stream: ext://sys.stderr
  run:
    dir: ${workdir}/.bench/hydra/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: ${workdir}/.bench/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
