"""The settings of a NAR-*ICP model: the paper's, CLRS's (named as CLRS names them) and those beyond
both (each says so). Defaults are the behaviour before each option existed; the method configs
(``bench/conf/base/naricp.yaml``) choose the values the harness runs."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class NARConfig:
    hidden: int = 64
    processor: str = "triplet_mpnn"
    triplet_fts: int = 8
    #: node-message reduction of the MPNN processors: "max" (CLRS, the paper) or "mean" (ablation)
    aggregation: str = "max"
    #: the processor's graph: "full" (CLRS's: every node receives from every node, itself included;
    #: triplets over all nodes) or "bipartite" (messages only across the clouds: a departure, the
    #: behaviour before this option). See processors/__init__.py
    graph: str = "full"
    use_ln: bool = True
    heads: int = 1
    feat_dim: int = 0
    #: encode the input coordinates (the ``x`` probe); False: the node features alone are the input nodes (the
    #: paper's integration experiment: contrastive embeddings in, the coordinates only in the hints)
    use_coords: bool = True
    use_pos: bool = True
    adj_decoder: str = "pointer"
    residual_positions: bool = True
    alpha: float = 1.0
    direction: str = "tgt_to_src"
    max_iterations: int = 15
    plus: bool = False
    #: > 0: add rotation-invariant shape descriptors (centroid + k-NN distances) as input node probes
    descriptor_k: int = 0
    #: with ``descriptor_k > 0``: add the per-dimension differences ``|d_i - d_j|`` of the two
    #: end nodes' shape descriptors as a static edge input probe (not in the paper)
    descriptor_edges: bool = False
    #: how the output decoders place the final moved source: "offset" (a regressed offset to the
    #: current moved source, like every hint step) or "pointer" (each source node's softmax over the
    #: target nodes with the final correspondences' logits, times the target positions: the moved
    #: source is read off the predicted final correspondences; not in the paper)
    out_positions: str = "offset"
    #: recompute each step's activations in backward (torch.utils.checkpoint): peak memory of one
    #: step instead of all of them, for large graphs; same numbers
    grad_checkpoint: bool = False
    #: stop-flag loss: "mask" (weighted BCE with the sequence's w_pos: the paper's termination
    #: paragraph, "a separate mask probe") or "categorical" (plain CE, the probe table)
    stop_loss: str = "mask"
    #: weight of the output (and ground-truth step) losses relative to the hint losses
    output_weight: float = 1.0
    #: how decoded hints are fed back to the next step in training (CLRS's ``hint_repred_mode``):
    #: "soft" (CLRS's default: the decoded probabilities and values, with gradients through them) or
    #: "detach" (the same values, gradients stopped: the behaviour before this option)
    hint_repred_mode: str = "detach"
    #: loss of the correspondence pointer probes (hint ``adj`` and output ``adj_final``): "weighted_bce"
    #: (the paper's mask loss on the pointer's probabilities) or "ce" (CLRS's pointer loss: cross entropy of
    #: each target's softmax over the sources); "ce" needs ``adj_decoder: pointer``
    adj_loss: str = "weighted_bce"
    #: decoder of the correspondence probes: "additive" (``l1(h_a) + l2(h_b) + l3(e_ab)``: in a softmax over the
    #: candidates the node terms cancel, so only the edge features rank them) or "clrs" (CLRS's decoder of a node
    #: pointer, ``w . max(p1(h_a), p2(h_b) + p3(e_ab))``: the two ends' embeddings interact)
    pointer_head: str = "additive"
    #: unit of the edge input ``pdist`` (the distance between the current moved source and the target, computed
    #: from the state): "span" (the pair's min-max span, as every coordinate: nearest-neighbour gaps read ~1e-2 and
    #: a linear encoder needs weights ~1e2 to rank candidates by them) or "nn" (the pair's mean initial
    #: nearest-neighbour distance, so that those gaps read ~1). An input, not a probe: no loss changes
    pdist_unit: str = "span"
    #: the MSE scale of the graph scalar probes (error, iterations); None: ``alpha``, as every scalar probe (the
    #: paper's single alpha). ``alpha`` is sized for scaled coordinates that err ~1e-2; the error probe's sigmoid
    #: errs ~0.4, so with alpha 100 its term is ~10x all the others together
    graph_alpha: float | None = None
    #: with ``residual_positions``: start the position decoders at zero (weights and bias), so that an untrained
    #: model predicts "no move" rather than random offsets of ~0.5 of the pair's span (not in the paper or CLRS)
    zero_init_offsets: bool = False
    #: processor rounds per hint step (CLRS's ``nb_msg_passing_steps``; 1 there by default, as in the paper). A
    #: step of ICP needs at least two: a target hears its correspondent's position, then every node hears the
    #: fitted motion; with one round a P2 step must fit the transform from a hidden state one round old
    msg_passing_steps: int = 1
    #: the moved-source hint: "regressed" (decoded by a linear head, the paper's scalar node probe) or "procrustes"
    #: (not in the paper or CLRS: the rigid fit of the source to the targets through the step's decoded
    #: correspondences, each target's expected source under its pointer, as the P2P teacher's transform step
    #: computes it, blended by the decoded phase: a correspondence step keeps the current moved source). The
    #: model then learns the correspondences; the fit is exact and differentiable (weighted SVD)
    hint_positions: str = "regressed"
