# NAR-P2L+ on contrastive object embeddings (the paper's integration experiment; bench/conf/base/contrastive.yaml).
include: [method/naricp_p2l_plus.yaml, base/contrastive.yaml]
describe: {label: 'NAR-P2L+ (contrastive)', order: 261}
