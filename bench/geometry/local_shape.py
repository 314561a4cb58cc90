"""Local shape from each point's k nearest neighbours: covariances, normals and the
Generalised-ICP (plane-patch) covariances. ``x (B, N, 3)``.
"""
from __future__ import annotations

import torch

from .neighbours import gather_points, knn, use_kdtree

Tensor = torch.Tensor


def local_covariances(x: Tensor, k: int = 20, mask: Tensor | None = None) -> Tensor:
    """Covariance of each point's ``k`` nearest neighbours (itself included),
    normalised by the neighbour count as Open3D does: ``(B, N, 3)`` -> ``(B, N, 3, 3)``."""
    if (x.device.type == "cpu" and x.dtype == torch.float64 and x.shape[1] > 0 and not use_kdtree(x, x)
            and not (torch.is_grad_enabled() and x.requires_grad)):
        from .. import _kernels

        if _kernels.available():  # the same neighbours and sums, compiled (no N x N matrix)
            m = None if mask is None else mask.to(torch.bool).contiguous().numpy()
            return torch.from_numpy(_kernels.local_covariances_f64(x.detach().contiguous().numpy(), k, m))
    _, idx = knn(x, k, mask=mask)
    nb = gather_points(x, idx)  # (B, N, k, 3)
    mu = nb.mean(-2, keepdim=True)
    d = nb - mu
    return d.transpose(-1, -2) @ d / nb.shape[-2]


def normals(x: Tensor, k: int = 20, mask: Tensor | None = None) -> Tensor:
    """Unit normals ``(B, N, 3)`` as the eigenvector of the smallest eigenvalue of the
    k-NN covariance. Sign: oriented towards the origin-facing side is not defined;
    we flip each normal so that its largest-magnitude component is positive, which
    makes the result deterministic (point-to-plane costs are sign-free).

    Fallback: where the neighbourhood is degenerate (all neighbours identical,
    covariance ~0) the normal is ``(0, 0, 1)``."""
    C = local_covariances(x, k, mask)
    if C.device.type == "cpu" and C.dtype == torch.float64 and not (torch.is_grad_enabled() and C.requires_grad):
        from .. import _kernels

        if _kernels.available():  # the same rule with a compiled closed-form 3x3 eigensolver instead of LAPACK
            flat = C.detach().reshape(-1, 3, 3).contiguous().numpy()
            return torch.from_numpy(_kernels.normals_from_cov_f64(flat)).reshape(*C.shape[:-2], 3)
    evals, evecs = torch.linalg.eigh(C.double())
    n = evecs[..., :, 0].to(x.dtype)  # smallest eigenvalue's eigenvector
    degenerate = evals[..., 2] <= 1e-12 * evals[..., 2].new_ones(()).clamp_min(1.0)
    up = torch.zeros_like(n)
    up[..., 2] = 1.0
    n = torch.where(degenerate[..., None], up, n)
    big = n.abs().argmax(-1, keepdim=True)
    sign = torch.sign(torch.gather(n, -1, big))
    sign = torch.where(sign == 0, torch.ones_like(sign), sign)
    return n * sign


def regularized_covariances(
    x: Tensor, k: int = 20, mask: Tensor | None = None, epsilon: float = 1e-3
) -> Tensor:
    """Generalised-ICP covariances (Segal et al.; Open3D): the k-NN covariance with
    its eigenvalues replaced by ``(1, 1, epsilon)`` so every point is modelled as a
    small plane patch. ``(B, N, 3)`` -> ``(B, N, 3, 3)``.

    Fallback: a degenerate neighbourhood (zero covariance) keeps the eigenvectors of
    the zero matrix (the axes), i.e. a plane patch in the x-y plane; flat and
    collinear neighbourhoods are well defined by construction of the regulariser."""
    C = local_covariances(x, k, mask)
    evals, evecs = torch.linalg.eigh(C.double())
    vals = torch.tensor([epsilon, 1.0, 1.0], dtype=torch.float64, device=x.device)
    out = evecs @ torch.diag_embed(vals.expand_as(evals)) @ evecs.transpose(-1, -2)
    return out.to(x.dtype)


#: the compiled GICP covariances take LAPACK's eigenvectors where the two smallest eigenvalues
#: of a covariance are within this fraction of its largest (the closed-form eigenvector is
#: exact to ~1e-16 / gap there, but a repeated eigenvalue's is an arbitrary choice)
GICP_EIGEN_GAP = 1e-6


def regularized_covariances_closed_form(
    x: Tensor, k: int = 20, mask: Tensor | None = None, epsilon: float = 1e-3
) -> Tensor:
    """:func:`regularized_covariances` to rounding (~1e-12 on random clouds), for CPU float64
    ``x`` with numba: ``V diag(eps, 1, 1) V^T = I - (1 - eps) n n^T`` with ``n`` the smallest
    eigenvector from the compiled closed-form 3x3 solver of :func:`normals` instead of LAPACK's
    ``eigh`` (3x faster in all). Where the smallest eigenvalue is (nearly) repeated (within
    :data:`GICP_EIGEN_GAP`; lines, identical points), ``n`` is an arbitrary choice: there the
    ``eigh`` result is taken, so the fallbacks are :func:`regularized_covariances`'s. The
    compiled teacher's (``bench.icp.compiled``); :func:`regularized_covariances` itself is
    unchanged (it records the torch teacher's pinned trajectories, tests/test_probe_specs.py)."""
    from .. import _kernels

    C = local_covariances(x, k, mask)
    flat = C.detach().reshape(-1, 3, 3).contiguous().numpy()
    out, amb = _kernels.gicp_covariances_f64(flat, epsilon, GICP_EIGEN_GAP)
    out = torch.from_numpy(out)
    if amb.any():
        sel = torch.from_numpy(amb)
        evals, evecs = torch.linalg.eigh(C.reshape(-1, 3, 3)[sel])
        vals = torch.tensor([epsilon, 1.0, 1.0], dtype=torch.float64)
        out[sel] = evecs @ torch.diag_embed(vals.expand_as(evals)) @ evecs.transpose(-1, -2)
    return out.reshape(C.shape)
