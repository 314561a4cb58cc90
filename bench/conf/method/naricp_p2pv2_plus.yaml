# NAR-P2Pv2+: NAR-P2Pv2 with the ground-truth step T+1.
include: base/naricp.yaml
algorithm: p2p_icp
hints: P12
plus: true
