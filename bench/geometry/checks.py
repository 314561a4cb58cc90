"""Input checks: a cloud that cannot be registered is refused with a clear message.
"""
from __future__ import annotations

import torch

Tensor = torch.Tensor


def check_cloud(points: Tensor, name: str = "cloud", min_points: int = 3) -> None:
    """Raise :class:`bench.api.InputError` for a cloud that cannot be registered:
    wrong shape, NaN/inf, fewer than ``min_points`` points, all points identical or
    collinear. ``points`` is ``(N, 3)``."""
    from ..api import InputError

    if points.dim() != 2 or points.shape[-1] != 3:
        raise InputError(f"{name}: expected an (N, 3) array of points, got shape {tuple(points.shape)}")
    if points.shape[0] == 0:
        raise InputError(f"{name}: the cloud is empty")
    if not torch.isfinite(points).all():
        bad = int((~torch.isfinite(points)).any(-1).sum())
        raise InputError(f"{name}: {bad} point(s) have NaN or infinite coordinates")
    from ..io.common import check_spread  # one rule for a tensor and for a file's numpy array

    check_spread(points.detach().double().cpu().numpy(), name, min_points)
