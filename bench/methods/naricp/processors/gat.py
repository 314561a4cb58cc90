"""The attention processors: CLRS's GAT and GATv2 on either graph
(:mod:`bench.methods.naricp.processors`)."""
from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as Fn

from .common import NEG, _absent, _Base, cross_to_full, full_adjacency

Tensor = torch.Tensor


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
