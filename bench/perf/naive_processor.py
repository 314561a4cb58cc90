"""The naive dense Triplet-MPNN the processor benchmark compares against: the same
computation as :class:`bench.methods.naricp.processors.TripletMPNN` (it borrows its
parameters), done the dense CLRS way with the full ``(B, L, L, L, F)`` triplet tensor.
Benchmark code, not library code: no method uses it."""
from __future__ import annotations

import torch
from torch import nn

from bench.methods.naricp.processors import TripletMPNN, _masked_max


class NaiveDenseTripletMPNN(nn.Module):
    """The same computation as a :class:`TripletMPNN` (it borrows its parameters) done
    the naive dense CLRS way on all ``L = N + M`` nodes: ``(B, L, L, H)`` messages and
    ``(B, L, L, L, F)`` triplets. Reference for tests and the benchmark only."""

    def __init__(self, core: TripletMPNN):
        super().__init__()
        self.core = core

    def forward(self, node_fts, edge_fts, graph_fts, hidden, src_mask, tgt_mask, adj=None):
        c = self.core
        B, N, M, H = edge_fts.shape
        L = N + M
        z = torch.cat([node_fts, hidden], -1)
        e = edge_fts.new_zeros(B, L, L, H)
        e[:, :N, N:] = edge_fts
        e[:, N:, :N] = edge_fts.transpose(1, 2)
        mask = torch.cat([src_mask, tgt_mask], 1)
        bip = torch.zeros(L, L, dtype=torch.bool, device=z.device)
        bip[:N, N:] = True
        bip[N:, :N] = True
        adjm = bip & mask[:, :, None] & mask[:, None, :]  # (B, L, L) sender x receiver
        # messages[s, r]: receiver r from sender s
        msgs = c.msg_mlp(torch.relu(c.m_recv(z)[:, None, :] + c.m_send(z)[:, :, None] + c.m_e(e)
                                    + c.m_g(graph_fts)[:, None, None]))
        agg = _masked_max(msgs, adjm[..., None], 1)
        out = c._finish(z, agg)
        t = (c.t1(z)[:, :, None, None] + c.t2(z)[:, None, :, None] + c.t3(z)[:, None, None, :]
             + c.te1(e)[:, :, :, None] + c.te2(e)[:, :, None, :] + c.te3(e)[:, None, :, :]
             + c.tg(graph_fts)[:, None, None, None])  # (B, L, L, L, F) over (i, j, k)
        t = _masked_max(t, mask[:, :, None, None, None], 1)  # (B, L, L, F)
        tri = torch.relu(c.o3(t))[:, :N, N:]
        return out, tri
