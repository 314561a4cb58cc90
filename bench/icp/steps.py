"""Phase-2 kernels of the three teachers: one transform estimate per ICP iteration.

Pure, batched torch functions (float64 recommended), device of the inputs.

Every kernel sees the correspondences of one ICP iteration as aligned pairs:
``q (B, K, 3)`` the *query* points (the side the nearest-neighbour search ran
from) and ``r (B, K, 3)`` their matched *reference* points, with weights
``w (B, K)`` (0 for padding or a distance cut-off). The linearised solvers
(point-to-plane and GICP) move the query side, exactly as Open3D's legacy
estimators move their source; the caller turns that into the source's transform
(``U`` itself for ``src_to_tgt``, ``U^-1`` for the paper's ``tgt_to_src``, where the
query side is the target). Both costs are invariant under moving either side, so
the two views are the same problem (see ``bench.icp.teacher``).
"""
from __future__ import annotations

import torch

from ..geometry import dot3, make_transform, procrustes

Tensor = torch.Tensor

#: 6x6 normal equations whose smallest/largest Cholesky pivot ratio is under this are degenerate
SOLVE_RATIO = 1e-12


def skew(v: Tensor) -> Tensor:
    """``(…, 3)`` -> ``(…, 3, 3)`` with ``skew(a) @ b == a x b``."""
    x, y, z = v.unbind(-1)
    o = torch.zeros_like(x)
    return torch.stack([o, -z, y, z, o, -x, -y, x, o], -1).reshape(*v.shape, 3)


def euler_to_transform(x: Tensor) -> Tensor:
    """Open3D's ``TransformVector6dToMatrix4d``: ``x (B, 6) = (alpha, beta, gamma, tx, ty, tz)``
    -> ``(B, 4, 4)`` with ``R = Rz(gamma) Ry(beta) Rx(alpha)``."""
    a, b, g = x[:, 0], x[:, 1], x[:, 2]
    ca, sa, cb, sb, cg, sg = a.cos(), a.sin(), b.cos(), b.sin(), g.cos(), g.sin()
    R = torch.stack(
        [
            cg * cb, cg * sb * sa - sg * ca, cg * sb * ca + sg * sa,
            sg * cb, sg * sb * sa + cg * ca, sg * sb * ca - cg * sa,
            -sb, cb * sa, cb * ca,
        ],
        -1,
    ).reshape(-1, 3, 3)
    return make_transform(R, x[:, 3:])


def inv3_sym(A: Tensor, w: Tensor | None = None) -> Tensor:
    """Inverse of symmetric 3x3 matrices ``(…, 3, 3)`` by cofactors (fast for many tiny
    matrices), times the optional weights ``w (…)`` (fused: one pass instead of two).
    Singular inputs give inf/NaN: callers pass positive-definite sums."""
    a, b, c, _, d, e, _, _, f = A.reshape(*A.shape[:-2], 9).unbind(-1)
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    c11 = a * f - c * c
    c12 = b * c - a * e
    c22 = a * d - b * b
    det = a * c00 + b * c01 + c * c02
    s = det.reciprocal() if w is None else w / det
    inv = torch.stack([c00, c01, c02, c01, c11, c12, c02, c12, c22], -1)
    return (inv * s[..., None]).reshape(A.shape)


def solve_normal_equations(JTJ: Tensor, JTr: Tensor) -> tuple[Tensor, Tensor]:
    """Open3D's ``SolveJacobianSystemAndObtainExtrinsicMatrix``: ``x = -JTJ^-1 JTr`` then
    the Euler update. ``JTJ (B, 6, 6)``, ``JTr (B, 6)`` -> ``U (B, 4, 4)``, ``ok (B,)``.

    Solved by Cholesky (Open3D: LDLT; the same solution up to rounding). Guard: where
    ``JTJ`` is not positive definite or its smallest Cholesky pivot is under
    ``SOLVE_RATIO`` of its largest (rank-deficient: degenerate correspondences, flat or
    collinear sets under point-to-plane) ``U`` is the identity and ``ok`` is False, as
    Open3D returns the identity when its solve fails; never NaN."""
    B = JTJ.shape[0]
    L, info = torch.linalg.cholesky_ex(JTJ)
    piv = torch.diagonal(L, dim1=-2, dim2=-1).square()  # the LDL^T pivots
    top = piv.amax(-1)
    ok = (info == 0) & (piv.amin(-1) > SOLVE_RATIO * top) & (top > 0) & torch.isfinite(piv).all(-1)
    eye6 = torch.eye(6, dtype=JTJ.dtype, device=JTJ.device).expand(B, 6, 6)
    L = torch.where(ok[:, None, None], L, eye6)
    x = -torch.cholesky_solve(torch.where(ok[:, None], JTr, torch.zeros_like(JTr))[..., None], L)[..., 0]
    U = euler_to_transform(x)
    eye4 = torch.eye(4, dtype=JTJ.dtype, device=JTJ.device).expand(B, 4, 4)
    return torch.where(ok[:, None, None], U, eye4), ok


# ----------------------------------------------------------------------------- the three estimators


def p2p_transform(q: Tensor, r: Tensor, w: Tensor) -> tuple[Tensor, Tensor]:
    """Point-to-point: the rigid ``U (B, 4, 4)`` minimising ``sum w |U q - r|^2`` by SVD
    (``bench.geometry.procrustes``, reflection-fixed, guarded). Returns ``U, ok``."""
    return procrustes(q, r, w)


