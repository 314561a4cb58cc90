# NAR-GICP: Generalised ICP, both phases.
include: base/naricp.yaml
describe: {label: NAR-GICP, order: 310}
algorithm: g_icp
hints: P12
plus: false
