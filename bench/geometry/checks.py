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
    if points.shape[0] < min_points:
        raise InputError(f"{name}: {points.shape[0]} point(s); registration needs at least {min_points}")
    p = points.double()
    c = p - p.mean(0)
    s = torch.linalg.svdvals(c)
    scale = max(float(s[0]), 1e-300)
    if float(s[0]) <= 1e-9 * max(1.0, float(p.abs().max())):
        raise InputError(f"{name}: all {points.shape[0]} points are identical")
    if float(s[1]) <= 1e-9 * scale:
        raise InputError(f"{name}: all points are collinear; the rotation about that line is undetermined")
