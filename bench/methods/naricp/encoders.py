"""Linear encoders, one per probe, summed per location (node, edge, graph), as CLRS.

Node probes: input coordinates (3), node type (source/target, 2), node position
(index / L, 1; CLRS's ``pos``, optional), optional node features (F), and the hint
coordinates (moved source / fixed target, 3). Edge probes: correspondence mask
``adj_h`` (1), correspondence distance ``dist`` (1), Euclidean distance between the
current node positions (1), optionally the shape-descriptor differences of the two ends
(``k + 1``, static). Graph probes: error (1), iterations (1), phase (2),
stop (2). Scalar hint encoders get Xavier initialisation (the paper).
"""
from __future__ import annotations

import torch
from torch import nn

from .graph import HintState, pairwise_dist

Tensor = torch.Tensor


def _lin(i: int, o: int, xavier: bool = False) -> nn.Linear:
    lin = nn.Linear(i, o)
    if xavier:
        nn.init.xavier_uniform_(lin.weight)
        nn.init.zeros_(lin.bias)
    return lin


class Encoders(nn.Module):
    def __init__(self, hidden: int, feat_dim: int = 0, use_pos: bool = True, descriptor_k: int = 0,
                 descriptor_edges: bool = False):
        super().__init__()
        H = hidden
        self.descriptor = _lin(descriptor_k + 1, H) if descriptor_k > 0 else None
        self.desc_edge = _lin(descriptor_k + 1, H, xavier=True) if descriptor_edges else None
        self.use_pos = use_pos
        self.feat_dim = feat_dim
        self.coords_in = _lin(3, H)
        self.node_type = _lin(2, H)
        self.pos = _lin(1, H) if use_pos else None
        self.feat = _lin(feat_dim, H) if feat_dim > 0 else None
        self.coords_h = _lin(3, H, xavier=True)
        self.adj = _lin(1, H)
        self.dist = _lin(1, H, xavier=True)
        self.pdist = _lin(1, H, xavier=True)
        self.error = _lin(1, H, xavier=True)
        self.iter = _lin(1, H, xavier=True)
        self.phase = _lin(2, H)
        self.stop = _lin(2, H)

    def static_nodes(self, src_s: Tensor, tgt_s: Tensor, src_feat: Tensor | None,
                     tgt_feat: Tensor | None, descriptors: Tensor | None = None) -> Tensor:
        """Input-probe node embeddings ``(B, L, H)`` (computed once per rollout)."""
        B, N, M = src_s.shape[0], src_s.shape[1], tgt_s.shape[1]
        L = N + M
        x = self.coords_in(torch.cat([src_s, tgt_s], 1))
        kind = torch.zeros(B, L, 2, dtype=src_s.dtype, device=src_s.device)
        kind[:, :N, 0] = 1
        kind[:, N:, 1] = 1
        x = x + self.node_type(kind)
        if self.pos is not None:
            pos = torch.cat([torch.arange(N), torch.arange(M)]).to(src_s) / max(N, M)
            x = x + self.pos(pos.expand(B, L)[..., None])
        if self.descriptor is not None and descriptors is not None:
            x = x + self.descriptor(descriptors)
        if self.feat is not None:
            if src_feat is None or tgt_feat is None:
                raise ValueError(f"this model was built for {self.feat_dim} node features; the batch has none")
            x = x + self.feat(torch.cat([src_feat, tgt_feat], 1).to(src_s))
        return x

    def descriptor_edges(self, d_src: Tensor, d_tgt: Tensor, edge_mask: Tensor) -> Tensor:
        """Static edge embeddings ``(B, N, M, H)`` of the descriptor differences
        ``|d_i - d_j|`` (``d_src (B, N, k+1)``, ``d_tgt (B, M, k+1)``), zero on padding.
        Each channel is divided by its mean over the pair's real edges, so a typical
        (wrong) pair reads about 1 and a true correspondence about 0, whatever the scale
        of the cloud (the raw differences are ~1e-2 of the pair's span)."""
        em = edge_mask[..., None].to(d_src.dtype)
        diff = (d_src[:, :, None] - d_tgt[:, None, :]).abs() * em
        mean = diff.sum((1, 2), keepdim=True) / em.sum((1, 2), keepdim=True).clamp_min(1)
        return self.desc_edge(diff / mean.clamp_min(1e-9)) * em

    def step(self, static: Tensor, state: HintState, tgt_s: Tensor,
             edge_mask: Tensor, static_edges: Tensor | None = None,
             pdist_scale: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor]:
        """Embeddings of one step: nodes ``(B, L, H)``, edges ``(B, N, M, H)``
        (zero on pairs touching padding), graph ``(B, H)``."""
        nodes = static + self.coords_h(torch.cat([state.src_h, tgt_s], 1))
        pd = pairwise_dist(state.src_h, tgt_s)
        if pdist_scale is not None:
            pd = pd * pdist_scale[:, None, None]
        edges = self.adj(state.adj[..., None]) + self.dist(state.dist[..., None]) + self.pdist(pd[..., None])
        edges = edges * edge_mask[..., None]
        if static_edges is not None:
            edges = edges + static_edges
        graph = (self.error(state.error[:, None]) + self.iter(state.iter[:, None])
                 + self.phase(state.phase) + self.stop(state.stop))
        return nodes, edges, graph
