# SemanticKITTI object centroids (the paper's real-world set). Root: top-level override kitti_root=PATH.
root: null                   # filled from kitti_root by the runner
protocol: paper              # paper (60/20/20 over sequences, bands) | geotransformer (00-05 / 06-07 / 08-10, 10 m pairs)
sequences: ["00", "02", "04", "06"]   # paper protocol; missing ones are skipped and listed in meta
split: random                # random (pooled pairs, seeded 60/20/20) | frames (contiguous 60/20/20 blocks per sequence) | all (every pair tests: a set nothing trains on; learned methods need train_data=...; a band with no pair is reported and left out)
split_seed: 0
per_sequence: false          # true: also one variant per sequence and band (kitti_objects-seq02@1.6: the pooled variant's pairs of that sequence); a sequence with no pair in a band is reported and left out, and every split's meta lists pairs_per_sequence and the sequences it pools over
bands:                       # distance bands [lo, hi] in metres, keyed by their centre (variant name)
  "1.6": [1.0, 2.2]
  "11.3": [9.0, 13.6]
  "24": [21.0, 27.0]
window: 200                  # partner searched within this many later frames
stride: 1                    # every stride-th frame starts a pair
max_pairs: null              # cap per split, e.g. {train: 2000, val: 200, test: 500}
geotransformer:
  train: ["00", "01", "02", "03", "04", "05"]
  val: ["06", "07"]
  test: ["08", "09", "10"]
  min_dist_m: 10.0           # DGR/Predator rule: the last frame still within 10 m; the later scan is the reference
  window: 100
geometry_only: false         # true: ground removed + Euclidean clusters (unlabelled scans), one class "object"
icp_refine: false            # true: refine poses.txt by point-to-point ICP on the full scans (meta gt: icp-refined)
icp: {voxel_m: 0.3, max_dist_m: 1.0}
classes: [car, truck, other-vehicle, building, fence, vegetation, trunk, pole, traffic-sign]  # one-hot node feature
frame: sensor                # sensor: each scan in its own sensor frame, T_gt from the poses (realistic) | aligned: the source moved into the target's frame through the poses (T_gt = identity)
perturb: null                # {rotation_deg: R, translation_m: t, yaw_only: false}: a bounded random rigid motion of the source on top of the frame (angle uniform in [0, R], translation uniform in the ball of radius t)
frame_protocol: null         # a named protocol instead of frame/perturb: realistic (= sensor, no perturbation) | paper (the one calibrated against the paper's teacher rows, reports/calibration.md); null: frame/perturb as written
shuffle_targets: false       # true: permute every target cloud's point order once more (an index-leak check: a model that reads node order changes)
object_points: 0             # > 0: every object also keeps this many of its points, relative to its centroid (PairSet.src_points/tgt_points: the contrastive NAR-*ICP methods' input); 0: off, the pairs and cache keys as without it
fixed_nodes: {n: 64, mode: repeat}   # repeat (random repetition) | mask
extract:                     # SGPR's clustering rules (kxhit/SG_PR data_process/gen_label_graph.py)
  voxel_fraction: 0.5        # cluster voxel centroids of size 0.5 * tolerance (0: exact on raw points)
  use_instances: false       # SGPR uses instance ids for thing classes where present
  rules:
    car: {tolerance_m: 0.5, min_points: 100, max_points: 50000}
    truck: {tolerance_m: 0.5, min_points: 100, max_points: 50000}
    other-vehicle: {tolerance_m: 0.5, min_points: 100, max_points: 50000}
    building: {tolerance_m: 2.0, min_points: 300, max_points: 50000}
    fence: {tolerance_m: 0.5, min_points: 100, max_points: 50000}
    vegetation: {tolerance_m: 2.0, min_points: 200, max_points: 50000}
    trunk: {tolerance_m: 0.2, min_points: 50, max_points: 50000}
    pole: {tolerance_m: 0.2, min_points: 100, max_points: 50000}
    traffic-sign: {tolerance_m: 0.2, min_points: 50, max_points: 50000}
  merge: {bus: other-vehicle, on-rails: other-vehicle}
  geometry_tolerance_m: 0.4
  geometry_min_points: 20
  geometry_max_points: 20000
  geometry_max_extent_m: 4.0
  min_range_m: 2.5
  max_range_m: 50.0
  ground_cell_m: 2.0
  ground_height_m: 0.3
presets:
  quick:
    stride: 5
    max_pairs: {train: 400, val: 64, test: 128}
  paper:
    stride: 1
