"""Training losses: GeoTransformer's overlap-aware circle loss on the point features and its
fine-level matching loss (negative log-likelihood of the Sinkhorn plan), on ground-truth
correspondences.

Ground truth (:func:`gt_correspondences`): the pairs of ``PairBatch.adj_gt`` (when given)
together with the nearest target of every GT-moved source point, kept when the moved source
lies within ``positive_radius`` metres of the target (the original's matching radius);
``overlap_ij = 1 - residual / positive_radius`` in ``(0, 1]`` is the point-level analogue of
the original's patch overlap ratio. Negatives: real pairs farther apart than ``negative_radius``.

Circle loss (:func:`circle_loss`): the original's weighted form (positive scales
``sqrt(overlap)``, detached ``[d - O_p]_+`` / ``[O_n - d]_+`` weights, row and column
anchors with a positive and a negative, optimal = margin), on L2-normalised features, with
its constant floor ``log(1 + n_pos n_neg) / log_scale`` (the value when every pair is
satisfied) subtracted, so the loss reaches 0 and the gradients are unchanged.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from bench import geometry as G

Tensor = torch.Tensor


def gt_correspondences(src: Tensor, tgt: Tensor, src_mask: Tensor, tgt_mask: Tensor, T_gt: Tensor,
                       adj_gt: Tensor | None, positive_radius: float) -> tuple[Tensor, Tensor, Tensor]:
    """``src (B, N, 3)``, ``tgt (B, M, 3)`` (finite), ``T_gt (B, 4, 4)`` ->
    positives ``(B, N, M)`` bool, overlap ``(B, N, M)`` and residuals ``(B, N, M)`` (metres)."""
    moved = G.apply_transform(T_gt.to(src.dtype), src)
    res = torch.cdist(moved, tgt)
    real = src_mask[:, :, None] & tgt_mask[:, None, :]
    _, _, nn_adj = G.correspondences(moved, tgt, src_mask, tgt_mask, direction="src_to_tgt")
    cand = nn_adj if adj_gt is None else (nn_adj | adj_gt.to(torch.bool))
    pos = cand & real & (res < positive_radius)
    overlap = (1.0 - res / positive_radius).clamp(0, 1) * pos
    return pos, overlap, res


def circle_loss(fs: Tensor, ft: Tensor, pos: Tensor, neg: Tensor, overlap: Tensor, pos_margin: float = 0.1,
                neg_margin: float = 1.4, log_scale: float = 24.0) -> Tensor:
    """Overlap-aware circle loss of features ``fs (B, N, D)``, ``ft (B, M, D)`` over the pairs
    ``pos``/``neg (B, N, M)``; anchors without both kinds are left out (0 if none)."""
    fs, ft = F.normalize(fs, dim=-1), F.normalize(ft, dim=-1)
    d = (2.0 - 2.0 * fs @ ft.transpose(1, 2)).clamp_min(1e-12).sqrt()  # (B, N, M) in [0, 2]
    w_p = ((d - pos_margin).clamp_min(0) * overlap.sqrt()).detach()
    w_n = (neg_margin - d).clamp_min(0).detach()
    # excluded pairs: a large finite negative (not -inf: no NaN in logsumexp's backward)
    lp = (log_scale * (d - pos_margin) * w_p).masked_fill(~pos, -1e9)
    ln = (log_scale * (neg_margin - d) * w_n).masked_fill(~neg, -1e9)
    out = []
    for dim in (-1, -2):
        n_p, n_n = pos.sum(dim).to(d.dtype), neg.sum(dim).to(d.dtype)
        anchor = (n_p > 0) & (n_n > 0)
        s = torch.logsumexp(lp, dim) + torch.logsumexp(ln, dim)
        s = torch.where(anchor, s, torch.zeros_like(s))
        row = (F.softplus(s) - torch.log1p(n_p * n_n)) / log_scale
        out.append((row * anchor).sum() / anchor.sum().clamp_min(1))
    return (out[0] + out[1]) / 2


def matching_nll(log_plan: Tensor, pos: Tensor, src_mask: Tensor, tgt_mask: Tensor) -> Tensor:
    """Negative log-likelihood of the GT assignment under ``log_plan (B, N + 1, M + 1)``: the
    positives, real source rows without one in the dustbin column, real target columns
    without one in the dustbin row (the original's fine-level loss)."""
    B, N, M = pos.shape
    labels = torch.zeros_like(log_plan, dtype=torch.bool)
    labels[:, :N, :M] = pos
    labels[:, :N, M] = src_mask & ~pos.any(2)
    labels[:, N, :M] = tgt_mask & ~pos.any(1)
    return -(log_plan * labels).sum() / labels.sum().clamp_min(1)
