# NAR-P2Pv1+ on contrastive object embeddings (the paper's integration experiment; bench/conf/base/contrastive.yaml).
include: [method/naricp_p2pv1_plus.yaml, base/contrastive.yaml]
describe: {label: 'NAR-P2Pv1+ (contrastive)', order: 161}
