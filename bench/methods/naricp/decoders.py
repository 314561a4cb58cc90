"""Decoders per probe of the spec table (``bench.icp.specs``), by location and type, for the next step's
graph (CLRS conventions).

Node features ``h_t = [node_fts, hidden_prev, hidden] (B, L, 3H)``, edge features
``e_t = [edge_fts, triplet_edges] (B, N, M, H or 2H)``, graph features
``[max over real nodes of h_t, graph_fts]``. The edge features are never concatenated: a head reads
the blocks ``(edge_fts, triplet_edges)`` through the column blocks of its one weight
(:func:`blocked_linear`), which is the same linear map (the parameters and their names are those of a
layer over ``e_t``).

* scalar node (moved source, 3D): ``Linear(h_t)``; with ``residual_positions`` the
  prediction is an offset added to the current moved source. The output decoder of the
  final moved source may instead be a pointer (``out_positions="pointer"``): every source
  node's softmax over the target nodes, with the logits of the final correspondences
  (``corr_final``, below), weights the target positions, so the final moved source is read
  off the predicted final correspondences (and both losses train the same logits).
* pointer edge (correspondences ``corr``, final ``corr_final``): logits ``l1(h_a) + l2(h_b) + l3(e_ab)``
  (``pointer_head="additive"``)
  or CLRS's node-pointer decoder ``w . max(p1(h_a), p2(h_b) + p3(e_ab))`` (``"clrs"``). Decoded as a
  pointer (``adj_decoder="pointer"``: softmax over source nodes for every target node,
  the paper's direction, each target has exactly one source) or as independent
  sigmoids (``"mask"``). The loss (``adj_loss``) is the paper's weighted BCE on the resulting
  probabilities or CLRS's pointer cross entropy.
* scalar edge (correspondence distances), scalar graph (error, iterations),
  categorical graph (phase, stop; 2 logits each).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from ...icp.specs import HINTS, OUTPUTS
from .graph import HintState
from .processors.common import NEG

Tensor = torch.Tensor
#: decoders of the correspondence probes: "additive" (``l1(h_a) + l2(h_b) + l3(e_ab)``, CLRS's decoder of an
#: edge mask) or "clrs" (CLRS's node-pointer decoder, :class:`_PointerHead`)
POINTER_HEADS = ("additive", "clrs")


@dataclass
class Decoded:
    """Decoder outputs of one step, keyed by probe name (scaled units): ``values`` as the model feeds them
    back or reads them out (probabilities for pointers), ``logits`` of the pointer and categorical probes,
    and ``weights (B, N)`` of the final positions in the transform recovery."""

    values: dict[str, Tensor]
    logits: dict[str, Tensor]
    weights: Tensor

    def prob(self, name: str) -> Tensor:
        """A categorical probe's probabilities."""
        return torch.softmax(self.logits[name], -1)

    def state(self) -> HintState:
        """The decoded hints as the next step's state (categoricals as probabilities)."""
        return HintState(**{p.name: self.prob(p.name) if p.type == "categorical" else self.values[p.name]
                            for p in HINTS})


def adj_probabilities(logits: Tensor, src_mask: Tensor, tgt_mask: Tensor, mode: str) -> Tensor:
    """``(B, N, M)`` logits -> probabilities, zero on padding."""
    emask = src_mask[:, :, None] & tgt_mask[:, None, :]
    if mode == "pointer":
        p = torch.softmax(logits.masked_fill(~emask, NEG), 1)
    elif mode == "mask":
        p = torch.sigmoid(logits)
    else:
        raise ValueError(f"adj_decoder must be 'pointer' or 'mask', got {mode!r}")
    return p * emask


def blocked_linear(lin: nn.Linear, blocks: tuple[Tensor, ...], start: Tensor | None = None) -> Tensor:
    """``lin(torch.cat(blocks, -1))`` without the concatenation: one product per block ``(..., W_i)`` with
    its columns of ``lin.weight``, accumulated in place into one output ``(..., out)``. With ``start``
    (broadcastable to the output), the output begins as ``start + lin.bias`` instead of the bias alone, so
    a term the caller would add next costs no pass of its own."""
    lead, rows = blocks[0].shape[:-1], blocks[0][..., 0].numel()
    if start is None:
        out = None
    else:
        out = (start + lin.bias).expand(*lead, lin.out_features).reshape(rows, lin.out_features)
    i = 0
    for x in blocks:
        w = lin.weight[:, i:i + x.shape[-1]].t()
        i += x.shape[-1]
        x = x.reshape(rows, x.shape[-1])
        out = torch.addmm(lin.bias, x, w) if out is None else out.addmm_(x, w)
    if i != lin.in_features:
        raise ValueError(f"edge blocks of {i} features in all for a layer over {lin.in_features}")
    return out.view(*lead, lin.out_features)


