# @package _global_
# The "+" claim on the paper's synthetic set at CPU scale (reports/naricp_claim.md, section "Synthetic"):
# naricp_p2pv2_plus and naricp_p2pv1_plus against their teacher p2p_icp (same 10 iterations, same test pairs).
# Points uniform in [-40, 40]^3, rotations up to 90 deg (the large relative motions the paper's synthetic set is
# about), translations up to 10 m, 32 points per cloud so that each model trains in about 5 minutes (quick sizes:
# 256/32/64 pairs, hidden 32, 400 steps).
# Two options beyond the paper make the win possible; with the paper's inputs the same run loses (see the report):
#  * descriptor_k / descriptor_edges: rotation-invariant shape descriptors (distance to the centroid and the 8
#    nearest-neighbour distances) as node probes and, per edge, their normalised differences;
#  * out_positions: pointer: the final moved source is read off the final correspondences (argmax at inference)
#    instead of a regressed offset; the transform is still the SVD between the input source and the predicted
#    moved source, weighted by the pointer's confidence.
# Caveat (in the report): on this noise-free set, matching descriptors with no learning at all
# (the descriptor_match row, k = 8) registers every pair exactly.
name: naricp_claim_synthetic
methods: [identity, constant_motion, descriptor_match, icp_one_step, p2p_icp, naricp_p2pv2_plus, naricp_p2pv1_plus]
datasets: [synthetic]
data_overrides:
  synthetic:
    num_points: 32
    rotation_max_deg: 90.0
method_overrides:
  naricp_p2pv2_plus: {descriptor_k: 8, descriptor_edges: true, out_positions: pointer}
  naricp_p2pv1_plus: {descriptor_k: 8, descriptor_edges: true, out_positions: pointer}
