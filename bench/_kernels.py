"""Compiled CPU kernels (numba) behind a few ``bench.geometry`` functions.

Only the hot loops that torch runs badly on a CPU as many tiny batched ops live here;
each has a plain torch twin in ``bench.geometry`` (used on other devices, for autograd,
and when numba is missing), with the same results up to rounding. Compiled on first
use and cached on disk next to this file (``__pycache__``).

``available()`` is False when numba cannot be imported (or ``BENCH_NO_NUMBA=1``).
"""
from __future__ import annotations

import os

import numpy as np

_nb = None
_nn_kernel = None


def available() -> bool:
    global _nb
    if _nb is None:
        if os.environ.get("BENCH_NO_NUMBA", "") not in ("", "0"):
            _nb = False
        else:
            try:
                import numba  # noqa: F401

                _nb = True
            except Exception:  # pragma: no cover - numba is a dependency
                _nb = False
    return bool(_nb)


def _compile_nn():
    import numba

    @numba.njit(cache=True, nogil=True, boundscheck=False)
    def nn(q, r, ref_mask, use_mask, out_v, out_i):  # pragma: no cover - compiled
        """``q (B, N, 3)``, ``r (B, M, 3)`` float64, ``ref_mask (B, M)`` bool (read when
        ``use_mask``) -> ``out_v (B, N)`` squared distance, ``out_i (B, N)`` int64 index.
        Scores ``|r|^2 - 2 q.r`` on clouds centred on the reference's mean (the torch
        twin's formula); the loop runs over reference points outside and queries inside,
        so the compare-and-select vectorises across queries. Strict ``<`` in index order:
        ties go to the lowest index. The distance is recomputed from the chosen pair."""
        B, N, M = q.shape[0], q.shape[1], r.shape[1]
        qx = np.empty(N)
        qy = np.empty(N)
        qz = np.empty(N)
        bv = np.empty(N)
        bi = np.empty(N, dtype=np.int64)
        for b in range(B):
            cx = 0.0
            cy = 0.0
            cz = 0.0
            for j in range(M):
                cx += r[b, j, 0]
                cy += r[b, j, 1]
                cz += r[b, j, 2]
            cx /= M
            cy /= M
            cz /= M
            for i in range(N):
                qx[i] = q[b, i, 0] - cx
                qy[i] = q[b, i, 1] - cy
                qz[i] = q[b, i, 2] - cz
                bv[i] = np.inf
                bi[i] = 0
            for j in range(M):
                if use_mask and not ref_mask[b, j]:
                    continue
                x = r[b, j, 0] - cx
                y = r[b, j, 1] - cy
                z = r[b, j, 2] - cz
                rx = -2.0 * x
                ry = -2.0 * y
                rz = -2.0 * z
                rr = x * x + y * y + z * z
                for i in range(N):
                    s = qx[i] * rx + qy[i] * ry + qz[i] * rz + rr
                    m = s < bv[i]
                    bv[i] = s if m else bv[i]
                    bi[i] = j if m else bi[i]
            for i in range(N):
                k = bi[i]
                out_i[b, i] = k
                if bv[i] == np.inf:
                    out_v[b, i] = np.inf
                else:
                    dx = qx[i] - (r[b, k, 0] - cx)
                    dy = qy[i] - (r[b, k, 1] - cy)
                    dz = qz[i] - (r[b, k, 2] - cz)
                    out_v[b, i] = dx * dx + dy * dy + dz * dz

    return nn


def nearest_neighbor_f64(q: np.ndarray, r: np.ndarray, ref_mask: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Numba nearest neighbour on contiguous float64 arrays; see ``bench.geometry.nearest_neighbor``."""
    global _nn_kernel
    if _nn_kernel is None:
        _nn_kernel = _compile_nn()
    B, N = q.shape[:2]
    out_v = np.empty((B, N), dtype=np.float64)
    out_i = np.empty((B, N), dtype=np.int64)
    use_mask = ref_mask is not None
    m = ref_mask if use_mask else np.ones((1, 1), dtype=np.bool_)
    _nn_kernel(q, r, m, use_mask, out_v, out_i)
    return out_v, out_i
