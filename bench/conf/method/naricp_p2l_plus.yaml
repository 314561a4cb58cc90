# NAR-P2L+: NAR-P2L with the ground-truth step T+1.
include: base/naricp.yaml
describe: {label: 'NAR-P2L+', order: 211}
algorithm: p2l_icp
p2l_stability: 100.0       # as p2l_icp: point-to-point fallback on clouds unstable under point-to-plane
hints: P12
plus: true
# The final moved source is read off the final correspondences (out_positions: pointer, base/naricp.yaml; not in
# the paper): issue 11 item 5, reports/naricp_claim.md.
