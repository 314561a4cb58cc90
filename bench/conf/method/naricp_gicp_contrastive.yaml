# NAR-GICP on contrastive object embeddings (the paper's integration experiment; bench/conf/base/contrastive.yaml).
include: [method/naricp_gicp.yaml, base/contrastive.yaml]
describe: {label: 'NAR-GICP (contrastive)', order: 360}
