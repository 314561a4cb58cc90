"""Procrustes: the rigid transform that best aligns corresponded points, weighted, robust
or regularised. ``src``/``tgt`` are ``(B, K, 3)``, weights ``(B, K)``.
"""
from __future__ import annotations

import math

import torch

from .transforms import apply_transform, make_transform

Tensor = torch.Tensor

#: relative singular-value ratio under which a Procrustes problem is flagged degenerate
DEGENERATE_RATIO = 1e-6


def procrustes(
    src: Tensor,
    tgt: Tensor,
    weights: Tensor | None = None,
    eps: float = 1e-12,
) -> tuple[Tensor, Tensor]:
    """Weighted Kabsch/Umeyama (no scale): the ``T`` minimising
    ``sum_i w_i |R src_i + t - tgt_i|^2``.

    Args:
        src: ``(B, K, 3)`` points to move.
        tgt: ``(B, K, 3)`` corresponding points.
        weights: ``(B, K)`` non-negative weights (0 for padding / no match);
            None means all ones.
    Returns:
        ``T (B, 4, 4)`` and ``ok (B,)`` bool. ``ok`` is False where the problem is
        degenerate (total weight ~0, or all weighted points on a line or a point);
        there ``T`` is still a proper rotation (det +1, never NaN): the identity
        when the weights vanish, otherwise the SVD's answer with the reflection fixed.
    """
    if weights is None:
        weights = torch.ones(src.shape[:-1], dtype=src.dtype, device=src.device)
    w = weights.to(src.dtype).clamp_min(0)
    wsum = w.sum(-1, keepdim=True)  # (B, 1)
    has_weight = wsum[..., 0] > eps
    wn = w / wsum.clamp_min(eps)
    mu_s = (wn[..., None] * src).sum(-2)  # (B, 3)
    mu_t = (wn[..., None] * tgt).sum(-2)
    xs = src - mu_s[..., None, :]
    xt = tgt - mu_t[..., None, :]
    H = (xs * wn[..., None]).transpose(-1, -2) @ xt  # (B, 3, 3)
    H = torch.nan_to_num(H)
    U, S, Vh = torch.linalg.svd(H)
    V = Vh.transpose(-1, -2)
    d = torch.sign(torch.det(V @ U.transpose(-1, -2)))
    d = torch.where(d == 0, torch.ones_like(d), d)
    D = torch.ones_like(S)
    D[..., 2] = d
    R = V @ (D[..., None] * U.transpose(-1, -2))
    scale = S[..., 0].clamp_min(eps)
    # a line (or a point) leaves the rotation about it undetermined: rank < 2
    nondegenerate = S[..., 1] > DEGENERATE_RATIO * scale
    ok = has_weight & nondegenerate & (S[..., 0] > eps)
    eye = torch.eye(3, dtype=src.dtype, device=src.device).expand_as(R)
    R = torch.where(has_weight[..., None, None], R, eye)
    t = mu_t - (R @ mu_s[..., None])[..., 0]
    t = torch.where(has_weight[..., None], t, torch.zeros_like(t))
    return make_transform(R, t), ok


#: the robust kernels of :func:`robust_procrustes`
ROBUST_KERNELS = ("geman_mcclure", "cauchy")


def robust_procrustes(
    src: Tensor,
    tgt: Tensor,
    weights: Tensor | None = None,
    sigma: float = 1.0,
    kernel: str = "geman_mcclure",
    iterations: int = 20,
) -> tuple[Tensor, Tensor]:
    """:func:`procrustes` with a robust kernel on the residuals, by iteratively reweighted
    least squares: start from the weighted fit, then refit ``iterations`` times with
    ``weights * rho'(r) / r`` of each pair's residual ``r = |R src + t - tgt|``.

    ``geman_mcclure``: ``(sigma^2 / (sigma^2 + r^2))^2`` (KISS-ICP's kernel; a pair ``3 sigma``
    off weighs 1 %); ``cauchy``: ``1 / (1 + (r / sigma)^2)``. ``sigma`` is in the points' units.
    A fit whose robust weights vanish (every pair far off) keeps the last fit that had weight.

    Returns ``T (B, 4, 4)`` and ``ok (B,)``: ``ok`` of the starting (weighted, unkernelled) fit, as
    :func:`procrustes`; a reweighted fit that is degenerate is not taken.
    """
    if kernel not in ROBUST_KERNELS:
        raise ValueError(f"robust_procrustes: kernel must be one of {', '.join(ROBUST_KERNELS)}, got {kernel!r}")
    if not (sigma > 0 and math.isfinite(sigma)):
        raise ValueError(f"robust_procrustes: sigma must be a positive number, got {sigma!r}")
    if weights is None:
        weights = torch.ones(src.shape[:-1], dtype=src.dtype, device=src.device)
    w0 = weights.to(src.dtype).clamp_min(0)
    T, ok = procrustes(src, tgt, w0)
    s2 = float(sigma) ** 2
    for _ in range(int(iterations)):
        r2 = (apply_transform(T, src) - tgt).pow(2).sum(-1)
        k = (s2 / (s2 + r2)).pow(2) if kernel == "geman_mcclure" else 1.0 / (1.0 + r2 / s2)
        T_new, ok_new = procrustes(src, tgt, w0 * k)
        keep = ok_new[:, None, None]
        T = torch.where(keep, T_new, T)
    return T, ok


def regularized_procrustes(src: Tensor, tgt: Tensor, weights: Tensor, reg: float) -> tuple[Tensor, Tensor]:
    """:func:`procrustes` of ``src``/``tgt (B, K, 3)`` with weights ``weights (B, K)`` and a Tikhonov term
    ``reg * (weighted mean squared radius of src / 3) * I`` added to the weighted cross-covariance ``H``,
    through six virtual pairs ``mu_s +- a e_k -> mu_t +- a e_k`` of total weight ``3 reg`` times the
    weight sum (the weighted centroids stay where they are). Near-degenerate matches (a line) then
    still give a proper, finite rotation."""
    wsum = weights.sum(1, keepdim=True)
    wn = weights / wsum.clamp_min(1e-12)
    mu_s = (wn[..., None] * src).sum(1, keepdim=True)  # (B, 1, 3)
    mu_t = (wn[..., None] * tgt).sum(1, keepdim=True)
    a = ((wn * (src - mu_s).square().sum(-1)).sum(1) / 3).sqrt()[:, None, None]  # (B, 1, 1)
    eye = torch.eye(3, dtype=src.dtype, device=src.device)
    offs = torch.cat([eye, -eye])[None] * a  # (B, 6, 3)
    vs, vt = mu_s + offs, mu_t + offs
    wv = (reg * wsum / 2).expand(-1, 6)
    return procrustes(torch.cat([src, vs], 1), torch.cat([tgt, vt], 1), torch.cat([weights, wv], 1))
