"""Linear encoders, one per input and hint probe of the spec table (``bench.icp.specs``), summed per
location (node, edge, graph), as CLRS.

Node probes: input coordinates ``x`` (3; optional, ``use_coords``), node type ``kind`` (source/target, 2), node position ``pos``
(index / L, 1; CLRS's, optional), optional node features ``feat`` (F) and shape descriptors, and the hint
coordinates ``src_h`` (moved source / fixed target, 3). Edge probes: correspondences ``corr`` (1, each
query's distribution), correspondence distance ``dist`` (1), the current source-target distance ``pdist``
(1), optionally the shape-descriptor differences of the two ends (``k + 1``, static). Graph probes: error
(1), iterations (1), phase (2), stop (2). The scalar hint encoders get Xavier initialisation (the paper).
"""
from __future__ import annotations

import torch
from torch import nn

from ...icp import specs
from ...icp.specs import SPECS
from .graph import HintState, pairwise_dist

Tensor = torch.Tensor


def _lin(i: int, o: int, xavier: bool = False) -> nn.Linear:
    lin = nn.Linear(i, o)
    if xavier:
        nn.init.xavier_uniform_(lin.weight)
        nn.init.zeros_(lin.bias)
    return lin


def _enc_input(p, v: Tensor) -> Tensor:
    """A probe's value as its encoder reads it: one trailing feature axis."""
    return v if p.location == "node" or p.type == "categorical" or p.width != 1 else v[..., None]


class Encoders(nn.Module):
    """One ``Linear`` per input and hint probe of the spec table (``probes``, keyed by probe name, in table
    order; optional probes only where their option is on), summed per location."""

    def __init__(self, hidden: int, feat_dim: int = 0, use_pos: bool = True, descriptor_k: int = 0,
                 descriptor_edges: bool = False, use_coords: bool = True):
        super().__init__()
        options = {"feat_dim": feat_dim, "use_pos": use_pos, "descriptor_k": descriptor_k,
                   "descriptor_edges": descriptor_edges}
        widths = {"F": feat_dim, "k+1": descriptor_k + 1}
        self.feat_dim = feat_dim
        self.probes = nn.ModuleDict({
            p.name: _lin(widths.get(p.width, p.width), hidden, xavier=p.xavier)
            for p in SPECS if p.stage != "output" and (p.option is None or options[p.option])})
        if not use_coords:  # built, then left out: every other encoder starts as the coordinate model's would
            del self.probes["x"]
        self._static = [p for p in specs.probes("input", "node", static=True) if p.name in self.probes]
        self._nodes = [p for p in specs.probes(location="node", static=False) if p.name in self.probes]
        self._edges = [p for p in specs.probes(location="edge", static=False) if p.name in self.probes]
        self._graph = [p for p in specs.probes(location="graph", static=False) if p.name in self.probes]

    def _sum(self, probes, values: dict[str, Tensor], mask: Tensor | None = None) -> Tensor | None:
        """The sum of the probes' embeddings, times ``mask`` (broadcastable to the embeddings, bool) where
        given. Summed in place where that is free: into a tensor of its own, never through a view (a linear
        layer's output on a batch of rows is a view of its 2-D product; autograd would copy all of it in
        backward for an in-place write through it)."""
        out = None
        for p in probes:
            if values.get(p.name) is None:
                continue
            e = self.probes[p.name](_enc_input(p, values[p.name]))
            out = e if out is None else out + e if out._is_view() else out.add_(e)
        if out is not None and mask is not None and not bool(mask.all()):  # a product with 1 changes nothing
            out = out * mask if out._is_view() else out.mul_(mask)
        return out

    def static_nodes(self, src_s: Tensor, tgt_s: Tensor, src_feat: Tensor | None,
                     tgt_feat: Tensor | None, descriptors: Tensor | None = None) -> Tensor:
        """Input-probe node embeddings ``(B, L, H)`` (computed once per rollout)."""
        B, N, M = src_s.shape[0], src_s.shape[1], tgt_s.shape[1]
        L = N + M
        kind = torch.zeros(B, L, 2, dtype=src_s.dtype, device=src_s.device)
        kind[:, :N, 0] = 1
        kind[:, N:, 1] = 1
        values = {"x": torch.cat([src_s, tgt_s], 1), "kind": kind, "descriptor": descriptors}
        if "pos" in self.probes:
            pos = torch.cat([torch.arange(N), torch.arange(M)]).to(src_s) / max(N, M)
            values["pos"] = pos.expand(B, L)[..., None]
        if "feat" in self.probes:
            if src_feat is None or tgt_feat is None:
                raise ValueError(f"this model was built for {self.feat_dim} node features; the batch has none")
            values["feat"] = torch.cat([src_feat, tgt_feat], 1).to(src_s)
        return self._sum(self._static, values)

    def descriptor_edges(self, d_src: Tensor, d_tgt: Tensor, edge_mask: Tensor) -> Tensor:
        """Static edge embeddings ``(B, N, M, H)`` of the descriptor differences
        ``|d_i - d_j|`` (``d_src (B, N, k+1)``, ``d_tgt (B, M, k+1)``), zero on padding.
        Each channel is divided by its mean over the pair's real edges, so a typical
        (wrong) pair reads about 1 and a true correspondence about 0, whatever the scale
        of the cloud (the raw differences are ~1e-2 of the pair's span)."""
        em = edge_mask[..., None].to(d_src.dtype)
        diff = (d_src[:, :, None] - d_tgt[:, None, :]).abs() * em
        mean = diff.sum((1, 2), keepdim=True) / em.sum((1, 2), keepdim=True).clamp_min(1)
        return self.probes["descriptor_edges"](diff / mean.clamp_min(1e-9)) * em

    def step(self, static: Tensor, state: HintState, tgt_s: Tensor,
             edge_mask: Tensor, static_edges: Tensor | None = None,
             pdist_scale: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor]:
        """Embeddings of one step: nodes ``(B, L, H)``, edges ``(B, N, M, H)``
        (zero on pairs touching padding), graph ``(B, H)``."""
        values = {p: getattr(state, p) for p in state.__dataclass_fields__}
        values["src_h"] = torch.cat([state.src_h, tgt_s], 1)  # the target nodes: the fixed target
        pd = pairwise_dist(state.src_h, tgt_s)
        values["pdist"] = pd if pdist_scale is None else pd * pdist_scale[:, None, None]
        nodes = static + self._sum(self._nodes, values)
        edges = self._sum(self._edges, values, edge_mask[..., None])  # zero on pairs touching padding
        if static_edges is not None:
            edges = edges + static_edges
        return nodes, edges, self._sum(self._graph, values)
