# G-ICP as every other table runs it: no cut-off, Open3D's covariance regulariser (the method file's defaults).
defaults:
  - /protocol/teacher@_here_: realistic
  - _self_
gicp_epsilon: 1.0e-3