def p2l_transform(q: Tensor, r: Tensor, n_r: Tensor, w: Tensor) -> tuple[Tensor, Tensor]:
    """Point-to-plane, linearised (Open3D ``TransformationEstimationPointToPlane``):
    residual ``n_r . (U q - r)`` with the reference normals ``n_r (B, K, 3)``,
    Jacobian ``[q x n_r, n_r]``, one Gauss-Newton solve. Returns ``U, ok``."""
    res = dot3(q - r, n_r)  # (B, K)
    J = torch.cat([torch.linalg.cross(q, n_r), n_r], -1)  # (B, K, 6)
    Jw = J * w[..., None]
    JTJ = Jw.transpose(1, 2) @ J
    JTr = (Jw * res[..., None]).sum(1)
    return solve_normal_equations(JTJ, JTr)


def gicp_jacobian(q: Tensor) -> Tensor:
    """The GICP Jacobians ``J_k = [-[q_k]_x, I]`` of query points ``q (B, K, 3)``, stacked
    as ``(B, 3K, 6)`` (hoisted out of the iterations where the query side is fixed)."""
    B, K = q.shape[:2]
    eye = torch.eye(3, dtype=q.dtype, device=q.device).expand(B, K, 3, 3)
    return torch.cat([-skew(q), eye], -1).reshape(B, 3 * K, 6)


def gicp_transform(q: Tensor, r: Tensor, C_q: Tensor, C_r: Tensor, w: Tensor,
                   J: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """Generalised ICP, one Gauss-Newton step on SE(3) (Open3D
    ``TransformationEstimationForGeneralizedICP``): residual ``U q - r`` weighted by
    ``M = (C_q + C_r)^-1``, Jacobian ``J = [-[q]_x, I]``. ``C_q``/``C_r`` are ``(B, K, 3, 3)``
    (the query covariances already moved with the query); ``J`` optionally
    :func:`gicp_jacobian` ``(q)``, precomputed. Returns ``U, ok``.

    Open3D whitens with ``W = M^(1/2)``; ``J^T W^T W J = J^T M J`` so we use ``M`` directly.
    ``M J = [-M [q]_x, M]`` with ``-M [q]_x = ([q]_x M)^T``, whose rows are ``q x M_j``
    (``M`` is symmetric); the sums over correspondences are then two batched matmuls."""
    B, K = q.shape[:2]
    M = torch.nan_to_num(inv3_sym(C_q + C_r, w), nan=0.0, posinf=0.0, neginf=0.0)  # (B, K, 3, 3)
    d = q - r
    Md = dot3(M, d[..., None, :])  # (B, K, 3)
    if J is None:
        J = gicp_jacobian(q)
    MJ = torch.empty(B, K, 3, 6, dtype=M.dtype, device=M.device)
    torch.linalg.cross(q[..., None, :].expand_as(M), M, dim=-1, out=MJ[..., :3])  # rows q x M_j: (-M [q]_x)
    MJ[..., 3:] = M
    Jt = J.transpose(1, 2)
    JTJ = Jt @ MJ.reshape(B, 3 * K, 6)  # (B, 6, 6)
    JTr = (Jt @ Md.reshape(B, 3 * K, 1))[..., 0]  # (B, 6): sum_k J_k^T M_k d_k
    return solve_normal_equations(JTJ, JTr)


def rotate_covariances(R: Tensor, C: Tensor) -> Tensor:
    """``R C_k R^T`` for every ``k``: ``R (B, 3, 3)``, ``C (B, K, 3, 3)`` symmetric ->
    ``(B, K, 3, 3)``, as two batched matmuls over all ``K`` at once: ``Y_k = C_k R^T``
    (stacked rows), then ``Y_k^T R^T = R C_k R^T`` (one block transpose)."""
    B, K = C.shape[:2]
    Rt = R.transpose(1, 2)
    Y = C.reshape(B, 3 * K, 3) @ Rt  # [C_1 R^T; ...; C_K R^T] = [(R C_1)^T; ...]
    return (Y.reshape(B, K, 3, 3).transpose(-1, -2).reshape(B, 3 * K, 3) @ Rt).reshape(B, K, 3, 3)


# ----------------------------------------------------------------------------- errors (the paper's e^(t))


def p2p_error(src_i: Tensor, tgt_j: Tensor, w: Tensor) -> Tensor:
    """Sum of squared distances over correspondences: ``(B, K, 3)`` x2, ``(B, K)`` -> ``(B,)``."""
    d = src_i - tgt_j
    return (w * dot3(d, d)).sum(-1)


def p2l_error(src_i: Tensor, tgt_j: Tensor, n_ref: Tensor, w: Tensor) -> Tensor:
    """Sum of squared point-to-plane distances with the reference normals ``n_ref``."""
    return (w * dot3(src_i - tgt_j, n_ref).square()).sum(-1)


def gicp_error(src_i: Tensor, tgt_j: Tensor, C_i: Tensor, C_j: Tensor, w: Tensor) -> Tensor:
    """Sum of Mahalanobis distances ``d^T (C_j + R C_i R^T)^-1 d`` (``C_i`` already moved)."""
    d = src_i - tgt_j
    M = torch.nan_to_num(inv3_sym(C_i + C_j), nan=0.0, posinf=0.0, neginf=0.0)
    return (w * dot3(d, dot3(M, d[..., None, :]))).sum(-1)
