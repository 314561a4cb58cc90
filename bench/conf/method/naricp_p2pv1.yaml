# NAR-P2Pv1: point-to-point ICP, only the phase-2 output per iteration.
include: base/naricp.yaml
describe: {label: NAR-P2Pv1, order: 110}
algorithm: p2p_icp
hints: P2
plus: false
