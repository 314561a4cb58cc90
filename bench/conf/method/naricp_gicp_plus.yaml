# NAR-GICP+: NAR-GICP with the ground-truth step T+1.
include: base/naricp.yaml
algorithm: g_icp
hints: P12
plus: true
