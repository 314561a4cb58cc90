# The paper regime's teacher setting on object centroids (reports/calibration.md, section 0): a 6 m correspondence
# cut-off, for a teacher's own row and for the hints of a NAR model trained on it alike. An experiment places it on
# each method (or method variant) that runs in the paper regime, in its defaults list:
#   - /protocol/teacher@method_overrides.p2p_icp: paper
#   - /protocol/teacher@method_variants.naricp_p2pv2_plus_robust: paper
max_correspondence_distance: 6.0
