# NAR-P2L: point-to-plane ICP, both phases.
include: base/naricp.yaml
describe: {label: NAR-P2L, order: 210}
algorithm: p2l_icp
p2l_stability: 100.0       # as p2l_icp: point-to-point fallback on clouds unstable under point-to-plane
hints: P12
plus: false