class _Maximum(torch.autograd.Function):
    """``torch.maximum(a, b)`` with the same gradient, bit for bit, in fewer and faster passes: ``b``'s is
    ``g`` where ``b - a > 0`` (one ``threshold_backward``, ReLU's vectorised kernel), ``a``'s the rest,
    ``g - g_b``; where ``b - a`` is 0 or NaN (a tie, a NaN) autograd's own formula (half each on a tie, all
    to both beside a NaN)."""

    @staticmethod
    def forward(ctx, a: Tensor, b: Tensor) -> Tensor:
        ctx.save_for_backward(a, b)
        return torch.maximum(a, b)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, g: Tensor):
        a, b = ctx.saved_tensors
        d = b - a
        if bool((d != 0).all()) and not bool(d.isnan().any()):
            gb = torch.ops.aten.threshold_backward(g, d, 0)
            ga = g - gb
        else:
            tie = a == b
            ga = torch.where(tie, g / 2, g).masked_fill_(a < b, 0)
            gb = torch.where(tie, g / 2, g).masked_fill_(a > b, 0)
        return _sum_to(ga, a.shape), _sum_to(gb, b.shape)


def _sum_to(g: Tensor, shape: torch.Size) -> Tensor:
    dims = [d for d, (n, m) in enumerate(zip(g.shape, shape)) if m == 1 and n != 1]
    return g.sum(dims, keepdim=True) if dims else g


class _EdgeHead(nn.Module):
    def __init__(self, node_dim: int, edge_dim: int):
        super().__init__()
        self.l1, self.l2 = nn.Linear(node_dim, 1), nn.Linear(node_dim, 1)
        self.l3 = nn.Linear(edge_dim, 1)

    def forward(self, h_src: Tensor, h_tgt: Tensor, *edge_blocks: Tensor) -> Tensor:
        return self.l1(h_src) + self.l2(h_tgt).transpose(1, 2) + blocked_linear(self.l3, edge_blocks)[..., 0]


class _PointerHead(nn.Module):
    """CLRS's decoder of a node pointer (``clrs/_src/decoders.py``, ``_decode_node_fts`` for ``POINTER``):
    the logit of query node ``a`` pointing at node ``c`` is ``w . max(p1(h_a), p2(h_c) + p3(e_ca)) + b``,
    a hidden-wide interaction of the two ends, where the additive head's ``l1(h_a) + l2(h_c)`` cancels
    out of a softmax over ``c`` (only the edge term can rank the candidates). Queries are the targets
    (``tgt_to_src``: each target points at one source) or the sources (``src_to_tgt``); the logits come
    out ``(B, N, M)`` like the additive head's."""

    def __init__(self, node_dim: int, edge_dim: int, hidden: int, query: str = "tgt"):
        super().__init__()
        self.p1, self.p2 = nn.Linear(node_dim, hidden), nn.Linear(node_dim, hidden)
        self.p3, self.p4 = nn.Linear(edge_dim, hidden), nn.Linear(hidden, 1)
        self.query = query

    def forward(self, h_src: Tensor, h_tgt: Tensor, *edge_blocks: Tensor) -> Tensor:
        if self.query == "tgt":  # p_m[b, i, j] = max(p1(h_j), p2(h_i) + p3(e_ij)), j the query
            m = _Maximum.apply(self.p1(h_tgt)[:, None], blocked_linear(self.p3, edge_blocks, self.p2(h_src)[:, :, None]))
        else:
            m = _Maximum.apply(self.p1(h_src)[:, :, None], blocked_linear(self.p3, edge_blocks, self.p2(h_tgt)[:, None]))
        return self.p4(m)[..., 0]


class _GraphHead(nn.Module):
    def __init__(self, node_dim: int, hidden: int, out: int):
        super().__init__()
        self.l1, self.l2 = nn.Linear(node_dim, out), nn.Linear(hidden, out)

    def forward(self, pooled: Tensor, graph_fts: Tensor) -> Tensor:
        return self.l1(pooled) + self.l2(graph_fts)


