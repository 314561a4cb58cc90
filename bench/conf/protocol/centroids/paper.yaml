# The paper regime's data protocol of the centroid datasets (street_sim, kitti_objects; reports/calibration.md): both
# scans in the target's frame, the source perturbed by at most 5 deg and 1 m (variants <dataset>-paper@<band>).
#   - /protocol/centroids@data_overrides.street_sim: paper
frame_protocol: paper
