"""Processors of NAR-*ICP over the dynamic bipartite graph (CLRS conventions).

The graph: ``N`` source nodes and ``M`` target nodes, ``L = N + M`` in all; edges
only between a source node ``a`` and a target node ``b`` (the paper's
correspondence edges), one embedding ``e[a, b]`` per unordered pair, used in both
directions. Node embeddings are ``(B, L, H)`` with the ``N`` source nodes first.

Every processor maps ``(node_fts (B, L, H), edge_fts (B, N, M, H), graph_fts (B, H),
hidden (B, L, H), src_mask (B, N), tgt_mask (B, M), adj (B, N, M) or None)`` to
``(hidden' (B, L, H), edge_hidden (B, N, M, H) or None)``. Padded nodes are excluded
from every aggregation (``-inf`` before a max, ``0`` weight in a softmax), so they
cannot influence real nodes.

Triplet reasoning (Triplet-MPNN, Ibarz et al. 2022; CLRS ``get_triplet_msgs``)
--------------------------------------------------------------------------------
CLRS forms ``t[i, j, k] = t1(z_i) + t2(z_j) + t3(z_k) + te1(e_ij) + te2(e_ik) +
te3(e_jk) + tg(g)`` over all node triples and takes ``max_i`` for edge ``(j, k)``: a
``(B, L, L, L, F)`` tensor. On our bipartite graph an edge ``(j, k) = (a, b)`` joins a
source ``a`` to a target ``b``, and non-edges carry zero edge embeddings. For a third
node ``i`` that is a *target*, ``e_ib`` is a non-edge (``te2(0)`` = its bias) and only
``e_ia = e[a, i]`` varies; for ``i`` a *source*, ``e_ia`` is a non-edge and only
``e_ib = e[i, b]`` varies. So, exactly,

    max_i t[i, a, b] = t2(z_a) + t3(z_b) + te3(e_ab) + tg(g)
                       + max( max_{i in tgt} [t1(z_i) + te1(e[a, i])] + te2.bias,
                              max_{i in src} [t1(z_i) + te2(e[i, b])] + te1.bias )

where the two inner maxima are ``(B, N, F)`` and ``(B, M, F)`` tensors made from
``(B, N, M, F)`` ones: memory and time ``O(B N M F)`` instead of ``O(B (N+M)^3 F)``,
with no approximation. :class:`bench.perf.naive_processor.NaiveDenseTripletMPNN` computes the same thing the
dense CLRS way (same parameters) and is used by the equivalence test and the
benchmark ``python -m bench.perf.processor``.
"""
from __future__ import annotations

import torch
from torch import nn

Tensor = torch.Tensor
NEG = -1e9


def _masked_mean(x: Tensor, mask: Tensor, dim: int) -> Tensor:
    """Mean of ``x`` over ``dim`` where ``mask`` is True; 0 where none is."""
    m = mask.to(x.dtype)
    return (x * m).sum(dim) / m.sum(dim).clamp_min(1)


def _masked_max(x: Tensor, mask: Tensor, dim: int) -> Tensor:
    """Max of ``x`` over ``dim`` where ``mask`` (broadcastable, bool) is True; 0 where none is."""
    out = x.masked_fill(~mask, NEG).amax(dim)
    any_ = mask.any(dim)
    return torch.where(any_, out, torch.zeros_like(out))


class _Base(nn.Module):
    """Shared pieces: ``z = [node_fts, hidden]``, output ``o1(z) + o2(agg)``, ReLU, LayerNorm."""

    def __init__(self, hidden: int, use_ln: bool = True):
        super().__init__()
        self.hidden = hidden
        self.o1 = nn.Linear(2 * hidden, hidden)
        self.o2 = nn.Linear(hidden, hidden)
        self.ln = nn.LayerNorm(hidden) if use_ln else nn.Identity()

    def _finish(self, z: Tensor, agg: Tensor) -> Tensor:
        return self.ln(torch.relu(self.o1(z) + self.o2(agg)))


