"""The compiled P2P / point-to-plane / GICP teacher (``bench._kernels.run_p2p``, taken on CPU for hints
P2/P12) records the same trajectory as the batched torch teacher (its reference, run here with numba
off: the code, covariances included, that recorded GICP's hints before it was compiled): both
directions, padded clouds, early stops, a distance cut-off, float32 input, ground truth."""
from __future__ import annotations

import pytest
import torch

from bench import _kernels
from bench.api import PairBatch
from bench.geometry import apply_transform, make_transform, random_rotation
from bench.icp import TeacherConfig, run_icp
from bench.icp.compiled import _compiled_ok

pytestmark = pytest.mark.skipif(not _kernels.available(), reason="numba absent")

FIELDS = ("src_h", "corr", "dist", "error", "iter", "phase", "stop", "lengths", "T_h", "degenerate_h",
          "src_final", "T_final", "corr_final", "iterations", "degenerate", "src_final_gt", "corr_final_gt")


def torch_run(batch, cfg):
    old = _kernels._nb
    _kernels._nb = False
    try:
        assert not _compiled_ok(batch, cfg)
        return run_icp(batch, cfg)
    finally:
        _kernels._nb = old


def assert_same(a, b, atol, pairs=None, rtol=0.0):
    """Every field equal (indices exactly, floats to ``atol`` + ``rtol`` |reference|) on ``pairs`` (default all)."""
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        if pairs is not None:
            x, y = x[pairs], y[pairs]
        assert x.shape == y.shape and x.dtype == y.dtype, (f, x.shape, y.shape, x.dtype, y.dtype)
        if x.is_floating_point():
            assert torch.equal(torch.isinf(x), torch.isinf(y)), f
            fin = torch.isfinite(y)
            assert torch.allclose(x[fin], y[fin], rtol=rtol, atol=atol), (f, (x[fin] - y[fin]).abs().max())
        else:
            assert torch.equal(x, y), f


