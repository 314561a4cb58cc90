# NAR-P2L+: NAR-P2L with the ground-truth step T+1.
include: base/naricp.yaml
algorithm: p2l_icp
hints: P12
plus: true
