"""The closed-form 3x3 eigensolver behind the compiled normals (``_numba_kernels.min_eig3`` /
``nrm``): the smallest eigenvector of LAPACK's to rounding wherever it is well defined, a true
eigenvector (small residual) everywhere, and the documented fallbacks on flat, collinear,
repeated-point and diagonal neighbourhoods."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from bench import _kernels

pytestmark = pytest.mark.skipif(not _kernels.available(), reason="numba absent")


def nrm(C: np.ndarray) -> np.ndarray:
    return _kernels.normals_from_cov_f64(np.ascontiguousarray(C, dtype=np.float64))


def cov(P: np.ndarray) -> np.ndarray:
    d = P - P.mean(0)
    return d.T @ d / len(P)


def test_random_covariances_match_lapack_over_scales():
    rng = np.random.default_rng(0)
    Cs = []
    for s in (1e-4, 1e-2, 1.0, 1e3, 1e5):  # covariances ~1e-10 .. 1e10 (above the 1e-12 fallback)
        for _ in range(200):
            P = rng.normal(size=(20, 3)) * rng.uniform(0.01, 1.0, size=3) * s
            Cs.append(cov(P @ np.linalg.qr(rng.normal(size=(3, 3)))[0]))
    C = np.array(Cs)
    n = nrm(C)
    ev, V = np.linalg.eigh(C)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-14)
    resid = np.linalg.norm(np.einsum("pij,pj->pi", C, n) - ev[:, :1] * n, axis=1)
    assert (resid <= 1e-13 * ev[:, 2]).all(), (resid / ev[:, 2]).max()
    gap = (ev[:, 1] - ev[:, 0]) / ev[:, 2]
    ok = gap > 1e-3  # the eigenvector is well defined: equal to LAPACK's up to sign
    assert ok.mean() > 0.9
    cos = np.abs((n * V[..., 0]).sum(-1))
    assert (1 - cos[ok] <= 1e-12).all(), (1 - cos[ok]).max()
    # the sign rule: largest-magnitude component positive
    assert (np.take_along_axis(n, np.abs(n).argmax(1)[:, None], 1) > 0).all()


def test_flat_collinear_repeated_and_diagonal_neighbourhoods():
    rng = np.random.default_rng(1)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    plane = rng.normal(size=(20, 3)) * 5
    plane[:, 2] = 0.0
    n = nrm(cov(plane @ R.T)[None])[0]  # flat: the plane's normal R e_z
    assert abs(abs(n @ R[:, 2]) - 1) < 1e-12
    line = np.outer(rng.normal(size=20), R[:, 0])  # collinear: any unit vector across the line
    n = nrm(cov(line)[None])[0]
    assert abs(np.linalg.norm(n) - 1) < 1e-12 and abs(n @ R[:, 0]) < 1e-9
    same = np.tile([[3.0, -2.0, 7.0]], (20, 1))  # repeated point: zero covariance, the +z fallback
    tiny = np.diag([1e-13, 5e-13, 2e-13])  # largest eigenvalue <= 1e-12: the fallback too
    assert nrm(np.array([cov(same), tiny])).tolist() == [[0.0, 0.0, 1.0]] * 2
    # diagonal: the axis of the smallest entry, the first on ties (as the Jacobi it replaced)
    D = np.array([np.diag(d) for d in ([2.0, 1.0, 1.0], [1.0, 1.0, 1.0], [3.0, 2.0, 1.0], [0.5, 2.0, 0.5])])
    assert nrm(D).tolist() == [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]
    assert np.isnan(nrm(np.full((1, 3, 3), np.nan))).all()


def test_compiled_normals_still_equal_the_torch_twin_on_flat_clouds():
    from bench.geometry import normals

    g = torch.Generator().manual_seed(3)
    x = torch.rand(3, 50, 3, generator=g, dtype=torch.float64) * 20 - 10
    x[0, :, 2] = 0.0  # a flat cloud
    x[1, :, 2] = 0.001 * x[1, :, 0]  # a tilted, nearly flat one
    a = normals(x, 12)
    old = _kernels._nb
    _kernels._nb = False
    try:
        b = normals(x, 12)
    finally:
        _kernels._nb = old
    assert torch.allclose(a, b, rtol=0, atol=1e-9), (a - b).abs().max()
