# NAR-P2Pv2: point-to-point ICP, both phases.
include: base/naricp.yaml
describe: {label: NAR-P2Pv2, order: 120}
algorithm: p2p_icp
hints: P12
plus: false
