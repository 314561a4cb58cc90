# NAR-GICP+: NAR-GICP with the ground-truth step T+1.
include: base/naricp.yaml
algorithm: g_icp
hints: P12
plus: true
# The final moved source is read off the final correspondences (issue 11 item 5; not in the paper, whose
# output probe regresses it): at quick scale the regressed offsets are non-rigid noise (5 m of rigid residual on
# the synthetic set) and their SVD ends worse than the identity. `out_positions: offset` is the paper's model.
out_positions: pointer
