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
message layer recomputes its input sums, :class:`_FirstMessageLayer`; the max keeps
arg-max indices).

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
"""
from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as Fn

Tensor = torch.Tensor
NEG = -1e9
#: the graphs a processor runs on (module docstring)
GRAPHS = ("full", "bipartite")
#: elements of one chunk of the max-plus product (``B * N * chunk * M * F``)
MAX_PLUS_CHUNK = 1 << 22


def _masked_mean(x: Tensor, mask: Tensor, dim: int) -> Tensor:
    """Mean of ``x`` over ``dim`` where ``mask`` is True; 0 where none is."""
    m = mask.to(x.dtype)
    return (x * m).sum(dim) / m.sum(dim).clamp_min(1)


def _masked_max(x: Tensor, mask: Tensor, dim: int) -> Tensor:
    """Max of ``x`` over ``dim`` where ``mask`` (broadcastable, bool) is True; 0 where none is."""
    out = x.masked_fill(~mask, NEG).amax(dim)
    any_ = mask.any(dim)
    return torch.where(any_, out, torch.zeros_like(out))


def _neg_max(x: Tensor, mask: Tensor, dim: int) -> Tensor:
    """Max of ``x`` over ``dim`` where ``mask`` is True; ``~NEG`` where none is (a term a
    later maximum with a real one drops)."""
    return x.masked_fill(~mask, NEG).amax(dim)


def _absent(edge_fts: Tensor) -> Tensor:
    """The zero edge features of a pair no edge probe covers, ``(H,)``: ``lin(_absent(e))``
    is exactly ``lin.bias``, and ``lin.weight`` gets its (zero) gradient instead of none."""
    return edge_fts.new_zeros(edge_fts.shape[-1])


def _check_graph(graph: str) -> str:
    if graph not in GRAPHS:
        raise ValueError(f"graph must be one of {GRAPHS}, got {graph!r}")
    return graph


def cross_to_full(x: Tensor, N: int, M: int) -> Tensor:
    """``(B, N, M, C)`` -> ``(B, L, L, C)``: ``x`` on the source->target block, zero elsewhere."""
    return Fn.pad(x, (0, 0, N, 0, 0, M))


def full_adjacency(src_mask: Tensor, tgt_mask: Tensor, adj: Tensor | None = None) -> Tensor:
    """``(B, L, L)`` bool, sender x receiver, over the real nodes: every pair (CLRS's MPNN),
    or with ``adj (B, N, M)`` CLRS's adjacency of a mask probe: self-loops plus the
    symmetrised ``adj > 0.5``."""
    mask = torch.cat([src_mask, tgt_mask], 1)
    m = mask[:, :, None] & mask[:, None, :]
    if adj is not None:
        B, N, M = adj.shape
        a = cross_to_full((adj > 0.5)[..., None], N, M)[..., 0]
        eye = torch.eye(N + M, dtype=torch.bool, device=adj.device)
        m = m & (a | a.transpose(1, 2) | eye)
    return m


class _MaxPlus(torch.autograd.Function):
    @staticmethod
    def forward(ctx, a: Tensor, c: Tensor, chunk: int) -> Tensor:
        B, I, J, F = a.shape
        K = c.shape[2]
        step = max(1, chunk // max(1, B * I * K * F))
        out = a.new_empty(B, J, K, F)
        idx = torch.empty(B, J, K, F, dtype=torch.long, device=a.device)
        for j0 in range(0, J, step):
            j1 = min(J, j0 + step)
            v, ix = (a[:, :, j0:j1, None, :] + c[:, :, None, :, :]).max(1)
            out[:, j0:j1], idx[:, j0:j1] = v, ix
        ctx.save_for_backward(idx)
        ctx.I = I
        return out

    @staticmethod
    def backward(ctx, g: Tensor):
        (idx,) = ctx.saved_tensors
        B, J, K, F = g.shape
        ga = gc = None
        if ctx.needs_input_grad[0]:  # ga[b, idx[b,j,k,f], j, f] += g[b, j, k, f]
            ga = g.new_zeros(B, ctx.I, J, F).scatter_add_(1, idx.transpose(1, 2), g.transpose(1, 2))
        if ctx.needs_input_grad[1]:  # gc[b, idx[b,j,k,f], k, f] += g[b, j, k, f]
            gc = g.new_zeros(B, ctx.I, K, F).scatter_add_(1, idx, g)
        return ga, gc, None


def max_plus(a: Tensor, c: Tensor, chunk: int = MAX_PLUS_CHUNK) -> Tensor:
    """``out[b, j, k, f] = max_i a[b, i, j, f] + c[b, i, k, f]`` (``a (B, I, J, F)``, ``c (B,
    I, K, F)``) in chunks of ``j`` of about ``chunk`` elements: peak memory ``O(B (J K + I
    chunk) F)``, never ``B I J K F``. Backward sends each output's gradient to its arg-max
    (one of them on ties). Mask an ``i`` out by filling ``a`` with ``NEG`` there."""
    return _MaxPlus.apply(a, c, chunk)


class _FirstMessageLayer(torch.autograd.Function):
    """``lin1(relu(pre))`` with ``pre[b, i, j] = send[b, i] + recv[b, j] (+ cross[b, i, j - N]
    for a source ``i`` and a target ``j``)``, ``(B, L, L, H)``; backward recomputes ``pre``
    (additions only) instead of keeping it: one ``(B, L, L, H)`` tensor less per step."""

    @staticmethod
    def _pre(send: Tensor, recv: Tensor, cross: Tensor, N: int) -> Tensor:
        pre = send[:, :, None] + recv[:, None, :]
        pre[:, :N, N:] += cross
        return torch.relu_(pre)

    @staticmethod
    def forward(ctx, send: Tensor, recv: Tensor, cross: Tensor, weight: Tensor, bias: Tensor, N: int) -> Tensor:
        ctx.save_for_backward(send, recv, cross, weight)
        ctx.N = N
        return Fn.linear(_FirstMessageLayer._pre(send, recv, cross, N), weight, bias)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, g: Tensor):
        send, recv, cross, weight = ctx.saved_tensors
        N = ctx.N
        r = _FirstMessageLayer._pre(send, recv, cross, N)
        g_w = g.flatten(0, 2).T @ r.flatten(0, 2)
        g_b = g.sum((0, 1, 2))
        gr = (g @ weight).masked_fill_(r <= 0, 0)
        del r
        return gr.sum(2), gr.sum(1), gr[:, :N, N:].contiguous(), g_w, g_b, None


class _Base(nn.Module):
    """Shared pieces: ``z = [node_fts, hidden]``, output ``o1(z) + o2(agg)``, ReLU, LayerNorm."""

    def __init__(self, hidden: int, use_ln: bool = True, graph: str = "full"):
        super().__init__()
        self.hidden = hidden
        self.graph = _check_graph(graph)
        self.o1 = nn.Linear(2 * hidden, hidden)
        self.o2 = nn.Linear(hidden, hidden)
        self.ln = nn.LayerNorm(hidden) if use_ln else nn.Identity()

    def _finish(self, z: Tensor, agg: Tensor) -> Tensor:
        return self.ln(torch.relu(self.o1(z) + self.o2(agg)))

    def _check_edge_out(self, edge_out: str) -> None:
        if edge_out not in ("cross", "all"):
            raise ValueError(f"edge_out must be 'cross' or 'all', got {edge_out!r}")
        if edge_out == "all" and self.graph != "full":
            raise ValueError("edge_out='all' needs graph='full' (the bipartite graph has source-target edges only)")

    def extra_repr(self) -> str:
        return f"graph={self.graph!r}"


class MPNN(_Base):
    """CLRS MPNN/PGN core (``PGN`` in CLRS's processors.py), max aggregation.

    Message to receiver ``r`` from sender ``s`` over edge ``e``:
    ``MLP(relu(m_r(z_r) + m_s(z_s) + m_e(e) + m_g(g)))``, ``MLP = [H, H]``; ``m_r`` is
    CLRS's ``m_1``, ``m_s`` its ``m_2``. ``graph="full"``: every real node to every real
    node (CLRS's ``MPNN``: adjacency all ones), ``e`` the ``L x L`` edge features; with
    triplets this is CLRS's ``triplet_mpnn``. ``graph="bipartite"``: every source-target
    pair, both directions, one symmetric ``e`` (CLRS's ``PGN`` with that adjacency).
    ``restrict_to_adj`` (PGN): aggregate only over the current correspondence graph
    ``adj > 0.5`` (plus self-loops on the full graph, as CLRS's adjacency of a mask probe).
    Departures from CLRS: padding is masked; a node with nothing to aggregate gets 0
    (CLRS: ``-1e6``; only a bipartite PGN node without correspondences); the PGN
    thresholds ``adj`` at 0.5 (CLRS: ``> 0``, the same on hard masks).
    """

    restrict_to_adj = False

    def __init__(self, hidden: int, use_ln: bool = True, use_triplets: bool = False, triplet_fts: int = 8,
                 aggregation: str = "max", graph: str = "full"):
        super().__init__(hidden, use_ln, graph)
        H = hidden
        if aggregation not in ("max", "mean"):
            raise ValueError(f"aggregation must be 'max' or 'mean', got {aggregation!r}")
        self.reduce = _masked_max if aggregation == "max" else _masked_mean
        self.m_recv = nn.Linear(2 * H, H)
        self.m_send = nn.Linear(2 * H, H)
        self.m_e = nn.Linear(H, H)
        self.m_g = nn.Linear(H, H)
        self.msg_mlp = nn.Sequential(nn.Linear(H, H), nn.ReLU(), nn.Linear(H, H))
        self.use_triplets = use_triplets
        if use_triplets:
            F = triplet_fts
            self.t1, self.t2, self.t3 = nn.Linear(2 * H, F), nn.Linear(2 * H, F), nn.Linear(2 * H, F)
            self.te1, self.te2, self.te3 = nn.Linear(H, F), nn.Linear(H, F), nn.Linear(H, F)
            self.tg = nn.Linear(H, F)
            self.o3 = nn.Linear(F, H)

    # -- node messages: bipartite -------------------------------------------------------
    def _edge_mask(self, src_mask: Tensor, tgt_mask: Tensor, adj: Tensor | None) -> Tensor:
        m = src_mask[:, :, None] & tgt_mask[:, None, :]
        if self.restrict_to_adj and adj is not None:
            m = m & (adj > 0.5)
        return m

    def messages(self, z: Tensor, edge_fts: Tensor, graph_fts: Tensor, N: int,
                 emask: Tensor) -> Tensor:
        zs, zt = z[:, :N], z[:, N:]
        base = self.m_e(edge_fts) + self.m_g(graph_fts)[:, None, None, :]  # (B,N,M,H)
        to_src = self.msg_mlp(torch.relu(base + self.m_recv(zs)[:, :, None] + self.m_send(zt)[:, None, :]))
        agg_src = self.reduce(to_src, emask[..., None], 2)  # (B,N,H)
        to_tgt = self.msg_mlp(torch.relu(base + self.m_recv(zt)[:, None, :] + self.m_send(zs)[:, :, None]))
        agg_tgt = self.reduce(to_tgt, emask[..., None], 1)  # (B,M,H)
        return torch.cat([agg_src, agg_tgt], 1)

    # -- node messages: full ------------------------------------------------------------
    def messages_full(self, z: Tensor, edge_fts: Tensor, graph_fts: Tensor, amask: Tensor) -> Tensor:
        """CLRS's dense messages ``(B, L sender, L receiver, H)``, reduced over the real
        senders (``amask (B, L, L)``). One ``(B, L, L, H)`` tensor is kept for backward
        (the inner ReLU's output): the first layer recomputes its input in backward
        (:class:`_FirstMessageLayer`), the mask is applied in place, and the max keeps
        arg-max indices, not its input."""
        N = edge_fts.shape[1]
        lin1, lin2 = self.msg_mlp[0], self.msg_mlp[2]
        send = self.m_send(z) + (self.m_g(graph_fts) + self.m_e(_absent(edge_fts)))[:, None]
        cross = Fn.linear(edge_fts, self.m_e.weight)  # the only pairs with edge features
        h1 = _FirstMessageLayer.apply(send, self.m_recv(z), cross, lin1.weight, lin1.bias, N)
        msgs = lin2(torch.relu(h1))
        if self.reduce is _masked_mean:
            return _masked_mean(msgs, amask[..., None], 1)
        if not bool(amask.all()):
            msgs = msgs.masked_fill_(~amask[..., None], NEG)
        out = msgs.max(1).values
        return torch.where(amask.any(1)[..., None], out, torch.zeros_like(out))

    # -- triplets -------------------------------------------------------------------
    def triplets(self, z: Tensor, edge_fts: Tensor, graph_fts: Tensor, N: int,
                 src_mask: Tensor, tgt_mask: Tensor) -> Tensor:
        """Factorised exact bipartite triplet edge embeddings ``(B, N, M, H)`` (module docstring)."""
        zs, zt = z[:, :N], z[:, N:]
        e1, e2 = self.te1(edge_fts), self.te2(edge_fts)  # (B,N,M,F)
        third_tgt = _masked_max(e1 + self.t1(zt)[:, None, :], tgt_mask[:, None, :, None], 2) + self.te2.bias
        third_src = _masked_max(e2 + self.t1(zs)[:, :, None], src_mask[:, :, None, None], 1) + self.te1.bias
        best = torch.maximum(third_tgt[:, :, None, :], third_src[:, None, :, :])  # (B,N,M,F)
        tri = (self.t2(zs)[:, :, None] + self.t3(zt)[:, None, :] + self.te3(edge_fts)
               + self.tg(graph_fts)[:, None, None, :] + best)
        return torch.relu(self.o3(tri))

    def triplets_full(self, z: Tensor, edge_fts: Tensor, graph_fts: Tensor, src_mask: Tensor, tgt_mask: Tensor,
                      edge_out: str = "cross") -> Tensor:
        """Exact triplet edge embeddings of the full graph (module docstring): the
        source->target block ``(B, N, M, H)`` or, ``edge_out="all"``, every pair ``(B, L, L, H)``."""
        B, N, M, _ = edge_fts.shape
        p = self.t1(z)
        ps, pt = p[:, :N], p[:, N:]
        absent = _absent(edge_fts)
        b1, b2 = self.te1(absent), self.te2(absent)  # the embeddings of an absent edge (= the biases)
        c_t = _neg_max(pt, tgt_mask[..., None], 1) + b1 + b2  # (B,F): a target third node
        e2 = self.te2(edge_fts)  # (B,N,M,F)
        st = torch.maximum(_neg_max(ps[:, :, None] + e2, src_mask[:, :, None, None], 1) + b1, c_t[:, None])  # (B,M,F)
        t2, t3, tg = self.t2(z), self.t3(z), self.tg(graph_fts)
        if edge_out == "cross":
            tri = t2[:, :N, None] + t3[:, None, N:] + self.te3(edge_fts) + tg[:, None, None] + st[:, None]
            return torch.relu(self.o3(tri))
        F = p.shape[-1]
        a = ps[:, :, None] + self.te1(edge_fts)  # (B,N,M,F): P_i + E1[i, j]
        c_s = _neg_max(ps, src_mask[..., None], 1) + b1 + b2
        ts = torch.maximum(_neg_max(a, src_mask[:, :, None, None], 1) + b2, c_t[:, None])  # (B,M,F) over j
        tt = torch.maximum(max_plus(a.masked_fill(~src_mask[:, :, None, None], NEG), e2), c_t[:, None, None])
        best = torch.cat([torch.cat([torch.maximum(c_s, c_t)[:, None, None].expand(B, N, N, F),
                                     st[:, None].expand(B, N, M, F)], 2),
                          torch.cat([ts[:, :, None].expand(B, M, N, F), tt], 2)], 1)  # (B,L,L,F)
        tri = (t2[:, :, None] + t3[:, None, :] + (tg + self.te3(absent))[:, None, None]
               + cross_to_full(Fn.linear(edge_fts, self.te3.weight), N, M) + best)
        return torch.relu(self.o3(tri))

    def forward(self, node_fts: Tensor, edge_fts: Tensor, graph_fts: Tensor, hidden: Tensor,
                src_mask: Tensor, tgt_mask: Tensor, adj: Tensor | None = None,
                edge_out: str = "cross") -> tuple[Tensor, Tensor | None]:
        self._check_edge_out(edge_out)
        N = edge_fts.shape[1]
        z = torch.cat([node_fts, hidden], -1)
        if self.graph == "full":
            amask = full_adjacency(src_mask, tgt_mask, adj if self.restrict_to_adj else None)
            out = self._finish(z, self.messages_full(z, edge_fts, graph_fts, amask))
            tri = (self.triplets_full(z, edge_fts, graph_fts, src_mask, tgt_mask, edge_out)
                   if self.use_triplets else None)
            return out, tri
        agg = self.messages(z, edge_fts, graph_fts, N, self._edge_mask(src_mask, tgt_mask, adj))
        out = self._finish(z, agg)
        tri = self.triplets(z, edge_fts, graph_fts, N, src_mask, tgt_mask) if self.use_triplets else None
        return out, tri


class TripletMPNN(MPNN):
    """MPNN + triplet edge embeddings (the paper's processor, CLRS's ``triplet_mpnn`` on
    ``graph="full"``; triplet features 8)."""

    def __init__(self, hidden: int, use_ln: bool = True, triplet_fts: int = 8, aggregation: str = "max",
                 graph: str = "full"):
        super().__init__(hidden, use_ln, use_triplets=True, triplet_fts=triplet_fts, aggregation=aggregation,
                         graph=graph)


class PGN(MPNN):
    """Pointer-graph network: MPNN aggregating only over the current correspondences
    (CLRS's ``PGN``; on ``graph="full"`` over CLRS's adjacency: self-loops + both directions)."""

    restrict_to_adj = True


class GAT(_Base):
    """CLRS GAT, ``heads`` attention heads; ``graph="full"``: CLRS's ``GATFull`` (every
    real node attends over every real node, row ``r`` over columns ``s`` with ``e[r, s]``),
    ``graph="bipartite"``: every source-target pair, one symmetric ``e``.
    Logits ``leaky_relu(a_r(z_r) + a_s(z_s) + a_e(e) + a_g(g))`` (v1; CLRS's ``a_1, a_2``) or
    ``w . leaky_relu(W_r z_r + W_s z_s + W_e e + W_g g)`` (v2, Brody et al.; CLRS's
    ``w_2, w_1``). Departures from CLRS: the aggregate passes through ``o2`` before it is
    added to ``o1(z)`` (CLRS's ``skip``); with ``o2 = identity`` this is CLRS's GAT. GATv2's
    ``w`` is one dense ``H -> heads`` map (CLRS: one per head on its slice; equal with one
    head, or a block-diagonal ``w``)."""

    v2 = False

    def __init__(self, hidden: int, use_ln: bool = True, heads: int = 1, graph: str = "full"):
        super().__init__(hidden, use_ln, graph)
        H = hidden
        self.heads = heads
        width = H if self.v2 else heads
        self.a_recv, self.a_send = nn.Linear(2 * H, width), nn.Linear(2 * H, width)
        self.a_e, self.a_g = nn.Linear(H, width), nn.Linear(H, width)
        if self.v2:
            self.w = nn.Linear(H, heads)
        self.value = nn.Linear(2 * H, H)

    def _logits(self, base: Tensor) -> Tensor:
        if self.v2:
            return self.w(nn.functional.leaky_relu(base))
        return nn.functional.leaky_relu(base)

    def _forward_full(self, z: Tensor, edge_fts: Tensor, graph_fts: Tensor, src_mask: Tensor, tgt_mask: Tensor):
        B, N, M, H = edge_fts.shape
        L, h = N + M, self.heads
        base = (self.a_recv(z)[:, :, None] + self.a_send(z)[:, None, :]
                + (self.a_g(graph_fts) + self.a_e(_absent(edge_fts)))[:, None, None]
                + cross_to_full(Fn.linear(edge_fts, self.a_e.weight), N, M))  # (B, L recv, L send, width)
        amask = full_adjacency(src_mask, tgt_mask)[..., None]  # symmetric: receiver x sender as well
        att = torch.softmax(self._logits(base).masked_fill(~amask, NEG), 2) * amask
        v = self.value(z).reshape(B, L, h, H // h)
        agg = torch.einsum("brsh,bshd->brhd", att, v).reshape(B, L, H)
        return self._finish(z, agg), None

    def forward(self, node_fts, edge_fts, graph_fts, hidden, src_mask, tgt_mask, adj=None, edge_out="cross"):
        self._check_edge_out(edge_out)
        B, N, M, H = edge_fts.shape
        h = self.heads
        z = torch.cat([node_fts, hidden], -1)
        if self.graph == "full":
            return self._forward_full(z, edge_fts, graph_fts, src_mask, tgt_mask)
        zs, zt = z[:, :N], z[:, N:]
        base = self.a_e(edge_fts) + self.a_g(graph_fts)[:, None, None]
        emask = (src_mask[:, :, None] & tgt_mask[:, None, :])[..., None]
        v = self.value(z).reshape(B, N + M, h, H // h)
        vs, vt = v[:, :N], v[:, N:]
        lg_src = self._logits(base + self.a_recv(zs)[:, :, None] + self.a_send(zt)[:, None, :])  # (B,N,M,h)
        att = torch.softmax(lg_src.masked_fill(~emask, NEG), 2) * emask
        agg_src = torch.einsum("bnmh,bmhd->bnhd", att, vt).reshape(B, N, H)
        lg_tgt = self._logits(base + self.a_recv(zt)[:, None, :] + self.a_send(zs)[:, :, None])
        att = torch.softmax(lg_tgt.masked_fill(~emask, NEG), 1) * emask
        agg_tgt = torch.einsum("bnmh,bnhd->bmhd", att, vs).reshape(B, M, H)
        return self._finish(z, torch.cat([agg_src, agg_tgt], 1)), None


class GATv2(GAT):
    v2 = True


PROCESSORS: dict[str, type[nn.Module]] = {
    "triplet_mpnn": TripletMPNN,
    "mpnn": MPNN,
    "pgn": PGN,
    "gat": GAT,
    "gatv2": GATv2,
}


def make_processor(name: str, hidden: int, **kw) -> nn.Module:
    """The processor registered under ``name`` (``triplet_mpnn``, ``mpnn``, ``pgn``,
    ``gat``, ``gatv2``); ``graph`` is ``"full"`` or ``"bipartite"`` (module docstring)."""
    from ...api import BenchError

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
