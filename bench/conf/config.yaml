# The suite. `bench run key=value ...` overrides any of these (hydra syntax).
defaults:
  - preset: quick
  - _self_
  # one file per paper table: bench run experiment=algorithms
  - experiment: null

# registry names (bench list); each has bench/conf/method/<name>.yaml. The default quick suite:
# the floors (identity, the training split's mean motion, a descriptor matcher that learns nothing), the trusted
# peers and our teachers (the NAR-*ICP models and the learned baselines train in experiment=...)
methods: [identity, constant_motion, descriptor_match, o3d_p2p, o3d_p2l, o3d_gicp, kiss_icp, p2p_icp, p2l_icp, g_icp]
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
# experiment=paper: the table experiments run one after another (see bench/conf/experiment/paper.yaml), with
# table_overrides.<preset> applied to each, `jobs` of them at once
tables: null
table_overrides: {}
jobs: 1

hydra:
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
