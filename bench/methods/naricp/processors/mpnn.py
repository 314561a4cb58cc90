"""The message-passing processors: CLRS's MPNN core, with triplets (the paper's Triplet-MPNN) and
restricted to the correspondences (PGN); the graphs and the triplets' exact factorisation:
:mod:`bench.methods.naricp.processors`."""
from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as Fn

from .autograd import _FirstMessageLayer, max_messages, max_plus
from .common import NEG, _absent, _Base, _masked_max, _masked_mean, _neg_max, cross_to_full, full_adjacency

Tensor = torch.Tensor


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
        (the inner ReLU's output): the first layer recomputes its input in backward, and the
        max keeps arg-max indices, not its input. The max runs both layers and the max in one
        function (:func:`max_messages`), with the second layer's bias added after the max (a
        bias commutes with a max); the mean runs :class:`_FirstMessageLayer`, then autograd."""
        N = edge_fts.shape[1]
        lin1, lin2 = self.msg_mlp[0], self.msg_mlp[2]
        send = self.m_send(z) + (self.m_g(graph_fts) + self.m_e(_absent(edge_fts)))[:, None]
        cross = Fn.linear(edge_fts, self.m_e.weight)  # the only pairs with edge features
        if self.reduce is _masked_mean:
            h1 = _FirstMessageLayer.apply(send, self.m_recv(z), cross, lin1.weight, lin1.bias, N)
            return _masked_mean(lin2(torch.relu(h1)), amask[..., None], 1)
        out = max_messages(send, self.m_recv(z), cross, lin1.weight, lin1.bias, lin2.weight,
                           None if bool(amask.all()) else amask, N) + lin2.bias
        return torch.where(amask.any(1)[..., None], out, torch.zeros_like(out))

    # -- triplets -------------------------------------------------------------------
    def triplets(self, z: Tensor, edge_fts: Tensor, graph_fts: Tensor, N: int,
                 src_mask: Tensor, tgt_mask: Tensor) -> Tensor:
        """Factorised exact bipartite triplet edge embeddings ``(B, N, M, H)`` (:mod:`bench.methods.naricp.processors`)."""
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
        """Exact triplet edge embeddings of the full graph (:mod:`bench.methods.naricp.processors`): the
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
            # o3 on the flattened rows, ReLU in place on the product's own output (not through a view)
            out = torch.addmm(self.o3.bias, tri.reshape(-1, tri.shape[-1]), self.o3.weight.t())
            return torch.relu_(out).view(B, N, M, -1)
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
