"""A teacher's scan pair in numpy (no torch): what ``bench register`` runs for ``p2p_icp``, ``p2l_icp`` and
``g_icp`` on two scans, so that the command never imports torch (2-3 s here; issue 28 item 4, a fast CLI).

The same algorithm as the torch run the teachers' scan path makes (:meth:`bench.methods.teachers.TeacherMethod.
_register_large`: :func:`bench.icp.run_icp` on the prepared clouds, ``direction="src_to_tgt"``, the large
cut-off, ``relative_tolerance``), step for step, on one pair: the input checks of
:func:`bench.icp.batch_problems`, the point-to-plane stability fallback (:mod:`bench.icp.stability`), each
source point's nearest target point by a k-d tree (:class:`Neighbours`: Open3D's, which this path has loaded to
downsample; the same neighbours as the torch run's scipy ``cKDTree``, whose import alone costs 0.3-1.2 s here),
the ``k_normals``-neighbour normals (:func:`bench.geometry.normals`) and GICP covariances
(:func:`bench.geometry.regularized_covariances`), the three estimators and errors of :mod:`bench.icp.steps`
(Procrustes, Open3D's linearised point-to-plane and GICP Gauss-Newton steps, solved by Cholesky with the same
degeneracy guard), and the stopping rules of :mod:`bench.icp.batched` (``error <= tolerance``, the
``max_iterations``-th iteration, ``|e_prev - e| <= relative_tolerance * |e|``). Equal to the torch run to
rounding (tests/test_teacher_scan_numpy.py: 1e-6 on the real pairs; in practice ~1e-14), vectorised over points.

Only this case: one pair, every point real, ``src_to_tgt``; no hint trajectory is recorded (a scan's would not
fit in memory anyway). Everything else runs :func:`bench.icp.run_icp`.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from .config import TeacherConfig

#: as :data:`bench.icp.steps.SOLVE_RATIO` and :data:`bench.geometry.alignment.DEGENERATE_RATIO` (those modules
#: import torch; tests/test_teacher_scan_numpy.py checks the values agree)
SOLVE_RATIO = 1e-12
DEGENERATE_RATIO = 1e-6


def check_cloud(x: np.ndarray, name: str, min_points: int = 3) -> None:
    """:func:`bench.icp.batch_problems`' rules on one cloud of real points: raises :class:`InputError`
    (the spread by :func:`bench.io.common.check_spread`, the readers' rule)."""
    from ..io.common import check_spread

    if not np.isfinite(x).all():
        raise InputError(f"{name}: {int((~np.isfinite(x).all(-1)).sum())} point(s) have NaN or infinite coordinates")
    if len(x) == 0:
        raise InputError(f"{name}: the cloud is empty")
    check_spread(x, name, min_points)


class Neighbours:
    """Nearest neighbours in a fixed cloud ``ref (R, 3)`` float64 by Open3D's k-d tree (``open3d.core.nns``,
    nanoflann; multi-threaded): :meth:`query` gives the indices of the ``k`` nearest, nearest first, as scipy's
    ``cKDTree.query`` does (ties, which real clouds do not have, may go either way in either)."""

    def __init__(self, ref: np.ndarray):
        from .._open3d import load

        self._core = load().core
        self._nns = self._core.nns.NearestNeighborSearch(self._core.Tensor(np.ascontiguousarray(ref, np.float64)))
        if not self._nns.knn_index():
            raise RuntimeError("Open3D could not build a k-d tree")

    def query(self, x: np.ndarray, k: int) -> np.ndarray:
        """``(N, k)`` int64 indices into ``ref`` of each point of ``x (N, 3)``'s ``k`` nearest points."""
        idx, _ = self._nns.knn_search(self._core.Tensor(np.ascontiguousarray(x, np.float64)), int(k))
        return idx.numpy().astype(np.int64, copy=False).reshape(len(x), int(k))


def local_covariances(x: np.ndarray, tree: Neighbours, k: int) -> np.ndarray:
    """Each point's ``k``-nearest-neighbour covariance (itself included, normalised by ``k``) from the k-d tree
    ``tree`` of ``x``; fewer than ``k`` points repeat the nearest (:func:`bench.geometry.knn`). ``(N, 3, 3)``."""
    kk = min(k, len(x))
    j = tree.query(x, kk)
    if kk < k:
        j = np.concatenate([j, np.repeat(j[:, :1], k - kk, 1)], 1)
    nb = x[j]  # (N, k, 3)
    d = nb - nb.mean(1, keepdims=True)
    return np.matmul(d.transpose(0, 2, 1), d) / k


def normals_from_covariances(C: np.ndarray) -> np.ndarray:
    """:func:`bench.geometry.normals`' rule: the smallest eigenvector, ``+z`` where the largest eigenvalue is
    ``<= 1e-12``, the sign making the largest-magnitude component positive. ``(N, 3, 3)`` -> ``(N, 3)``."""
    evals, evecs = np.linalg.eigh(C)
    n = evecs[:, :, 0].copy()
    n[evals[:, 2] <= 1e-12] = (0.0, 0.0, 1.0)
    big = np.abs(n).argmax(-1)
    sign = np.sign(n[np.arange(len(n)), big])
    sign[sign == 0] = 1.0
    return n * sign[:, None]


def regularized_covariances(C: np.ndarray, epsilon: float) -> np.ndarray:
    """:func:`bench.geometry.regularized_covariances`: ``V diag(eps, 1, 1) V^T`` of each covariance."""
    _, V = np.linalg.eigh(C)
    vals = np.array([epsilon, 1.0, 1.0])
    return np.matmul(V * vals, V.transpose(0, 2, 1))


def p2l_condition(x: np.ndarray, n: np.ndarray) -> float:
    """:func:`bench.icp.stability.p2l_condition` of one cloud ``x`` with its normals ``n``."""
    p = x - x.mean(0)
    radius = max(float(np.sqrt(np.square(p).sum(-1).mean())), 1e-12)
    p = p / radius
    J = np.concatenate([np.cross(p, n), n], -1)
    ev = np.linalg.eigvalsh(J.T @ J / len(x))
    return float(ev[-1] / max(ev[0], 1e-300)) if ev[0] > 1e-15 * max(ev[-1], 1e-300) else float("inf")


def _transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def procrustes(s: np.ndarray, t: np.ndarray, w: np.ndarray, eps: float = 1e-12) -> tuple[np.ndarray, bool]:
    """:func:`bench.geometry.procrustes` of one pair: the rigid ``T`` minimising ``sum w |R s + t - t'|^2``."""
    w = np.clip(w, 0.0, None)
    wsum = float(w.sum())
    has_weight = wsum > eps
    wn = w / max(wsum, eps)
    mu_s, mu_t = wn @ s, wn @ t
    H = np.nan_to_num(((s - mu_s) * wn[:, None]).T @ (t - mu_t))
    U, S, Vh = np.linalg.svd(H)
    V = Vh.T
    d = np.sign(np.linalg.det(V @ U.T)) or 1.0
    R = V @ (np.array([1.0, 1.0, d])[:, None] * U.T)
    ok = has_weight and S[1] > DEGENERATE_RATIO * max(S[0], eps) and S[0] > eps
    if not has_weight:
        return np.eye(4), False
    return _transform(R, mu_t - R @ mu_s), bool(ok)


def euler_to_transform(x: np.ndarray) -> np.ndarray:
    """:func:`bench.icp.steps.euler_to_transform` (Open3D's ``TransformVector6dToMatrix4d``)."""
    a, b, g = x[:3]
    ca, sa, cb, sb, cg, sg = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(g), np.sin(g)
    R = np.array([[cg * cb, cg * sb * sa - sg * ca, cg * sb * ca + sg * sa],
                  [sg * cb, sg * sb * sa + cg * ca, sg * sb * ca - cg * sa],
                  [-sb, cb * sa, cb * ca]])
    return _transform(R, x[3:])


def solve_normal_equations(JTJ: np.ndarray, JTr: np.ndarray) -> tuple[np.ndarray, bool]:
    """:func:`bench.icp.steps.solve_normal_equations`: ``x = -JTJ^-1 JTr`` by Cholesky, then the Euler update;
    the identity and False where ``JTJ`` is not positive definite or its pivots are under ``SOLVE_RATIO``."""
    if not np.isfinite(JTJ).all():
        return np.eye(4), False
    try:
        L = np.linalg.cholesky(JTJ)
    except np.linalg.LinAlgError:
        return np.eye(4), False
    piv = np.square(np.diag(L))
    top = float(piv.max())
    if not (np.isfinite(piv).all() and top > 0 and float(piv.min()) > SOLVE_RATIO * top):
        return np.eye(4), False
    x = -np.linalg.solve(L.T, np.linalg.solve(L, JTr))
    return euler_to_transform(x), True


def p2l_transform(q, r, n_r, w) -> tuple[np.ndarray, bool]:
    """:func:`bench.icp.steps.p2l_transform` (Open3D's linearised point-to-plane) of one pair."""
    res = np.einsum("ki,ki->k", q - r, n_r)
    J = np.concatenate([np.cross(q, n_r), n_r], -1)  # (K, 6)
    Jw = J * w[:, None]
    return solve_normal_equations(Jw.T @ J, Jw.T @ res)


def inv3_sym(A: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """:func:`bench.icp.steps.inv3_sym`: inverses of symmetric ``(K, 3, 3)`` by cofactors, times ``w``."""
    a, b, c, d, e, f = A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 1, 1], A[:, 1, 2], A[:, 2, 2]
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    c11 = a * f - c * c
    c12 = b * c - a * e
    c22 = a * d - b * b
    det = a * c00 + b * c01 + c * c02
    with np.errstate(divide="ignore", invalid="ignore"):
        s = 1.0 / det if w is None else w / det
        inv = np.stack([c00, c01, c02, c01, c11, c12, c02, c12, c22], -1) * s[:, None]
    return inv.reshape(-1, 3, 3)


def _mahalanobis(C: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.nan_to_num(inv3_sym(C, w), nan=0.0, posinf=0.0, neginf=0.0)


def gicp_transform(q, r, C_q, C_r, w) -> tuple[np.ndarray, bool]:
    """:func:`bench.icp.steps.gicp_transform` (Open3D's GICP Gauss-Newton step) of one pair: residual ``q - r``
    weighted by ``(C_q + C_r)^-1``, Jacobian ``[-[q]_x, I]``."""
    K = len(q)
    M = _mahalanobis(C_q + C_r, w)  # (K, 3, 3)
    Md = np.einsum("kij,kj->ki", M, q - r)
    MJ = np.empty((K, 3, 6))
    MJ[:, :, :3] = np.cross(q[:, None, :], M)  # rows q x M_j: -M [q]_x
    MJ[:, :, 3:] = M
    J = np.zeros((K, 3, 6))
    x, y, z = q[:, 0], q[:, 1], q[:, 2]
    # -[q]_x
    J[:, 0, 1], J[:, 0, 2] = z, -y
    J[:, 1, 0], J[:, 1, 2] = -z, x
    J[:, 2, 0], J[:, 2, 1] = y, -x
    J[:, 0, 3] = J[:, 1, 4] = J[:, 2, 5] = 1.0
    Jf = J.reshape(3 * K, 6)
    return solve_normal_equations(Jf.T @ MJ.reshape(3 * K, 6), Jf.T @ Md.reshape(3 * K))


def register_scan(src: np.ndarray, tgt: np.ndarray, cfg: TeacherConfig) -> tuple[np.ndarray, bool, int]:
    """One prepared scan pair (every point real, ``(N, 3)`` and ``(M, 3)`` float64): ``T_tgt_src`` (4x4), whether
    no step was degenerate, and the iterations run, as :func:`bench.icp.run_icp` gives them for this pair under
    ``cfg`` (whose direction must be ``src_to_tgt``). Raises :class:`InputError` for a cloud a teacher cannot
    take (as ``run_icp``)."""
    if cfg.direction != "src_to_tgt":
        raise ValueError("register_scan runs the scan path's direction, src_to_tgt, only")
    src = np.ascontiguousarray(src, dtype=np.float64)
    tgt = np.ascontiguousarray(tgt, dtype=np.float64)
    check_cloud(src, "pair 0: src")
    check_cloud(tgt, "pair 0: tgt")
    alg, k = cfg.algorithm, int(cfg.k_normals)
    tree = Neighbours(tgt)
    n_tgt = C_src0 = C_tgt = None
    if alg == "p2l_icp":
        n_tgt = normals_from_covariances(local_covariances(tgt, tree, k))
        if cfg.p2l_stability is not None and p2l_condition(tgt, n_tgt) > float(cfg.p2l_stability):
            alg = "p2p_icp"  # run_icp's fallback: an unstable reference cloud runs as point-to-point
    elif alg == "g_icp":
        C_src0 = regularized_covariances(local_covariances(src, Neighbours(src), k), cfg.gicp_epsilon)
        C_tgt = regularized_covariances(local_covariances(tgt, tree, k), cfg.gicp_epsilon)
    cut = cfg.max_correspondence_distance
    tol, rel = float(cfg.tolerance), cfg.relative_tolerance
    T_acc = np.eye(4)
    src_h, C_src_h = src, C_src0
    error, degenerate, iterations = float("inf"), False, 0
    for it in range(int(cfg.max_iterations)):
        idx = tree.query(src_h, 1)[:, 0]
        r = tgt[idx]
        # the cut-off on the distance from the coordinates (as the torch run's, to rounding)
        w = np.ones(len(src_h)) if cut is None else (np.sqrt(np.square(src_h - r).sum(-1)) <= cut).astype(np.float64)
        if alg == "p2p_icp":
            T_step, ok = procrustes(src_h, r, w)
        elif alg == "p2l_icp":
            n_r = n_tgt[idx]
            T_step, ok = p2l_transform(src_h, r, n_r, w)
        else:
            C_t = C_tgt[idx]
            T_step, ok = gicp_transform(src_h, r, C_src_h, C_t, w)
        src_new = src_h @ T_step[:3, :3].T + T_step[:3, 3]
        T_new = T_step @ T_acc
        diff = src_new - r
        if alg == "p2p_icp":
            err = float(w @ np.einsum("ki,ki->k", diff, diff))
        elif alg == "p2l_icp":
            err = float(w @ np.square(np.einsum("ki,ki->k", diff, n_r)))
        else:  # the source's covariances at the new pose (also the next iteration's)
            R = T_new[:3, :3]
            C_src_h = np.matmul(np.matmul(R, C_src0), R.T)
            err = float(w @ np.einsum("ki,ki->k", diff, np.einsum("kij,kj->ki", _mahalanobis(C_src_h + C_t), diff)))
        err = float(np.nan_to_num(err, nan=np.inf))
        degenerate |= not ok
        stop = err <= tol or it + 1 >= int(cfg.max_iterations)
        if rel is not None:
            stop = stop or abs(error - err) <= float(rel) * abs(err)
        iterations += 1
        error, src_h, T_acc = err, src_new, T_new
        if stop:
            break
    return T_acc, not degenerate, iterations
