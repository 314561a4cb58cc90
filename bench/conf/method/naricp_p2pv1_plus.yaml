# NAR-P2Pv1+: NAR-P2Pv1 with the ground-truth step T+1.
include: base/naricp.yaml
algorithm: p2p_icp
hints: P2
plus: true
