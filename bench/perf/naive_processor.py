"""The naive dense Triplet-MPNN the processor benchmark compares against: the same
computation as :class:`bench.methods.naricp.processors.TripletMPNN` (it borrows its
parameters), done the dense CLRS way with the full ``(B, L, L, L, F)`` triplet tensor,
on either graph. Benchmark and test code, not library code: no method uses it."""
from __future__ import annotations

import torch
from torch import nn

from bench.methods.naricp.processors import TripletMPNN
from bench.methods.naricp.processors.common import GRAPHS, _masked_max


class NaiveDenseTripletMPNN(nn.Module):
    """The same computation as a :class:`TripletMPNN` (it borrows its parameters) done
    the naive dense CLRS way on all ``L = N + M`` nodes: ``(B, L, L, H)`` messages and
    ``(B, L, L, L, F)`` triplets, literally CLRS's ``PGN.__call__`` and
    ``get_triplet_msgs`` plus the padding mask. ``graph`` (default: the core's):

    * ``"full"``: CLRS's ``triplet_mpnn``: every real node sends to every real node,
      itself included; ``e`` is ``edge_fts`` on the source->target block, zero elsewhere;
    * ``"bipartite"``: messages only across the clouds, ``e`` symmetric (``e[b, a] =
      e[a, b]``): CLRS's ``triplet_pgn`` with the bipartite adjacency.

    Reference for tests and the benchmark only."""

    def __init__(self, core: TripletMPNN, graph: str | None = None):
        super().__init__()
        self.core = core
        self.graph = graph or core.graph
        if self.graph not in GRAPHS:
            raise ValueError(f"graph must be one of {GRAPHS}, got {self.graph!r}")

    def forward(self, node_fts, edge_fts, graph_fts, hidden, src_mask, tgt_mask, adj=None, edge_out="cross"):
        c = self.core
        B, N, M, H = edge_fts.shape
        L = N + M
        z = torch.cat([node_fts, hidden], -1)
        e = edge_fts.new_zeros(B, L, L, H)
        e[:, :N, N:] = edge_fts
        mask = torch.cat([src_mask, tgt_mask], 1)
        if self.graph == "full":
            adjm = mask[:, :, None] & mask[:, None, :]  # (B, L, L) sender x receiver: every real pair
        else:
            e[:, N:, :N] = edge_fts.transpose(1, 2)
            bip = torch.zeros(L, L, dtype=torch.bool, device=z.device)
            bip[:N, N:] = True
            bip[N:, :N] = True
            adjm = bip & mask[:, :, None] & mask[:, None, :]
        # messages[s, r]: receiver r from sender s
        msgs = c.msg_mlp(torch.relu(c.m_recv(z)[:, None, :] + c.m_send(z)[:, :, None] + c.m_e(e)
                                    + c.m_g(graph_fts)[:, None, None]))
        agg = _masked_max(msgs, adjm[..., None], 1)
        out = c._finish(z, agg)
        t = (c.t1(z)[:, :, None, None] + c.t2(z)[:, None, :, None] + c.t3(z)[:, None, None, :]
             + c.te1(e)[:, :, :, None] + c.te2(e)[:, :, None, :] + c.te3(e)[:, None, :, :]
             + c.tg(graph_fts)[:, None, None, None])  # (B, L, L, L, F) over (i, j, k)
        t = _masked_max(t, mask[:, :, None, None, None], 1)  # (B, L, L, F)
        tri = torch.relu(c.o3(t))
        if edge_out == "all":
            if self.graph != "full":
                raise ValueError("edge_out='all' needs graph='full'")
            return out, tri
        return out, tri[:, :N, N:]
