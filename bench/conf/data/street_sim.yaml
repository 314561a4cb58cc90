# SIMULATED street scenes (labelled simulated in every meta and report): the quick preset's stand-in for KITTI.
# paper: the distance bands below (variants street_sim@1.6, @11.3, @24), as the paper's algorithm tables;
# geotransformer: pairs about pair_distance_m apart by the DGR/Predator/GeoTransformer rule (variant street_sim@10),
# as the paper's learned-baseline benchmark
protocol: paper
profile: legacy               # legacy: the generator as it always was | kitti00: calibrated on SemanticKITTI sequence 00's geometry-only objects (bench data stats; reports/calibration.md section 4; variants street_sim-kitti00@*) | semantic4: fitted to the semantic objects of sequences 00, 02, 04, 06 (reports/data_semantickitti_paper.md; its own frame steps, so spacing_m does not apply; variants street_sim-semantic4@*)
pair_distance_m: 10.0
bands:                       # same distance bands as kitti_objects (protocol: paper)
  "1.6": [1.0, 2.2]
  "11.3": [9.0, 13.6]
  "24": [21.0, 27.0]
sizes: {train: 1000, val: 200, test: 200}   # pairs per band and split
street_length_m: 600.0       # one street per batch of pairs; train/val/test use different streets
half_width_m: 4.0
spacing_m: 0.83              # KITTI's mean distance between scans
range_m: 50.0
miss_prob: 0.1               # plus 0.3 * (distance / range)^4
pairs_per_street: 40
window: 200
classes: [car, truck, other-vehicle, building, fence, vegetation, trunk, pole, traffic-sign]
frame: sensor                # sensor: each scan in its own sensor frame, T_gt from the poses (realistic) | aligned: the source moved into the target's frame through the poses (T_gt = identity)
perturb: null                # {rotation_deg: R, translation_m: t, yaw_only: false}: a bounded random rigid motion of the source on top of the frame (angle uniform in [0, R], translation uniform in the ball of radius t)
frame_protocol: null         # a named protocol instead of frame/perturb: realistic (= sensor, no perturbation) | paper (the one calibrated against the paper's teacher rows, reports/calibration.md); null: frame/perturb as written
shuffle_targets: false       # true: permute every target cloud's point order once more (an index-leak check: a model that reads node order changes)
object_points: 0             # > 0: every object also keeps this many of its points, relative to its centroid (PairSet.src_points/tgt_points: the contrastive NAR-*ICP methods' input); 0: off, the pairs and cache keys as without it
fixed_nodes: {n: 64, mode: repeat}   # repeat | mask
presets:
  quick:
    sizes: {train: 200, val: 32, test: 64}
  paper:
    sizes: {train: 1000, val: 200, test: 200}
