# NAR-P2Pv2+ on contrastive object embeddings (the paper's integration experiment; bench/conf/base/contrastive.yaml).
include: [method/naricp_p2pv2_plus.yaml, base/contrastive.yaml]
describe: {label: 'NAR-P2Pv2+ (contrastive)', order: 171}
