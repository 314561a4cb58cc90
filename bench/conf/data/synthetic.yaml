# The paper's synthetic set: points uniform in [-40, 40]^3, target = random rigid transform of the source.
num_points: 64
extent_m: 40.0
rotation_max_deg: 45.0       # null: uniform on SO(3)
translation_max_m: 10.0
noise_std_m: 0.0
outlier_fraction: 0.0
overlap: 1.0                 # fraction of shared points (partial overlap by random plane crops)
protocol: null               # paper: rotations <= 35 deg, overlap 0.9 (the range closest to the paper's teacher rows, reports/calibration.md; variant synthetic-paper) | null: the keys as written
shuffle_targets: false       # true: permute every target cloud's point order once more (an index-leak check: a model that reads node order changes)
object_points: 0             # > 0: every node also gets an object of this many points (a random class shape, the target's its source's turned by T_gt); 0: off
fixed_nodes: {mode: repeat}  # repeat (random repetition) | mask (padding masked out)
direction: tgt_to_src        # ground-truth correspondences: each target point to its nearest moved source point
sizes: {train: 1000, val: 64, test: 64}
presets:
  quick:
    sizes: {train: 256, val: 32, test: 64}
  paper:
    sizes: {train: 1000, val: 64, test: 64}
