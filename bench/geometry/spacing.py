"""Point spacing: masked medians and the median nearest-neighbour distance of a cloud.
"""
from __future__ import annotations

import torch

Tensor = torch.Tensor


def masked_median(v: Tensor, valid: Tensor) -> Tensor:
    """Median over the last axis of ``v (B, N)`` where ``valid``; NaN where none is valid."""
    big = torch.where(valid, v, torch.full_like(v, float("inf")))
    s = big.sort(-1).values
    n = valid.sum(-1)
    idx = ((n - 1).clamp_min(0) // 2)[:, None]
    med = s.gather(-1, idx)[:, 0]
    return torch.where(n > 0, med, torch.full_like(med, float("nan")))


def nn_spacing(x: Tensor, mask: Tensor) -> Tensor:
    """Median distance of each real point of ``x (B, N, 3)`` to its nearest *distinct* real
    point (repeated points do not count as neighbours): ``(B,)``, NaN if none."""
    d = torch.cdist(x, x)
    scale = d.amax(dim=(1, 2), keepdim=True).clamp_min(1e-12)
    pair = mask[:, :, None] & mask[:, None, :] & (d > 1e-6 * scale)
    d = torch.where(pair, d, torch.full_like(d, float("inf")))
    nn_d = d.min(-1).values
    return masked_median(nn_d, torch.isfinite(nn_d) & mask)
