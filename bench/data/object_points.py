"""Each object's own points beside its centroid (a dataset's ``object_points`` option).

An object's points are sub-sampled to a fixed count ``n`` (all of them in a seeded random order and then
seeded repetitions where it has fewer, as the nodes are padded by random repetition) and kept relative to
its centroid, in the scan's axes: ``points[k] + centroid[k]`` are real points of object ``k``. A rigid
motion of the scan moves the centroids and turns the object points with it (:func:`turned`).
"""
from __future__ import annotations

import numpy as np


def sample_object_points(points: np.ndarray, cluster: np.ndarray, centroids: np.ndarray, n: int,
                         seed: int = 0) -> np.ndarray:
    """``(C, n, 3)`` float32: the points of each cluster ``c`` (``cluster (P,)``: 0..C-1, -1 for none) of
    ``points (P, 3)``, sub-sampled to ``n`` and minus ``centroids[c]`` (``(C, 3)``). Cluster ``c`` draws from
    its own generator seeded by ``(seed, c)``, so a cluster's sample does not depend on the others."""
    C = centroids.shape[0]
    out = np.zeros((C, n, 3), np.float32)
    order = np.argsort(cluster, kind="stable")
    starts = np.searchsorted(cluster[order], np.arange(C + 1))
    for c in range(C):
        idx = order[starts[c]:starts[c + 1]]
        if idx.size == 0:
            continue
        rng = np.random.default_rng([int(seed), c])
        pick = rng.permutation(idx.size)[:n]
        if idx.size < n:
            pick = np.concatenate([pick, rng.integers(0, idx.size, n - idx.size)])
        out[c] = points[idx[pick], :3] - centroids[c]
    return out


def turned(points: np.ndarray | None, R: np.ndarray) -> np.ndarray | None:
    """Object points ``(K, n, 3)`` of a scan turned by the rotation ``R (3, 3)`` of a rigid motion of it."""
    return None if points is None else (points @ R.T.astype(points.dtype)).astype(points.dtype)
