# NAR-P2L: point-to-plane ICP, both phases.
include: base/naricp.yaml
algorithm: p2l_icp
hints: P12
plus: false
