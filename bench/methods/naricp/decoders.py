"""Decoders per probe type for the next step's graph (CLRS conventions).

Node features ``h_t = [node_fts, hidden_prev, hidden] (B, L, 3H)``, edge features
``e_t = [edge_fts, triplet_edges] (B, N, M, H or 2H)``, graph features
``[max over real nodes of h_t, graph_fts]``.

* scalar node (moved source, 3D): ``Linear(h_t)``; with ``residual_positions`` the
  prediction is an offset added to the current moved source. The output decoder of the
  final moved source may instead be a pointer (``out_positions="pointer"``): every source
  node's softmax over the target nodes, with the logits of the final correspondences
  (``adj_final``, below), weights the target positions, so the final moved source is read
  off the predicted final correspondences (and both losses train the same logits).
* mask edge (correspondences): logits ``l1(h_a) + l2(h_b) + l3(e_ab)`` (``pointer_head="additive"``)
  or CLRS's node-pointer decoder ``w . max(p1(h_a), p2(h_b) + p3(e_ab))`` (``"clrs"``). Decoded as a
  pointer (``adj_decoder="pointer"``: softmax over source nodes for every target node,
  the paper's direction, each target has exactly one source) or as independent
  sigmoids (``"mask"``). Either way the loss is the paper's weighted BCE on the
  resulting probabilities.
* scalar edge (correspondence distances), scalar graph (error, iterations),
  categorical graph (phase, stop; 2 logits each).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from .graph import HintState
from .processors import NEG

Tensor = torch.Tensor
#: decoders of the correspondence probes: "additive" (``l1(h_a) + l2(h_b) + l3(e_ab)``, CLRS's decoder of an
#: edge mask) or "clrs" (CLRS's node-pointer decoder, :class:`_PointerHead`)
POINTER_HEADS = ("additive", "clrs")


@dataclass(frozen=True)
class Decoded:
    """Raw decoder outputs of one step (scaled units, logits where named so)."""

    src: Tensor  # (B, N, 3)
    adj_logits: Tensor  # (B, N, M)
    adj_prob: Tensor  # (B, N, M)
    dist: Tensor  # (B, N, M)
    error: Tensor  # (B,)
    iter: Tensor  # (B,)
    phase_logits: Tensor  # (B, 2)
    stop_logits: Tensor  # (B, 2)

    def as_state(self) -> HintState:
        return HintState(
            src_h=self.src, adj=self.adj_prob, dist=self.dist, error=self.error, iter=self.iter,
            phase=torch.softmax(self.phase_logits, -1), stop=torch.softmax(self.stop_logits, -1),
        )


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


class _EdgeHead(nn.Module):
    def __init__(self, node_dim: int, edge_dim: int):
        super().__init__()
        self.l1, self.l2 = nn.Linear(node_dim, 1), nn.Linear(node_dim, 1)
        self.l3 = nn.Linear(edge_dim, 1)

    def forward(self, h_src: Tensor, h_tgt: Tensor, e_t: Tensor) -> Tensor:
        return self.l1(h_src) + self.l2(h_tgt).transpose(1, 2) + self.l3(e_t)[..., 0]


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

    def forward(self, h_src: Tensor, h_tgt: Tensor, e_t: Tensor) -> Tensor:
        if self.query == "tgt":  # p_m[b, i, j] = max(p1(h_j), p2(h_i) + p3(e_ij)), j the query
            m = torch.maximum(self.p1(h_tgt)[:, None], self.p2(h_src)[:, :, None] + self.p3(e_t))
        else:
            m = torch.maximum(self.p1(h_src)[:, :, None], self.p2(h_tgt)[:, None] + self.p3(e_t))
        return self.p4(m)[..., 0]


class _GraphHead(nn.Module):
    def __init__(self, node_dim: int, hidden: int, out: int):
        super().__init__()
        self.l1, self.l2 = nn.Linear(node_dim, out), nn.Linear(hidden, out)

    def forward(self, pooled: Tensor, graph_fts: Tensor) -> Tensor:
        return self.l1(pooled) + self.l2(graph_fts)


class Decoders(nn.Module):
    """Hint decoders for the next step, and output decoders (final moved source and
    final correspondences) used at the terminal and ground-truth steps."""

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
        self.src = nn.Linear(nd, 3)
        query = "tgt" if direction == "tgt_to_src" else "src"

        def corr_head() -> nn.Module:
            return _EdgeHead(nd, edge_dim) if pointer_head == "additive" else _PointerHead(nd, edge_dim, H, query)

        self.adj = corr_head()
        self.dist = _EdgeHead(nd, edge_dim)
        self.error = _GraphHead(nd, H, 1)
        self.iter = _GraphHead(nd, H, 1)
        self.phase = _GraphHead(nd, H, 2)
        self.stop = _GraphHead(nd, H, 2)
        self.out_src = nn.Linear(nd, 3)
        self.out_adj = corr_head()

    def forward(self, h_t: Tensor, e_t: Tensor, graph_fts: Tensor, cur_src: Tensor,
                src_mask: Tensor, tgt_mask: Tensor, tgt_s: Tensor | None = None,
                hard: bool = False) -> tuple[Decoded, Tensor, Tensor, Tensor, Tensor]:
        """Returns the decoded next hints, and the outputs ``src_final (B, N, 3)``,
        ``adj_final`` logits and probabilities ``(B, N, M)``, and per source node the
        weight of its final position in the transform recovery ``(B, N)`` (1 for the offset
        decoder; the pointer's largest probability for the pointer decoder, 0 on padding).
        ``tgt_s (B, M, 3)``, the scaled target, is needed by the pointer position decoder;
        ``hard`` decodes its pointer by argmax (inference) instead of the softmax average (a pair whose
        argmax names fewer than 3 distinct targets keeps its current moved source instead)."""
        N = e_t.shape[1]
        hs, ht = h_t[:, :N], h_t[:, N:]
        mask = torch.cat([src_mask, tgt_mask], 1)
        pooled = h_t.masked_fill(~mask[..., None], NEG).amax(1)
        base = cur_src if self.residual else torch.zeros_like(cur_src)
        adj_logits = self.adj(hs, ht, e_t)
        dec = Decoded(
            src=base + self.src(hs),
            adj_logits=adj_logits,
            adj_prob=adj_probabilities(adj_logits, src_mask, tgt_mask, self.adj_decoder),
            dist=self.dist(hs, ht, e_t),
            error=self.error(pooled, graph_fts)[:, 0],
            iter=self.iter(pooled, graph_fts)[:, 0],
            phase_logits=self.phase(pooled, graph_fts),
            stop_logits=self.stop(pooled, graph_fts),
        )
        out_logits = self.out_adj(hs, ht, e_t)
        if self.out_positions == "offset":
            out_src = base + self.out_src(hs)
            out_w = src_mask.to(out_src.dtype)
        else:
            if tgt_s is None:
                raise ValueError("out_positions='pointer' needs the scaled target positions")
            q = torch.softmax(out_logits.masked_fill(~tgt_mask[:, None, :], NEG), 2)
            conf, j = q.max(2)
            out_w = conf * src_mask
            if hard:  # CLRS decodes pointers by argmax at evaluation
                out_src = torch.gather(tgt_s, 1, j[..., None].expand(-1, -1, 3))
                # ... except where the argmax names fewer than 3 distinct targets (an undertrained model):
                # those positions leave the transform undetermined, so the pair keeps its current moved
                # source (the last hint's), uniformly weighted
                hits = torch.zeros_like(q).scatter_(2, j[..., None], 1.0) * src_mask[..., None]
                enough = ((hits.amax(1) > 0).sum(1) >= 3)[:, None]
                out_src = torch.where(enough[..., None], out_src, cur_src)
                out_w = torch.where(enough, out_w, src_mask.to(out_w.dtype))
            else:
                out_src = q @ tgt_s
        out_prob = adj_probabilities(out_logits, src_mask, tgt_mask, self.adj_decoder)
        return dec, out_src, out_logits, out_prob, out_w
