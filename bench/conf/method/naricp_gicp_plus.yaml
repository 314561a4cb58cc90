# NAR-GICP+: NAR-GICP with the ground-truth step T+1.
include: base/naricp.yaml
describe: {label: 'NAR-GICP+', order: 311}
algorithm: g_icp
hints: P12
plus: true
# The final moved source is read off the final correspondences (out_positions: pointer, base/naricp.yaml; not in
# the paper): issue 11 item 5, reports/naricp_claim.md.
