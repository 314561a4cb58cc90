"""The input checks of a teacher run: every pair a teacher cannot register, and why."""
from __future__ import annotations

import torch

from ..api import PairBatch

Tensor = torch.Tensor


def batch_problems(batch: PairBatch, min_points: int = 3) -> list[tuple[int, str]]:
    """``(pair index, message)`` for every pair a teacher cannot register, with the
    messages of :func:`bench.geometry.check_cloud`: NaN/inf coordinates, fewer than
    ``min_points`` real points, all points identical or collinear. Batched (one SVD call)."""
    out: list[tuple[int, str]] = []
    sm, tm = batch.masks()
    for name, x, m in (("src", batch.src, sm), ("tgt", batch.tgt, tm)):
        x = x.double()
        fast = _cloud_stats_fast(x, m)
        if fast is not None:
            count, n_bad_all, amax, s = fast
            finite = None
        else:
            finite = torch.isfinite(x).all(-1) | ~m
            count = m.sum(-1)
            xz = torch.where(m[..., None], torch.nan_to_num(x), torch.zeros_like(x))
            mu = xz.sum(1) / count.clamp_min(1)[:, None]
            c = torch.where(m[..., None], xz - mu[:, None], torch.zeros_like(xz))
            s = torch.linalg.svdvals(c)  # (B, 3)
            amax = xz.abs().amax((1, 2)).clamp_min(1.0)
            n_bad_all = (~finite).sum(-1)
        bad_finite = (n_bad_all > 0).nonzero().flatten().tolist()
        bad_count = (count < min_points).nonzero().flatten().tolist()
        same = (s[:, 0] <= 1e-9 * amax).nonzero().flatten().tolist()
        line = (s[:, 1] <= 1e-9 * s[:, 0].clamp_min(1e-300)).nonzero().flatten().tolist()
        seen: set[int] = set()
        for b in bad_finite:
            n_bad = int(n_bad_all[b])
            out.append((b, f"pair {b}: {name}: {n_bad} point(s) have NaN or infinite coordinates"))
            seen.add(b)
        for b in bad_count:
            if b not in seen:
                n = int(count[b])
                msg = "the cloud is empty" if n == 0 else f"{n} point(s); registration needs at least {min_points}"
                out.append((b, f"pair {b}: {name}: {msg}"))
                seen.add(b)
        for b in same:
            if b not in seen:
                out.append((b, f"pair {b}: {name}: all {int(count[b])} points are identical"))
                seen.add(b)
        for b in line:
            if b not in seen:
                out.append((b, f"pair {b}: {name}: all points are collinear; the rotation about that line is undetermined"))
                seen.add(b)
    return sorted(out)


def _cloud_stats_fast(x: Tensor, m: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor] | None:
    """``batch_problems``' statistics by one compiled pass (CPU, numba): real-point count,
    non-finite real points, ``max(1, max |x|)`` and singular values ``(B, 2)``. The singular
    values come from the 3x3 Gram matrix (accurate to ~1e-8 of the largest); every cloud
    whose estimate is within a factor 1e3 of a threshold is re-done by the exact SVD, so
    the flags are those of the torch code. None where the fast path does not apply: off the CPU, without numba,
    and for a single pair while the compiled kernels are not loaded yet (one pair's torch SVD takes milliseconds;
    loading numba and its first kernel from the cache takes seconds: ``bench register`` on a scan pair)."""
    import sys

    from .. import _kernels

    if x.device.type != "cpu" or (x.shape[0] <= 1 and "bench._numba_kernels" not in sys.modules) \
            or not _kernels.available():
        return None
    st = torch.from_numpy(_kernels.cloud_stats_f64(x.detach().contiguous().numpy(), m.contiguous().numpy()))
    count = st[:, 0].long()
    n_bad = st[:, 1].long()
    amax = st[:, 2].clamp_min(1.0)
    s = st[:, 3:5].clone()
    near = (n_bad == 0) & ((s[:, 0] <= 1e-6 * amax) | (s[:, 1] <= 1e-6 * s[:, 0].clamp_min(1e-300)))
    if bool(near.any()):  # exact singular values where the estimate is near a threshold
        xs, ms = x[near], m[near]
        xz = torch.where(ms[..., None], xs, torch.zeros_like(xs))
        mu = xz.sum(1) / count[near].clamp_min(1)[:, None]
        c = torch.where(ms[..., None], xz - mu[:, None], torch.zeros_like(xz))
        s[near] = torch.linalg.svdvals(c)[:, :2]
    return count, n_bad, amax, s
