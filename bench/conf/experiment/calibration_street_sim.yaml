# @package _global_
# One candidate of the calibration sweep on the SIMULATED street (legacy profile; experiment=calibration lists the
# candidates): the teachers of calibration/centroid_teachers.yaml on 128 test pairs a band, 64 nodes a scan, at the
# paper preset (30 iterations). The frame protocol is the candidate's: +data_overrides.street_sim.frame=aligned ...
defaults:
  - /calibration/centroid_teachers
  - override /preset: paper
  - _self_
name: calibration_street_sim
datasets: [street_sim]
data_overrides:
  street_sim:
    sizes: {train: 1, val: 1, test: 128}      # teachers only: only test pairs are scored
