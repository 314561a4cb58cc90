"""The compiled (numba) nearest neighbour behind ``bench.geometry.nearest_neighbor`` on CPU
float64 gives the torch path's answer: same indices (ties to the lowest index), distances
to rounding, masks honoured, fully masked references give inf."""
from __future__ import annotations

import pytest
import torch

from bench import _kernels
from bench.geometry import nearest_neighbor

pytestmark = pytest.mark.skipif(not _kernels.available(), reason="numba absent")


def torch_path(q, r, m=None):
    old = _kernels._nb
    _kernels._nb = False
    try:
        return nearest_neighbor(q, r, ref_mask=m)
    finally:
        _kernels._nb = old


def test_compiled_nn_equals_torch_path():
    g = torch.Generator().manual_seed(0)
    q = torch.rand(7, 50, 3, generator=g, dtype=torch.float64) * 80 - 40
    r = torch.rand(7, 33, 3, generator=g, dtype=torch.float64) * 80 - 40
    m = torch.rand(7, 33, generator=g) < 0.7
    m[:, 0] = True
    m[3] = False  # a pair with no real reference point
    for mask in (None, m):
        d, i = nearest_neighbor(q, r, ref_mask=mask)
        d0, i0 = torch_path(q, r, mask)
        assert d.dtype == torch.float64 and i.dtype == torch.long
        real = torch.isfinite(d0)
        assert torch.equal(i[real], i0[real])
        assert torch.equal(torch.isinf(d), ~real)
        assert torch.allclose(d[real], d0[real], rtol=1e-12, atol=1e-9)
        if mask is not None:
            assert mask.gather(1, i)[mask.any(1)].all()


def test_compiled_nn_ties_go_to_lowest_index():
    r = torch.tensor([[[1.0, 0, 0], [-1.0, 0, 0], [1.0, 0, 0], [0, 5.0, 0]]], dtype=torch.float64)
    q = torch.tensor([[[0.0, 0, 0], [1.0, 0, 0], [0, 4.0, 0]]], dtype=torch.float64)
    d, i = nearest_neighbor(q, r)
    assert i.tolist() == [[0, 0, 3]]
    assert torch.allclose(d, torch.tensor([[1.0, 0.0, 1.0]], dtype=torch.float64))


def test_compiled_local_covariances_equal_torch_path():
    from bench.geometry import local_covariances

    g = torch.Generator().manual_seed(1)
    x = torch.rand(5, 30, 3, generator=g, dtype=torch.float64) * 80 - 40
    m = torch.rand(5, 30, generator=g) < 0.6
    m[:, :2] = True
    m[4, 2:] = False  # two real points: fewer than k neighbours, the nearest repeated
    for mask in (None, m):
        for k in (3, 10, 40):
            a = local_covariances(x, k, mask)
            old = _kernels._nb
            _kernels._nb = False
            try:
                b = local_covariances(x, k, mask)
            finally:
                _kernels._nb = old
            assert torch.allclose(a, b, rtol=0, atol=1e-9), (k, (a - b).abs().max())


def test_compiled_normals_equal_torch_path_and_keep_the_fallback():
    from bench.geometry import normals

    g = torch.Generator().manual_seed(2)
    x = torch.rand(4, 40, 3, generator=g, dtype=torch.float64) * 80 - 40
    x[3] = 0.0  # all points identical: the +z fallback
    a = normals(x, 10)
    old = _kernels._nb
    _kernels._nb = False
    try:
        b = normals(x, 10)
    finally:
        _kernels._nb = old
    assert torch.allclose(a, b, rtol=0, atol=1e-9)
    assert torch.equal(a[3], torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64).expand(40, 3))


def test_compiled_gicp_covariances_equal_the_eigh_path_and_fall_back_where_ambiguous():
    """The compiled teacher's GICP covariances: the closed form ``I - (1 - eps) n n^T`` equals
    ``regularized_covariances`` (LAPACK's ``V diag(eps, 1, 1) V^T``) to rounding; where the
    smallest eigenvalue is (nearly) repeated (a line, identical points, a grid's symmetric
    corners) the eigenvector is an arbitrary choice, and LAPACK's is taken."""
    from bench.geometry import regularized_covariances
    from bench.geometry.local_shape import regularized_covariances_closed_form

    g = torch.Generator().manual_seed(4)
    x = torch.rand(6, 40, 3, generator=g, dtype=torch.float64) * 80 - 40
    x[1, :, 2] = 0.0  # flat
    x[2] = torch.rand(40, 1, generator=g, dtype=torch.float64) * torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64)
    x[3] = 0.0  # all points identical
    x[4] = x[2] + 1e-9 * torch.randn(40, 3, generator=g, dtype=torch.float64)  # nearly a line
    grid = torch.stack(torch.meshgrid(*(torch.arange(4.0, dtype=torch.float64),) * 3, indexing="ij"), -1)
    x[5] = grid.reshape(64, 3)[:40]
    mask = torch.ones(6, 40, dtype=torch.bool)
    mask[0, 30:] = False
    for m in (None, mask):
        a = regularized_covariances_closed_form(x, 10, m, 1e-3)
        b = regularized_covariances(x, 10, m, 1e-3)
        assert a.shape == b.shape and a.dtype == b.dtype
        assert torch.allclose(a, b, rtol=0, atol=1e-9), (a - b).abs().amax((-1, -2, -3))
        assert torch.equal(a[2:4], b[2:4])  # lines and identical points: all LAPACK's
