"""Processors of NAR-*ICP (CLRS conventions) over one of two graphs, ``graph``.

Nodes: ``N`` source nodes, then ``M`` target nodes, ``L = N + M`` in all; node
embeddings are ``(B, L, H)`` with the source nodes first. Edge inputs: ``edge_fts (B,
N, M, H)``, one embedding per source->target pair (the only pairs any input or hint
edge probe of NAR-*ICP is defined on), zero on pairs touching padding.

Every processor maps ``(node_fts (B, L, H), edge_fts (B, N, M, H), graph_fts (B, H),
hidden (B, L, H), src_mask (B, N), tgt_mask (B, M), adj (B, N, M) or None)`` to
``(hidden' (B, L, H), edge_hidden or None)``; ``edge_out="cross"`` (what the model's
decoders read) gives the source->target block ``(B, N, M, H)``, ``edge_out="all"``
(``graph="full"`` only) every pair ``(B, L, L, H)``. Padded nodes are excluded from
every aggregation (``-inf`` before a max, ``0`` weight in a softmax), so they cannot
influence real nodes: a padded batch computes, on its real nodes, what CLRS computes
on the graph of the real nodes alone (tests/test_clrs_parity.py).

``graph="full"`` (the default): CLRS's graph, the paper's ``triplet_mpnn``
--------------------------------------------------------------------------
Every real node receives a message from every real node: its own cloud, the other
cloud, itself (CLRS's ``MPNN`` sets the adjacency to all ones). The ``L x L`` edge
features are ``edge_fts`` on the source->target block and zero on every other pair
(same-cloud pairs, self pairs, the target->source block): CLRS starts ``edge_fts`` at
zero and only the encoders of probes add to it, so a pair no edge probe covers carries
zero. (Had the probes been ``L x L`` arrays holding 0 off the block, CLRS's linear
encoders would give those pairs their biases instead.) CLRS's index conventions are
kept: in the MPNN the message to receiver ``j`` from sender ``i`` reads ``e[i, j]``
(so targets receive their sources' edges and sources receive zero edge features), in
the GATs row ``i`` attends over columns ``j`` with ``e[i, j]`` (so sources see the
edges). The PGN aggregates over CLRS's adjacency of a
mask probe: self-loops plus the symmetrised correspondences ``adj > 0.5``.

Triplets run over all ``L`` nodes: ``t[i, j, k] = t1(z_i) + t2(z_j) + t3(z_k) +
te1(e_ij) + te2(e_ik) + te3(e_jk) + tg(g)``, ``tri[j, k] = relu(o3(max_i t[i, j,
k]))``. Never materialised: since ``e`` is non-zero only from a source to a target, a
third node ``i`` that is a target sees ``te1(0) + te2(0)`` = the biases ``b1 + b2``
whatever ``j, k``, and a source ``i`` sees ``e_ij`` only for a target ``j`` and
``e_ik`` only for a target ``k``. With ``P = t1(z)``, ``E1 = te1(edge_fts)``, ``E2 =
te2(edge_fts)`` (biases included) and ``cT = max_{i in tgt} P_i + b1 + b2``:

* ``j`` source, ``k`` target (the decoders' block): ``max(max_{i in src} [P_i +
  E2[i, k]] + b1, cT)``: ``O(B N M F)``;
* both sources: ``max(max_{i in src} P_i + b1 + b2, cT)``; ``j`` target, ``k``
  source: ``max(max_{i in src} [P_i + E1[i, j]] + b2, cT)``;
* both targets: ``max(max_{i in src} [P_i + E1[i, j] + E2[i, k]], cT)``: a max-plus
  product of two ``(B, N, M, F)`` tensors over the sources, computed in chunks of
  ``j`` by :func:`max_plus` (its backward scatters the gradient to the arg-max, so
  nothing of size ``B N M^2 F`` is kept); only ``edge_out="all"`` needs it.

On the decoders' block ``te1`` acts only through its bias (``e_ij = 0`` for a source
``j``): its weight reaches only the blocks the decoders do not read (zero gradient).

Exact (no approximation), memory ``O(B L^2 H)``. The node messages are CLRS's dense
``(B, L, L, H)`` messages; one such tensor per step is kept for backward (the first
message layer recomputes its input sums; the max keeps arg-max indices): with the max
aggregation both message layers and the max are one autograd function,
:func:`.autograd.max_messages`, with the mean :class:`.autograd._FirstMessageLayer`.

``graph="bipartite"``: a departure from CLRS, kept as an option (the behaviour before it)
-----------------------------------------------------------------------------------------
Node messages only between a source node ``a`` and a target node ``b`` (the paper's
correspondence edges), one embedding ``e[a, b]`` per pair used in both directions.
This is CLRS's ``PGN`` (``triplet_pgn`` with triplets) given the bipartite adjacency
``A[a, b] = A[b, a] = 1`` and symmetric edge features ``e[a, b] = e[b, a]``, tested as
such. Its triplets: for ``(j, k) = (a, b)``, a third node ``i`` that is a *target*
has ``e_ib`` a non-edge (``te2(0)`` = its bias) and only ``e_ia = e[a, i]`` varies;
for ``i`` a *source*, ``e_ia`` is a non-edge and only ``e_ib = e[i, b]`` varies. So,
exactly,

    max_i t[i, a, b] = t2(z_a) + t3(z_b) + te3(e_ab) + tg(g)
                       + max( max_{i in tgt} [t1(z_i) + te1(e[a, i])] + te2.bias,
                              max_{i in src} [t1(z_i) + te2(e[i, b])] + te1.bias )

where the two inner maxima are ``(B, N, F)`` and ``(B, M, F)`` tensors made from
``(B, N, M, F)`` ones: memory and time ``O(B N M F)`` instead of ``O(B (N+M)^3 F)``.

:class:`bench.perf.naive_processor.NaiveDenseTripletMPNN` computes both graphs the
dense CLRS way (same parameters, the ``(B, L, L, L, F)`` triplet tensor) for the
equivalence tests and the benchmark ``python -m bench.perf.processor``.

Departures from CLRS on purpose (each class says which): padding is masked (CLRS has
none); a max over an empty set is 0 (CLRS: ``-1e6`` through ``o2``: only a PGN node
without any neighbour, impossible in the full graph, which has self-loops); the GATs
pass the aggregate through one more linear layer ``o2`` (CLRS adds it directly: ``o2 =
identity`` is CLRS's GAT), and GATv2's attention vector is one dense ``H -> heads``
map (CLRS: one ``H/heads -> 1`` map per head, i.e. a block-diagonal one).

Layout: the shared masked reductions, adjacencies and base class :mod:`.common`; the
memory-saving autograd functions (the max-plus product, the recomputed first message layer)
:mod:`.autograd`; the message-passing family (MPNN, Triplet-MPNN, PGN) :mod:`.mpnn`; the
attention family (GAT, GATv2) :mod:`.gat`; here, the registry :data:`PROCESSORS` and
:func:`make_processor`.
"""
from __future__ import annotations

