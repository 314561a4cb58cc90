"""Compiled CPU kernels (numba) behind a few ``bench.geometry`` functions.

Only the hot loops that torch runs badly on a CPU as many tiny batched ops live here;
each has a plain torch twin in ``bench.geometry`` (used on other devices, for autograd,
and when numba is missing), with the same results up to rounding. The kernels live in
``bench._numba_kernels`` (imported on first use; compiled once and cached on disk).

``available()`` is False when numba cannot be imported (or ``BENCH_NO_NUMBA=1``).
"""
from __future__ import annotations

import os

import numpy as np

_nb = None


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


def _k():
    from . import _numba_kernels

    return _numba_kernels


def nearest_neighbor_f64(q: np.ndarray, r: np.ndarray, ref_mask: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Numba nearest neighbour on contiguous float64 arrays; see ``bench.geometry.nearest_neighbor``."""
    B, N = q.shape[:2]
    out_v = np.empty((B, N), dtype=np.float64)
    out_i = np.empty((B, N), dtype=np.int64)
    use_mask = ref_mask is not None
    m = ref_mask if use_mask else np.ones((1, 1), dtype=np.bool_)
    _k().nn(q, r, m, use_mask, out_v, out_i)
    return out_v, out_i


def run_p2p(src, tgt, sm, tm, t2s, max_it, tol, cut, with_p1, with_p2, out_dtype, normals=None, covariances=None):
    """A whole P2P ICP run per pair (point-to-plane when ``normals (B, R, 3)``, the
    reference cloud's, are given; Generalised ICP when ``covariances``, the GICP covariances
    ``(C_src (B, N, 3, 3), C_tgt (B, M, 3, 3))`` of the unmoved clouds, are given)
    (``bench.icp.teacher`` semantics for hints P2/P12), on
    contiguous float64 arrays ``src (B, N, 3)``, ``tgt (B, M, 3)``, bool masks. Returns a dict
    of numpy arrays: the recorded step fields (``bench.icp.specs.RECORDED``, padded to ``1 + S * max_it``
    steps) and the outputs."""
    from .icp.specs import RECORDED, recorder_layout

    B, N, M = src.shape[0], src.shape[1], tgt.shape[1]
    Q = M if t2s else N
    S = int(with_p1) + int(with_p2)
    H = 1 + S * int(max_it)
    kinds = {"float": out_dtype, "index": np.int64, "bool": np.bool_}
    o = {name: np.empty((B, H, *shape), dtype=kinds[kind]) for name, (shape, kind) in recorder_layout(N, Q).items()}
    o |= {
        "src_final": np.empty((B, N, 3), dtype=np.float64), "T_final": np.empty((B, 4, 4), dtype=np.float64),
        "corr_final": np.empty((B, Q), dtype=np.int64), "iterations": np.empty(B, dtype=np.int64),
        "degenerate": np.empty(B, dtype=np.bool_),
    }
    _k().run(src, tgt, sm, tm, bool(t2s), int(max_it), float(tol), float(cut), bool(with_p1), bool(with_p2),
                *(o[k] for k in RECORDED), o["src_final"], o["T_final"], o["corr_final"], o["iterations"],
                o["degenerate"], normals is not None,
                normals if normals is not None else np.zeros((1, 1, 3)),
                covariances is not None,
                *(covariances if covariances is not None else (np.zeros((1, 1, 3, 3)),) * 2))
    return o


def local_covariances_f64(x: np.ndarray, k: int, mask: np.ndarray | None) -> np.ndarray:
    """Numba k-NN covariances on a contiguous float64 ``x (B, N, 3)``; see
    ``bench.geometry.local_covariances``."""
    B, N = x.shape[:2]
    out = np.empty((B, N, 3, 3), dtype=np.float64)
    use_mask = mask is not None
    _k().cov(x, int(k), mask if use_mask else np.ones((1, 1), dtype=np.bool_), use_mask, out)
    return out


def normals_from_cov_f64(C: np.ndarray) -> np.ndarray:
    """Numba normals from contiguous float64 covariances ``C (P, 3, 3)`` -> ``(P, 3)``."""
    out = np.empty((C.shape[0], 3), dtype=np.float64)
    _k().nrm(C, out)
    return out


def gicp_covariances_f64(C: np.ndarray, epsilon: float, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """Numba GICP covariances from contiguous float64 covariances ``C (P, 3, 3)`` ->
    ``(P, 3, 3)`` and the ``(P,)`` flags of those whose smallest eigenvector is not well
    determined (see ``_numba_kernels.gicp_cov``)."""
    out = np.empty((C.shape[0], 3, 3), dtype=np.float64)
    amb = np.empty(C.shape[0], dtype=np.bool_)
    _k().gicp_cov(C, float(epsilon), float(tau), out, amb)
    return out, amb


def cloud_stats_f64(x: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Numba per-cloud input statistics ``(B, 5)``; see ``_numba_kernels.cloud_stats``."""
    out = np.empty((x.shape[0], 5), dtype=np.float64)
    _k().cloud_stats(x, m, out)
    return out
