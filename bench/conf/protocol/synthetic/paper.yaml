# The paper regime's synthetic set (reports/calibration.md): rotations <= 35 deg, 90 % overlap (variant synthetic-paper).
# On the synthetic set the paper's teacher rows are the plain teachers (no cut-off).
#   - /protocol/synthetic@data_overrides.synthetic: paper
protocol: paper