from torch import nn

from .gat import GAT, GATv2
from .mpnn import MPNN, PGN, TripletMPNN

__all__ = ["GAT", "GATv2", "MPNN", "PGN", "PROCESSORS", "TripletMPNN", "make_processor"]


PROCESSORS: dict[str, type[nn.Module]] = {
    "triplet_mpnn": TripletMPNN,
    "mpnn": MPNN,
    "pgn": PGN,
    "gat": GAT,
    "gatv2": GATv2,
}


def make_processor(name: str, hidden: int, **kw) -> nn.Module:
    """The processor registered under ``name`` (``triplet_mpnn``, ``mpnn``, ``pgn``,
    ``gat``, ``gatv2``); ``graph`` is ``"full"`` or ``"bipartite"`` (this package's docstring)."""
    from ....api import BenchError

    if name not in PROCESSORS:
        raise BenchError(f"unknown processor {name!r}; known: {', '.join(PROCESSORS)}")
    cls = PROCESSORS[name]
    if cls in (GAT, GATv2):
        kw = {k: v for k, v in kw.items() if k in ("use_ln", "heads", "graph")}
    elif cls is TripletMPNN:
        kw = {k: v for k, v in kw.items() if k in ("use_ln", "triplet_fts", "aggregation", "graph")}
    else:
        kw = {k: v for k, v in kw.items() if k in ("use_ln", "aggregation", "graph")}
    return cls(hidden, **kw)
