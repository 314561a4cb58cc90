# @package _global_
# One candidate of the calibration sweep on the real scans (kitti_root=PATH; experiment=calibration lists the
# candidates): the teachers of calibration/centroid_teachers.yaml on every pair of sequence 00 (split all; 29 / 21 / 7
# pairs on the 31 scans in ../shared/data), geometry-only objects, 64 nodes a scan, at the paper preset (30 iterations,
# stride 1). The frame protocol and node cap are the candidate's.
defaults:
  - /calibration/centroid_teachers
  - override /preset: paper
  - _self_
name: calibration_kitti
datasets: [kitti_objects]
data_overrides:
  kitti_objects: {sequences: ["00"], split: all, geometry_only: true}
