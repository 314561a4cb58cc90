# @package _global_
# Paper Tables XV and XVI (tab:contrastive_rte_rre, tab:contrastive_mse_f1; the paper's "Integration of NAR-*ICP in
# Learning Pipelines"): each NAR-*ICP model on contrastive object embeddings (*_contrastive: a SimCLR EdgeConv encoder
# of each object's points, trained first on the training split's objects, gives the input nodes; the teacher still
# runs on the centroids) beside the same model on coordinates, without and with the ground-truth step, on the
# synthetic set and the street simulator; every object keeps 32 of its points. The real semantic pairs are
# experiment=contrastive_semantic; `bench report --experiment paper` pools both into the two tables.
name: contrastive
methods: [naricp_p2pv1, naricp_p2pv1_contrastive, naricp_p2pv2, naricp_p2pv2_contrastive,
          naricp_p2l, naricp_p2l_contrastive, naricp_gicp, naricp_gicp_contrastive,
          naricp_p2pv1_plus, naricp_p2pv1_plus_contrastive, naricp_p2pv2_plus, naricp_p2pv2_plus_contrastive,
          naricp_p2l_plus, naricp_p2l_plus_contrastive, naricp_gicp_plus, naricp_gicp_plus_contrastive]
datasets: [synthetic, street_sim]
data_overrides:
  synthetic: {object_points: 32}
  street_sim: {object_points: 32}
