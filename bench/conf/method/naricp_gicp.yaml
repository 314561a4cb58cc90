# NAR-GICP: Generalised ICP, both phases.
include: base/naricp.yaml
algorithm: g_icp
hints: P12
plus: false
