# G-ICP in the paper regime (reports/calibration.md, section 0): the teachers' cut-off, and a covariance regulariser of
# 0.1 instead of Open3D's 1e-3 (centroids do not sample a surface; with 1e-3 every covariance is a flat disc along
# the road and G-ICP fits the objects' heights instead of their layout). Placed on g_icp or a NAR model on it:
#   - /protocol/g_icp@method_overrides.g_icp: paper
defaults:
  - /protocol/teacher@_here_: paper
  - _self_
gicp_epsilon: 0.1
