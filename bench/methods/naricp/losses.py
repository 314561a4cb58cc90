"""The paper's losses, per pair (``(B,)``), so callers can mask steps and pairs.

* scalar: ``alpha * mean (y - y_hat)^2`` over the real elements;
* mask: weighted BCE with ``w_pos = sum(1 - y) / (sum(y) + eps)`` (per step, over the
  batch's real entries), on probabilities;
* categorical: cross entropy;
* pointer (CLRS's pointer loss, ``adj_loss: ce``): cross entropy of each query node's softmax
  over the reference nodes, against its one true reference node.
"""
from __future__ import annotations

import torch

Tensor = torch.Tensor
EPS = 1e-7


def scalar_loss(pred: Tensor, target: Tensor, mask: Tensor | None = None, alpha: float = 1.0) -> Tensor:
    """``pred``/``target`` ``(B, ...)``; ``mask`` broadcastable bool (True = counts)."""
    se = (pred - target).square()
    if mask is None:
        return alpha * se.reshape(se.shape[0], -1).mean(-1)
    m = mask.expand_as(se).to(se.dtype)
    return alpha * (se * m).reshape(se.shape[0], -1).sum(-1) / m.reshape(se.shape[0], -1).sum(-1).clamp_min(1)


def mask_loss(prob: Tensor, target: Tensor, mask: Tensor, valid: Tensor | None = None) -> Tensor:
    """Weighted BCE. ``prob``/``target``/``mask`` ``(B, N, M)``; ``valid (B,)`` bool: the
    pairs that count towards ``w_pos`` this step."""
    y = target.to(prob.dtype)
    m = mask.to(prob.dtype)
    if valid is not None:
        mw = m * valid.to(prob.dtype)[:, None, None]
    else:
        mw = m
    w_pos = ((1 - y) * mw).sum() / ((y * mw).sum() + EPS)
    p = prob.clamp(EPS, 1 - EPS)
    bce = -(w_pos * y * torch.log(p) + (1 - y) * torch.log(1 - p)) * m
    return bce.reshape(bce.shape[0], -1).sum(-1) / m.reshape(m.shape[0], -1).sum(-1).clamp_min(1)


def categorical_loss(logits: Tensor, target: Tensor) -> Tensor:
    """``logits (B, k)``, ``target (B, k)`` one-hot/probabilities -> ``(B,)``."""
    return -(target * torch.log_softmax(logits, -1)).sum(-1)


def pointer_loss(logits: Tensor, target: Tensor, src_mask: Tensor, tgt_mask: Tensor,
                 direction: str = "tgt_to_src") -> Tensor:
    """CLRS's pointer loss per pair ``(B,)``: ``logits``/``target`` ``(B, N, M)`` (``target`` one-hot
    along the reference axis: the sources for ``tgt_to_src``, each target has one source; the targets
    for ``src_to_tgt``); the mean over the real query nodes of ``-log softmax(logits)[true reference]``,
    the softmax over the real reference nodes. A query whose target row is all zero does not count."""
    from .processors.common import NEG

    emask = src_mask[:, :, None] & tgt_mask[:, None, :]
    ref = 1 if direction == "tgt_to_src" else 2
    logp = torch.log_softmax(logits.masked_fill(~emask, NEG), ref)
    y = (target.to(logits.dtype) * emask.to(logits.dtype))
    nll = -(y * logp.masked_fill(~emask, 0.0)).sum(ref)  # (B, M) or (B, N)
    q = (y.sum(ref) > 0).to(logits.dtype)
    return (nll * q).sum(-1) / q.sum(-1).clamp_min(1)
