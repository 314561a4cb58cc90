# NAR-GICP+ on contrastive object embeddings (the paper's integration experiment; bench/conf/base/contrastive.yaml).
include: [method/naricp_gicp_plus.yaml, base/contrastive.yaml]
describe: {label: 'NAR-GICP+ (contrastive)', order: 361}
