# NAR-CLRS ("last"): NAR-P2Pv2 run for as many processor steps as the teacher's trajectory, no learned termination.
include: base/naricp.yaml
describe: {label: NAR-CLRS, order: 130}
algorithm: p2p_icp
hints: P12
plus: false
termination: false
