# @package _global_
# Paper "Ablation: processors" (table tab:ablation_model, figure fig:ablation_model): NAR-P2Pv2 and NAR-P2Pv2+ on the
# synthetic set with each processor of the paper's list: PGN, GAT (full graph), Triplet-MPNN (the default),
# GATv2 (full graph) and MPNN. The Triplet-MPNN rows are naricp_p2pv2 / naricp_p2pv2_plus themselves (the same
# model as in experiment=algorithms / ground_truth_step: trained once, shared).
name: ablation_processors
methods: [icp_one_step, p2p_icp, naricp_p2pv2_pgn, naricp_p2pv2_gat, naricp_p2pv2, naricp_p2pv2_gatv2, naricp_p2pv2_mpnn,
          naricp_p2pv2_plus_pgn, naricp_p2pv2_plus_gat, naricp_p2pv2_plus, naricp_p2pv2_plus_gatv2,
          naricp_p2pv2_plus_mpnn]
datasets: [synthetic]
method_variants:
  naricp_p2pv2_pgn: {base: naricp_p2pv2, processor: pgn}
  naricp_p2pv2_gat: {base: naricp_p2pv2, processor: gat}
  naricp_p2pv2_gatv2: {base: naricp_p2pv2, processor: gatv2}
  naricp_p2pv2_mpnn: {base: naricp_p2pv2, processor: mpnn}
  naricp_p2pv2_plus_pgn: {base: naricp_p2pv2_plus, processor: pgn}
  naricp_p2pv2_plus_gat: {base: naricp_p2pv2_plus, processor: gat}
  naricp_p2pv2_plus_gatv2: {base: naricp_p2pv2_plus, processor: gatv2}
  naricp_p2pv2_plus_mpnn: {base: naricp_p2pv2_plus, processor: mpnn}