def make(B=16, N=40, M=37, seed=0, noise=0.1, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    src = torch.rand(B, N, 3, generator=g, dtype=torch.float64) * 80 - 40
    T = make_transform(random_rotation(B, 25, generator=g, dtype=torch.float64),
                       torch.randn(B, 3, generator=g, dtype=torch.float64))
    tgt = apply_transform(T, src)[:, :M] + noise * torch.randn(B, M, 3, generator=g, dtype=torch.float64)
    tgt[::3] = apply_transform(T[::3], src[::3])[:, :M]  # noise-free pairs stop early on the tolerance
    return PairBatch(src=src.to(dtype), tgt=tgt.to(dtype), T_gt=T.to(dtype))


#: GICP's error sums Mahalanobis distances under covariances as thin as ``gicp_epsilon``
#: (values up to ~1e5): compared relatively too
RTOL = {"p2p_icp": 0.0, "p2l_icp": 0.0, "g_icp": 1e-10}


@pytest.mark.parametrize("alg", ["p2p_icp", "p2l_icp", "g_icp"])
@pytest.mark.parametrize("hints", ["P12", "P2"])
@pytest.mark.parametrize("direction", ["tgt_to_src", "src_to_tgt"])
def test_compiled_equals_torch_teacher(direction, hints, alg):
    batch = make(M=40)
    cfg = TeacherConfig(alg, 12, direction=direction, hints=hints)
    assert _compiled_ok(batch, cfg)
    a, b = run_icp(batch, cfg), torch_run(batch, cfg)
    assert b.iterations.min() < 12  # both stop rules occur
    assert_same(a, b, 1e-9, rtol=RTOL[alg])


@pytest.mark.parametrize("alg", ["p2p_icp", "p2l_icp", "g_icp"])
def test_compiled_masks_cutoff_and_float32(alg):
    batch = make(seed=1)
    g = torch.Generator().manual_seed(5)
    sm = torch.rand(16, 40, generator=g) < 0.85
    tm = torch.rand(16, 37, generator=g) < 0.85
    sm[:, :5] = True
    tm[:, :5] = True
    padded = batch.replace(src=batch.src.masked_fill(~sm[..., None], 0.0), src_mask=sm, tgt_mask=tm)
    for direction in ("tgt_to_src", "src_to_tgt"):
        cfg = TeacherConfig(alg, 10, direction=direction, max_correspondence_distance=8.0)
        a, b = run_icp(padded, cfg), torch_run(padded, cfg)
        # a rank-deficient step leaves the rotation undetermined (SVD and Horn's quaternion
        # may pick different ones): compare the pairs that never had one, flags everywhere
        assert torch.equal(a.degenerate_h[:, :2], b.degenerate_h[:, :2])
        fine = ~b.degenerate
        assert fine.sum() >= 8
        assert_same(a, b, 1e-9, fine, rtol=RTOL[alg])
    b32 = make(seed=2, dtype=torch.float32)
    cfg = TeacherConfig(alg, 10)
    a, b = run_icp(b32, cfg), torch_run(b32, cfg)
    assert a.src_h.dtype == torch.float32
    assert_same(a, b, 1e-4, rtol=1e-6 if alg == "g_icp" else 0.0)


@pytest.mark.parametrize("alg", ["p2p_icp", "p2l_icp", "g_icp"])
def test_relative_tolerance_runs_the_torch_teacher(alg):
    """The compiled loop has no relative stopping rule: a config with one is not taken there
    (it used to be, and the rule was silently ignored)."""
    batch = make(seed=3, M=40)
    cfg = TeacherConfig(alg, 30, tolerance=-1.0, relative_tolerance=1e-3)
    assert not _compiled_ok(batch, cfg)
    tr = run_icp(batch, cfg)
    assert (tr.iterations < 30).any()  # the rule stops some pairs early


def test_compiled_p2p_degenerate_step_is_flagged_and_finite():
    # a target far from a tight source: every target point takes the same source point
    g = torch.Generator().manual_seed(3)
    src = torch.rand(2, 30, 3, generator=g, dtype=torch.float64)
    tgt = torch.rand(2, 30, 3, generator=g, dtype=torch.float64) * 5 + 1e4
    tr = run_icp(PairBatch(src=src, tgt=tgt), TeacherConfig("p2p_icp", 3))
    assert tr.degenerate_h[:, 1].all() and tr.degenerate.all()
    assert torch.isfinite(tr.T_final).all()
    R = tr.T_final[:, :3, :3]
    assert torch.allclose(R @ R.mT, torch.eye(3, dtype=torch.float64).expand(2, 3, 3), atol=1e-9)
    assert torch.allclose(torch.det(R), torch.ones(2, dtype=torch.float64))


def test_batch_problems_fast_path_gives_the_torch_messages():
    from bench.icp.checks import batch_problems

    g = torch.Generator().manual_seed(7)
    src = torch.rand(9, 12, 3, generator=g, dtype=torch.float64) * 10
    tgt = src.clone()
    src[1, 3, 0] = float("nan")
    tgt[2] = torch.linspace(0, 1, 12, dtype=torch.float64)[:, None] * torch.tensor([1.0, 2.0, 3.0])  # a line
    tgt[3] = 5.0  # identical points
    d = torch.linspace(0, 1, 12, dtype=torch.float64)[:, None] * torch.tensor([1.0, 2.0, 3.0])
    src[4] = d + 1e-7 * torch.randn(12, 3, generator=g, dtype=torch.float64)  # nearly a line: fine
    src[5] = d + 1e-11 * torch.randn(12, 3, generator=g, dtype=torch.float64)  # a line to 1e-11: flagged
    src[6, :, 2] = 0.0  # flat: fine
    tgt[7, 5] = float("inf")
    sm = torch.ones(9, 12, dtype=torch.bool)
    sm[8, 2:] = False  # two real points
    src[8, 2:] = float("nan")  # padding may hold anything
    batch = PairBatch(src=src, tgt=tgt, src_mask=sm)
    fast = batch_problems(batch)
    old = _kernels._nb
    _kernels._nb = False
    try:
        slow = batch_problems(batch)
    finally:
        _kernels._nb = old
    assert fast == slow
    assert {b for b, _ in fast} == {1, 2, 3, 5, 7, 8}
