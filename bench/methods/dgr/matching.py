"""DGR's correspondence and registration stages, with the paper's changes for sparse clouds.

* :func:`mutual_matches`: nearest neighbours in feature space, kept where mutual (DGR's
  ``mutual`` filter), then topped up with the most similar one-way matches until at least
  ``max(min_matches, ceil(min_fraction * n))`` are selected (the original asked for 200).
* :func:`weighted_registration`: DGR's weighted Procrustes on the inlier probabilities
  (``bench.geometry.procrustes``), with weight clipping, a small weight floor (adaptive
  regularisation: the problem is solved in per-pair normalised units, so the floor and
  Procrustes' eps are relative to the cloud), a fallback confidence when few matches
  exist, and the safeguard: where the weighted problem is degenerate or the inlier
  weights sum below a threshold, an unweighted Procrustes over all matches (radius
  filtering disabled) replaces it (the original ran RANSAC there).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from ... import geometry as G

Tensor = torch.Tensor


@dataclass(frozen=True)
class Matches:
    """Feature matches of every source point.

    Attributes:
        idx: ``(B, N)`` long, target index of each source point's feature nearest neighbour.
        score: ``(B, N)`` its similarity (-inf where the source point is not valid).
        available: ``(B, N)`` bool, the source point is valid and has a target to match.
        mutual: ``(B, N)`` bool, the match is mutual.
        selected: ``(B, N)`` bool, the correspondences DGR keeps (mutual + top-up).
    """

    idx: Tensor
    score: Tensor
    available: Tensor
    mutual: Tensor
    selected: Tensor


def min_count(n_available: Tensor, min_matches: int, min_fraction: float) -> Tensor:
    """``max(min_matches, ceil(min_fraction * n))``, capped at ``n``: ``(B,)`` long."""
    frac = torch.ceil(n_available.to(torch.float64) * float(min_fraction)).long()
    need = torch.clamp(frac, min=int(min_matches))
    return torch.minimum(need, n_available)


@torch.no_grad()
def mutual_matches(f_src: Tensor, f_tgt: Tensor, src_valid: Tensor, tgt_valid: Tensor,
                   min_matches: int = 10, min_fraction: float = 0.1) -> Matches:
    """Mutual nearest neighbours in feature space, topped up to the minimum count.

    Args:
        f_src: ``(B, N, C)`` unit source descriptors; f_tgt: ``(B, M, C)``.
        src_valid: ``(B, N)`` bool; tgt_valid: ``(B, M)`` bool (padding, duplicates False).
    The top-up takes, among the valid non-mutual source points, those whose one-way
    match is most similar; ties go to the lower index (stable sort).
    """
    B, N = f_src.shape[:2]
    sim = f_src @ f_tgt.transpose(1, 2)  # cosine similarity (B, N, M)
    pair_ok = src_valid[:, :, None] & tgt_valid[:, None, :]
    sim = sim.masked_fill(~pair_ok, float("-inf"))
    score, idx = sim.max(-1)  # source -> target
    back = sim.max(1).indices  # target -> source (B, M)
    available = src_valid & tgt_valid.any(-1, keepdim=True)
    ar = torch.arange(N, device=f_src.device).expand(B, N)
    mutual = available & (torch.gather(back, 1, idx) == ar)
    idx = idx.masked_fill(~available, 0)
    score = score.masked_fill(~available, float("-inf"))
    need = torch.maximum(min_count(available.sum(-1), min_matches, min_fraction), mutual.sum(-1))
    # mutual matches first, then one-way ones by similarity (cosine <= 1 < 3)
    priority = torch.where(mutual, score + 3.0, score).masked_fill(~available, float("-inf"))
    order = torch.sort(priority, dim=-1, descending=True, stable=True).indices
    rank = torch.empty_like(order).scatter_(1, order, ar.contiguous())
    selected = available & (rank < need[:, None])
    return Matches(idx=idx, score=score, available=available, mutual=mutual, selected=selected)


def registration_weights(probs: Tensor, selected: Tensor, clip_weight: float = 0.05, weight_floor: float = 1e-3,
                         few_matches: int = 10, fallback_confidence: float = 0.5) -> tuple[Tensor, Tensor, Tensor]:
    """Procrustes weights from inlier probabilities ``(B, K)`` on the ``selected (B, K)``
    correspondences: probabilities under ``clip_weight`` are zeroed (DGR's weight clipping),
    pairs with fewer than ``few_matches`` selected correspondences get the uniform
    ``fallback_confidence`` instead of the network's, and ``weight_floor`` is added to every
    selected correspondence (regulariser). Returns weights ``(B, K)``, the clipped
    confidences ``(B, K)`` (0 off ``selected``) and the fallback flags ``(B,)``."""
    p = probs.clamp(0.0, 1.0)
    p = torch.where(p < clip_weight, torch.zeros_like(p), p)
    few = selected.sum(-1) < int(few_matches)
    p = torch.where(few[:, None], torch.full_like(p, float(fallback_confidence)), p)
    sel = selected.to(p.dtype)
    conf = p * sel
    return conf + float(weight_floor) * sel, conf, few


def weighted_registration(src: Tensor, tgt: Tensor, probs: Tensor, selected: Tensor, all_matches: Tensor,
                          clip_weight: float = 0.05, weight_floor: float = 1e-3, few_matches: int = 10,
                          fallback_confidence: float = 0.5, safeguard_wsum: float = 2.0) -> tuple[Tensor, Tensor, dict]:
    """Weighted Procrustes with DGR's safeguard.

    Args:
        src: ``(B, K, 3)`` source points of the correspondences; tgt: ``(B, K, 3)`` their matches.
        probs: ``(B, K)`` inlier probabilities; selected: ``(B, K)`` bool, the kept correspondences.
        all_matches: ``(B, K)`` bool, every available match (the safeguard's set).
    Returns:
        ``T (B, 4, 4)`` (always a proper rotation), ``ok (B,)`` (the chosen solve's flag) and
        ``info`` with ``safeguard (B,)``, ``fallback (B,)``, ``wsum (B,)`` and ``weights (B, K)``.
    """
    w, conf, few = registration_weights(probs, selected, clip_weight, weight_floor, few_matches, fallback_confidence)
    T_w, ok_w = G.procrustes(src, tgt, w)
    wsum = conf.sum(-1)
    guard = ~ok_w | (wsum < float(safeguard_wsum))
    T_all, ok_all = G.procrustes(src, tgt, all_matches.to(src.dtype))
    T = torch.where(guard[:, None, None], T_all, T_w)
    ok = torch.where(guard, ok_all, ok_w)
    weights = torch.where(guard[:, None], all_matches.to(w.dtype), w)
    return T, ok, {"safeguard": guard, "fallback": few, "wsum": wsum, "weights": weights}