class MPNN(_Base):
    """CLRS MPNN/PGN core with max aggregation over the bipartite edges.

    Message to receiver ``r`` from sender ``s`` over edge ``e``:
    ``MLP(relu(m_r(z_r) + m_s(z_s) + m_e(e) + m_g(g)))``, ``MLP = [H, H]``.
    ``restrict_to_adj`` (PGN): aggregate only over the current correspondence graph
    ``adj > 0.5`` instead of every source-target pair.
    """

    restrict_to_adj = False

    def __init__(self, hidden: int, use_ln: bool = True, use_triplets: bool = False, triplet_fts: int = 8,
                 aggregation: str = "max"):
        super().__init__(hidden, use_ln)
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

    # -- node messages ---------------------------------------------------------------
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

    # -- triplets -------------------------------------------------------------------
    def triplets(self, z: Tensor, edge_fts: Tensor, graph_fts: Tensor, N: int,
                 src_mask: Tensor, tgt_mask: Tensor) -> Tensor:
        """Factorised exact triplet edge embeddings ``(B, N, M, H)`` (module docstring)."""
        zs, zt = z[:, :N], z[:, N:]
        e1, e2 = self.te1(edge_fts), self.te2(edge_fts)  # (B,N,M,F)
        third_tgt = _masked_max(e1 + self.t1(zt)[:, None, :], tgt_mask[:, None, :, None], 2) + self.te2.bias
        third_src = _masked_max(e2 + self.t1(zs)[:, :, None], src_mask[:, :, None, None], 1) + self.te1.bias
        best = torch.maximum(third_tgt[:, :, None, :], third_src[:, None, :, :])  # (B,N,M,F)
        tri = (self.t2(zs)[:, :, None] + self.t3(zt)[:, None, :] + self.te3(edge_fts)
               + self.tg(graph_fts)[:, None, None, :] + best)
        return torch.relu(self.o3(tri))

    def forward(self, node_fts: Tensor, edge_fts: Tensor, graph_fts: Tensor, hidden: Tensor,
                src_mask: Tensor, tgt_mask: Tensor, adj: Tensor | None = None) -> tuple[Tensor, Tensor | None]:
        N = edge_fts.shape[1]
        z = torch.cat([node_fts, hidden], -1)
        agg = self.messages(z, edge_fts, graph_fts, N, self._edge_mask(src_mask, tgt_mask, adj))
        out = self._finish(z, agg)
        tri = self.triplets(z, edge_fts, graph_fts, N, src_mask, tgt_mask) if self.use_triplets else None
        return out, tri


class TripletMPNN(MPNN):
    """MPNN + triplet edge embeddings (the paper's processor; triplet features 8)."""

    def __init__(self, hidden: int, use_ln: bool = True, triplet_fts: int = 8, aggregation: str = "max"):
        super().__init__(hidden, use_ln, use_triplets=True, triplet_fts=triplet_fts, aggregation=aggregation)


class PGN(MPNN):
    """Pointer-graph network: MPNN aggregating only over the current correspondences."""

    restrict_to_adj = True


class GAT(_Base):
    """CLRS GAT (full graph = every source-target pair), ``heads`` attention heads.
    Logits ``leaky_relu(a_r(z_r) + a_s(z_s) + a_e(e) + a_g(g))`` (v1) or
    ``w . leaky_relu(W_r z_r + W_s z_s + W_e e + W_g g)`` (v2, Brody et al.)."""

    v2 = False

    def __init__(self, hidden: int, use_ln: bool = True, heads: int = 1):
        super().__init__(hidden, use_ln)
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

    def forward(self, node_fts, edge_fts, graph_fts, hidden, src_mask, tgt_mask, adj=None):
        B, N, M, H = edge_fts.shape
        h = self.heads
        z = torch.cat([node_fts, hidden], -1)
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
    ``gat``, ``gatv2``)."""
    from ...api import BenchError

    if name not in PROCESSORS:
        raise BenchError(f"unknown processor {name!r}; known: {', '.join(PROCESSORS)}")
    cls = PROCESSORS[name]
    if cls in (GAT, GATv2):
        kw = {k: v for k, v in kw.items() if k in ("use_ln", "heads")}
    elif cls is TripletMPNN:
        kw = {k: v for k, v in kw.items() if k in ("use_ln", "triplet_fts", "aggregation")}
    else:
        kw = {k: v for k, v in kw.items() if k in ("use_ln", "aggregation")}
    return cls(hidden, **kw)
