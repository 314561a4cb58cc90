# NAR-P2Pv1+: NAR-P2Pv1 with the ground-truth step T+1.
include: base/naricp.yaml
describe: {label: 'NAR-P2Pv1+', order: 111}
algorithm: p2p_icp
hints: P2
plus: true
# The final moved source is read off the final correspondences (out_positions: pointer, base/naricp.yaml; not in
# the paper): issue 11 item 5, reports/naricp_claim.md.
