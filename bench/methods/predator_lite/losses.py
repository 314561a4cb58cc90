"""Predator's losses with the paper's closest-match labels instead of radius filtering.

* Positives: ``(i, j)`` is a positive when target ``j`` is the closest target of the
  GT-moved source ``i`` *and* ``i`` is the closest source of ``j`` (mutual closest match;
  repeated points at the same place count together). No radius: a point whose closest
  match is not mutual has no counterpart (partial overlap) and is no anchor.
* Negatives of an anchor: real points farther than its closest match plus a safe margin
  (``safe``, a fraction of the cloud's point spacing: repeated / near-identical points are
  never pushed apart).
* Overlap label: the point has a (mutual) closest match. Saliency (matchability) label of
  an overlap point: its nearest neighbour in descriptor space is one of its closest matches.

Circle loss as in Predator (distance form, both directions, ``log_scale``, margins and
optima), shifted by its value at the optimum (a constant: ``log(1 + #pos * #neg)`` per
anchor) so that 0 means every margin is met; the gradient is unchanged. BCE losses are
class-balanced as in Predator; when a batch holds one class only, unweighted.
"""
from __future__ import annotations

import torch
from torch import nn

from ... import geometry as G

Tensor = torch.Tensor

_NEG = -1e9  # finite "minus infinity" for masked logsumexp (no NaN gradient on empty rows)


def closest_match_labels(src: Tensor, tgt: Tensor, sm: Tensor, tm: Tensor, T_gt: Tensor,
                         safe: Tensor) -> dict[str, Tensor]:
    """Labels from the ground truth. ``src (B, N, 3)``, ``tgt (B, M, 3)`` (metres), masks
    ``(B, N)`` / ``(B, M)``, ``T_gt (B, 4, 4)``, ``safe (B,)`` metres. Returns ``pos (B, N, M)``,
    ``neg_s`` / ``neg_t (B, N, M)`` (negatives of source / target anchors), ``over_s (B, N)``,
    ``over_t (B, M)`` bool."""
    moved = G.apply_transform(T_gt, src)
    valid = sm[:, :, None] & tm[:, None, :]
    d = torch.cdist(moved, tgt)
    d = torch.where(valid, d, torch.full_like(d, float("inf")))
    ds = d.min(-1, keepdim=True).values  # (B, N, 1) closest target distance
    dt = d.min(-2, keepdim=True).values  # (B, 1, M) closest source distance
    tol = 1e-5 * (1.0 + d.masked_fill(~valid, 0.0))
    pos = valid & (d <= ds + tol) & (d <= dt + tol)
    safe = safe[:, None, None]
    neg_s = valid & (d > ds + safe) & ~pos
    neg_t = valid & (d > dt + safe) & ~pos
    return {"pos": pos, "neg_s": neg_s, "neg_t": neg_t, "over_s": pos.any(-1), "over_t": pos.any(-2)}


def descriptor_distance(ds: Tensor, dt: Tensor) -> Tensor:
    """Euclidean distance of unit descriptors ``(B, N, D)``, ``(B, M, D)`` -> ``(B, N, M)``,
    as ``sqrt(2 - 2 cos)`` (finite gradient at 0)."""
    return (2.0 - 2.0 * ds @ dt.transpose(1, 2)).clamp_min(1e-12).sqrt()


def _circle_rows(dist: Tensor, pos: Tensor, neg: Tensor, log_scale: float, pos_margin: float, neg_margin: float,
                 pos_optimal: float, neg_optimal: float) -> tuple[Tensor, Tensor]:
    """Circle loss of each anchor row of ``dist (B, N, M)``; returns ``(sum, count)``."""
    pos_w = (dist - pos_optimal).clamp_min(0).detach()
    neg_w = (neg_optimal - dist).clamp_min(0).detach()
    lp = (log_scale * (dist - pos_margin) * pos_w).masked_fill(~pos, _NEG)
    ln = (log_scale * (neg_margin - dist) * neg_w).masked_fill(~neg, _NEG)
    n_pos, n_neg = pos.sum(-1), neg.sum(-1)
    anchor = (n_pos > 0) & (n_neg > 0)
    floor = torch.log(n_pos.clamp_min(1).to(dist.dtype)) + torch.log(n_neg.clamp_min(1).to(dist.dtype))
    row = (nn.functional.softplus(torch.logsumexp(lp, -1) + torch.logsumexp(ln, -1))
           - nn.functional.softplus(floor)) / log_scale
    row = torch.where(anchor, row, torch.zeros_like(row))
    return row.sum(), anchor.sum()


def circle_loss(dist: Tensor, labels: dict[str, Tensor], log_scale: float = 24.0, pos_margin: float = 0.1,
                neg_margin: float = 1.4, pos_optimal: float = 0.1, neg_optimal: float = 1.4) -> Tensor:
    """Mean of the source-anchor and target-anchor circle losses; ``dist (B, N, M)``."""
    args = (log_scale, pos_margin, neg_margin, pos_optimal, neg_optimal)
    s_sum, s_n = _circle_rows(dist, labels["pos"], labels["neg_s"], *args)
    t_sum, t_n = _circle_rows(dist.transpose(1, 2), labels["pos"].transpose(1, 2), labels["neg_t"].transpose(1, 2),
                              *args)
    return 0.5 * (s_sum / s_n.clamp_min(1) + t_sum / t_n.clamp_min(1))


def balanced_bce(logit: Tensor, label: Tensor, valid: Tensor) -> Tensor:
    """Class-balanced BCE over the ``valid`` entries (Predator's weighting: the positives
    weighted by the negatives' share and vice versa; one class only: unweighted)."""
    y = label.to(logit.dtype)
    n = valid.sum()
    if int(n) == 0:
        return logit.sum() * 0.0
    p = (y * valid).sum() / n
    both = (p > 0) & (p < 1)
    w = torch.where(y > 0.5, 1.0 - p, p)
    w = torch.where(both, w, torch.ones_like(w))
    w = torch.where(valid, w, torch.zeros_like(w))
    bce = nn.functional.binary_cross_entropy_with_logits(logit, y, reduction="none")
    return (w * bce).sum() / w.sum().clamp_min(1e-12)


def saliency_labels(dist: Tensor, labels: dict[str, Tensor], sm: Tensor, tm: Tensor) -> tuple[Tensor, Tensor]:
    """Matchability of source / target points: the descriptor nearest neighbour (over real
    points of the other cloud) is one of the closest matches. ``(B, N)``, ``(B, M)`` bool."""
    d = dist.detach()
    j = d.masked_fill(~tm[:, None, :], float("inf")).argmin(-1)  # (B, N)
    i = d.masked_fill(~sm[:, :, None], float("inf")).argmin(-2)  # (B, M)
    pos = labels["pos"]
    sal_s = pos.gather(2, j[..., None])[..., 0]
    sal_t = pos.gather(1, i[:, None, :])[:, 0]
    return sal_s, sal_t