class Decoders(nn.Module):
    """One head per hint and output probe of the spec table (``heads``, keyed by probe name, in table
    order), by location and type; the output heads are used at the terminal and ground-truth steps."""

    def __init__(self, hidden: int, edge_dim: int, adj_decoder: str = "pointer",
                 residual_positions: bool = True, out_positions: str = "offset", pointer_head: str = "additive",
                 direction: str = "tgt_to_src"):
        super().__init__()
        if out_positions not in ("offset", "pointer"):
            raise ValueError(f"out_positions must be 'offset' or 'pointer', got {out_positions!r}")
        if pointer_head not in POINTER_HEADS:
            raise ValueError(f"pointer_head must be one of {POINTER_HEADS}, got {pointer_head!r}")
        self.out_positions = out_positions
        H = hidden
        nd = 3 * H
        self.adj_decoder = adj_decoder
        self.residual = residual_positions
        query = "tgt" if direction == "tgt_to_src" else "src"

        def head(p) -> nn.Module:
            if p.location == "node":
                return nn.Linear(nd, int(p.width))
            if p.type in ("pointer", "mask"):
                return _EdgeHead(nd, edge_dim) if pointer_head == "additive" else _PointerHead(nd, edge_dim, H, query)
            if p.location == "edge":
                return _EdgeHead(nd, edge_dim)
            return _GraphHead(nd, H, int(p.width))

        self.heads = nn.ModuleDict({p.name: head(p) for p in (*HINTS, *OUTPUTS)})

    def forward(self, h_t: Tensor, edge_blocks: tuple[Tensor, ...], graph_fts: Tensor, cur_src: Tensor,
                src_mask: Tensor, tgt_mask: Tensor, tgt_s: Tensor | None = None,
                hard: bool = False) -> Decoded:
        """The decoded next hints and the outputs from ``h_t`` and the blocks of ``e_t`` (``(edge_fts,)`` or
        ``(edge_fts, triplet_edges)``, each ``(B, N, M, ·)``): ``src_final (B, N, 3)``, ``corr_final`` logits and
        probabilities ``(B, N, M)``, and per source node the weight of its final position in the transform
        recovery ``(B, N)`` (1 for the offset decoder; the pointer's largest probability for the pointer
        decoder, 0 on padding). ``tgt_s (B, M, 3)``, the scaled target, is needed by the pointer position
        decoder; ``hard`` decodes its pointer by argmax (inference) instead of the softmax average (a pair
        whose argmax names fewer than 3 distinct targets keeps its current moved source instead)."""
        N = edge_blocks[0].shape[1]
        hs, ht = h_t[:, :N], h_t[:, N:]
        mask = torch.cat([src_mask, tgt_mask], 1)
        pooled = h_t.masked_fill(~mask[..., None], NEG).amax(1)
        base = cur_src if self.residual else torch.zeros_like(cur_src)
        weights = src_mask.to(base.dtype)
        values: dict[str, Tensor] = {}
        logits: dict[str, Tensor] = {}
        for stage in (HINTS, OUTPUTS):
            # per stage: the pointers' logits first (the pointer position decoder reads the final ones), then
            # every probe's value in table order; categoricals stay logits (Decoded.state takes the softmax)
            for p in stage:
                if p.type in ("pointer", "mask"):
                    logits[p.name] = self.heads[p.name](hs, ht, *edge_blocks)
            for p in stage:
                f = self.heads[p.name]
                if p.type in ("pointer", "mask"):
                    values[p.name] = adj_probabilities(logits[p.name], src_mask, tgt_mask, self.adj_decoder)
                elif p.location == "node":
                    if p.stage == "output" and self.out_positions == "pointer":
                        values[p.name], weights = self._pointer_positions(logits["corr_final"], cur_src, src_mask,
                                                                          tgt_mask, tgt_s, hard)
                    else:
                        values[p.name] = base + f(hs)
                elif p.location == "edge":
                    values[p.name] = f(hs, ht, *edge_blocks)
                elif p.type == "categorical":
                    logits[p.name] = f(pooled, graph_fts)
                else:
                    values[p.name] = f(pooled, graph_fts)[:, 0]
        return Decoded(values, logits, weights)

    @staticmethod
    def _pointer_positions(out_logits: Tensor, cur_src: Tensor, src_mask: Tensor, tgt_mask: Tensor,
                           tgt_s: Tensor | None, hard: bool) -> tuple[Tensor, Tensor]:
        if tgt_s is None:
            raise ValueError("out_positions='pointer' needs the scaled target positions")
        q = torch.softmax(out_logits.masked_fill(~tgt_mask[:, None, :], NEG), 2)
        conf, j = q.max(2)
        out_w = conf * src_mask
        if not hard:
            return q @ tgt_s, out_w
        # CLRS decodes pointers by argmax at evaluation ...
        out_src = torch.gather(tgt_s, 1, j[..., None].expand(-1, -1, 3))
        # ... except where the argmax names fewer than 3 distinct targets (an undertrained model): those
        # positions leave the transform undetermined, so the pair keeps its current moved source (the last
        # hint's), uniformly weighted
        hits = torch.zeros_like(q).scatter_(2, j[..., None], 1.0) * src_mask[..., None]
        enough = ((hits.amax(1) > 0).sum(1) >= 3)[:, None]
        out_src = torch.where(enough[..., None], out_src, cur_src)
        out_w = torch.where(enough, out_w, src_mask.to(out_w.dtype))
        return out_src, out_w
