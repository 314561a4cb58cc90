# @package _global_
# The calibration of the teachers' regime against the paper's Table I teacher rows (issue 12; reports/calibration.md):
# one suite per candidate protocol, each through the runner, and a report rendered from the logged runs
# (bench/report/calibration.py: each candidate's distance to the paper's rows, each cell's bootstrap interval and
# verdict, the failed pairs). The candidates: the frame protocol (sensor or aligned, the source perturbed or not) and
# the node cap on the real scans and the simulator, with the teachers plain, cut off at 2, 4 or 6 m and in the paper
# regime; the synthetic set's rotation, translation, noise and overlap ranges; then the knobs left after the chosen
# regime, one at a time. The chosen regime is bench/conf/protocol/ (frame_protocol: paper = aligned, <= 5 deg,
# <= 1 m). One seed per run; run seeds 0-2, each cell is pooled over the seeds found:
#   bench calibrate --seeds 3 [--only kitti|street_sim|synthetic]      # the runs below at each seed, then the report
#   bench run experiment=calibration seed=1 kitti_root=../shared/data/semantickitti
#   bench report --experiment calibration
defaults:
  - override /preset: paper
  - _self_
name: calibration
tables:
  # the real scans, 64 nodes a scan (repeat) and every object (mask, up to 256)
  - {experiment: calibration_kitti, overrides: ["++data_overrides.kitti_objects.frame=sensor"]}
  - {experiment: calibration_kitti, overrides: ["++data_overrides.kitti_objects.frame=aligned"]}
  - {experiment: calibration_kitti, overrides: ["++data_overrides.kitti_objects.frame=aligned", "++data_overrides.kitti_objects.perturb={rotation_deg: 2.0, translation_m: 0.5}"]}
  - {experiment: calibration_kitti, overrides: ["++data_overrides.kitti_objects.frame_protocol=paper"]}  # aligned, <= 5 deg, <= 1 m
  - {experiment: calibration_kitti, overrides: ["++data_overrides.kitti_objects.frame=aligned", "++data_overrides.kitti_objects.perturb={rotation_deg: 10.0, translation_m: 2.0}"]}
  - {experiment: calibration_kitti, overrides: ["++data_overrides.kitti_objects.frame=sensor", "++data_overrides.kitti_objects.perturb={rotation_deg: 5.0, translation_m: 1.0}"]}
  - {experiment: calibration_kitti, overrides: ["++data_overrides.kitti_objects.fixed_nodes={n: 256, mode: mask}", "++data_overrides.kitti_objects.frame=sensor"]}
  - {experiment: calibration_kitti, overrides: ["++data_overrides.kitti_objects.fixed_nodes={n: 256, mode: mask}", "++data_overrides.kitti_objects.frame=aligned"]}
  - {experiment: calibration_kitti, overrides: ["++data_overrides.kitti_objects.fixed_nodes={n: 256, mode: mask}", "++data_overrides.kitti_objects.frame=aligned", "++data_overrides.kitti_objects.perturb={rotation_deg: 2.0, translation_m: 0.5}"]}
  - {experiment: calibration_kitti, overrides: ["++data_overrides.kitti_objects.fixed_nodes={n: 256, mode: mask}", "++data_overrides.kitti_objects.frame=aligned", "++data_overrides.kitti_objects.perturb={rotation_deg: 5.0, translation_m: 1.0}"]}
  - {experiment: calibration_kitti, overrides: ["++data_overrides.kitti_objects.fixed_nodes={n: 256, mode: mask}", "++data_overrides.kitti_objects.frame=aligned", "++data_overrides.kitti_objects.perturb={rotation_deg: 10.0, translation_m: 2.0}"]}
  - {experiment: calibration_kitti, overrides: ["++data_overrides.kitti_objects.fixed_nodes={n: 256, mode: mask}", "++data_overrides.kitti_objects.frame=sensor", "++data_overrides.kitti_objects.perturb={rotation_deg: 5.0, translation_m: 1.0}"]}
  # the real scans, the knobs left: the source's perturbation under the paper regime's teachers, G-ICP's regulariser,
  # point-to-plane without its fallback
  - {experiment: calibration_kitti, overrides: ["methods=[p2p_icp_paper,p2l_icp_paper,g_icp_paper]", "++data_overrides.kitti_objects.frame=aligned", "++data_overrides.kitti_objects.perturb={rotation_deg: 7.5, translation_m: 1.5}"]}
  - {experiment: calibration_kitti, overrides: ["methods=[p2p_icp_paper,p2l_icp_paper,g_icp_paper]", "++data_overrides.kitti_objects.frame=aligned", "++data_overrides.kitti_objects.perturb={rotation_deg: 15.0, translation_m: 3.0}"]}
  - {experiment: calibration_kitti_knobs, overrides: ["++data_overrides.kitti_objects.frame_protocol=paper"]}
  # the simulator (legacy profile), 64 nodes a scan
  - {experiment: calibration_street_sim, overrides: ["++data_overrides.street_sim.frame=sensor"]}
  - {experiment: calibration_street_sim, overrides: ["++data_overrides.street_sim.frame=aligned"]}
  - {experiment: calibration_street_sim, overrides: ["++data_overrides.street_sim.frame=aligned", "++data_overrides.street_sim.perturb={rotation_deg: 2.0, translation_m: 0.5}"]}
  - {experiment: calibration_street_sim, overrides: ["++data_overrides.street_sim.frame_protocol=paper"]}
  - {experiment: calibration_street_sim, overrides: ["++data_overrides.street_sim.frame=aligned", "++data_overrides.street_sim.perturb={rotation_deg: 10.0, translation_m: 2.0}"]}
  # the synthetic set: rotation x translation x noise, then partial overlap (random plane crops) near the paper's row
  - experiment: calibration_synthetic
    sweep: {data_overrides.synthetic.rotation_max_deg: [30.0, 45.0, 60.0, 90.0], data_overrides.synthetic.translation_max_m: [1.0, 10.0],
            data_overrides.synthetic.noise_std_m: [0.0, 0.5, 1.0]}
  - experiment: calibration_synthetic
    sweep: {data_overrides.synthetic.rotation_max_deg: [30.0, 35.0, 40.0, 45.0], data_overrides.synthetic.overlap: [0.95, 0.9, 0.85]}
  - {experiment: calibration_synthetic, overrides: ["++data_overrides.synthetic.rotation_max_deg=35.0", "++data_overrides.synthetic.overlap=0.9", "++data_overrides.synthetic.noise_std_m=0.5"]}
  - {experiment: calibration_synthetic, overrides: ["++data_overrides.synthetic.protocol=paper"]}   # rotations <= 35 deg, overlap 0.9
  # the synthetic set, the knobs left: points per cloud x rotation range, overlap 0.9, each with G-ICP's regulariser
  - experiment: calibration_synthetic_knobs
    overrides: ["++data_overrides.synthetic.overlap=0.9"]
    sweep: {data_overrides.synthetic.num_points: [64, 80, 96, 112, 128], data_overrides.synthetic.rotation_max_deg: [35.0, 40.0]}
