"""Which scans pair up, from the sensor's positions alone (pure; no files): the distance-band
rule of the paper's tables, the DGR / Predator / GeoTransformer 10 m rule, and the splits.

Shared by ``kitti_objects`` (real poses) and ``street_sim`` (simulated ones)."""
from __future__ import annotations

import numpy as np


def band_pairs(positions: np.ndarray, lo: float, hi: float, centre: float, window: int = 200,
               stride: int = 1) -> list[tuple[int, int, float]]:
    """Pairs ``(a, b, distance_m)`` of row indices into ``positions (F, 3)``, ``a < b``:
    for every ``stride``-th ``a`` the ``b`` in ``(a, a + window]`` with ``lo <= d <= hi``
    closest to ``centre`` (none if no frame falls in the band)."""
    F = positions.shape[0]
    out = []
    for a in range(0, F, stride):
        b = np.arange(a + 1, min(F, a + window + 1))
        if b.size == 0:
            continue
        d = np.linalg.norm(positions[b] - positions[a], axis=1)
        ok = (d >= lo) & (d <= hi)
        if ok.any():
            k = np.flatnonzero(ok)[np.argmin(np.abs(d[ok] - centre))]
            out.append((a, int(b[k]), float(d[k])))
    return out


def dgr_pairs(positions: np.ndarray, min_dist: float = 10.0, window: int = 100) -> list[tuple[int, int, float]]:
    """The DGR / FCGF / Predator / GeoTransformer KITTI pair rule on ``positions (F, 3)``:
    from the current frame, the last frame still within ``min_dist`` (the frame before
    the first one farther than it, looking ``window`` frames ahead) is its partner; the
    next search starts after the partner. On the full odometry set: 1358 / 180 / 555."""
    F = positions.shape[0]
    out = []
    cur = 0
    while cur < F:
        ahead = positions[cur:cur + window]
        far = np.flatnonzero(np.linalg.norm(ahead - positions[cur], axis=1) > min_dist)
        if far.size == 0:
            cur += 1
            continue
        nxt = cur + int(far[0]) - 1
        if nxt > cur:
            out.append((cur, nxt, float(np.linalg.norm(positions[nxt] - positions[cur]))))
        cur = nxt + 1
    return out


def split_random(n: int, fractions=(0.6, 0.2, 0.2), seed: int = 0) -> dict[str, np.ndarray]:
    """Seeded 60/20/20 split of ``n`` items: indices per split."""
    perm = np.random.default_rng(seed).permutation(n)
    a = int(round(fractions[0] * n))
    b = a + int(round(fractions[1] * n))
    return {"train": np.sort(perm[:a]), "val": np.sort(perm[a:b]), "test": np.sort(perm[b:])}


def split_frames(frames: list[int], fractions=(0.6, 0.2, 0.2)) -> dict[str, set[int]]:
    """Contiguous blocks of a sequence's frames: the first 60 % train, next 20 % val, rest test."""
    n = len(frames)
    a = int(round(fractions[0] * n))
    b = a + int(round(fractions[1] * n))
    return {"train": set(frames[:a]), "val": set(frames[a:b]), "test": set(frames[b:])}
