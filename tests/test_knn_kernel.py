"""The compiled k-NN covariance kernel (quickselect) keeps the neighbour set of the rule
"the k smallest squared distances, ties to the lower index", also on tie-heavy clouds."""
import numpy as np
import pytest

from bench import _kernels

pytestmark = pytest.mark.skipif(not _kernels.available(), reason="numba missing")


def _reference(x: np.ndarray, k: int, mask: np.ndarray | None) -> np.ndarray:
    B, N = x.shape[:2]
    out = np.zeros((B, N, 3, 3))
    for b in range(B):
        for i in range(N):
            d = ((x[b] - x[b, i]) ** 2).sum(-1)
            if mask is not None:
                d[~mask[b]] = np.inf
            order = np.lexsort((np.arange(N), d))[: min(k, N)]  # by distance, then index
            idx = [j for j in order if np.isfinite(d[j])] or [order[0]]
            idx = idx + [order[0]] * (k - len(idx))
            nb = x[b, idx]
            c = nb - nb.mean(0)
            out[b, i] = c.T @ c / k
    return out


@pytest.mark.parametrize("k", [1, 3, 7, 20, 70])
def test_compiled_covariances_keep_the_lowest_index_ties(k):
    rng = np.random.default_rng(k)
    x = np.round(rng.random((4, 50, 3)) * 3.0)  # integer grid: many equal distances
    x[3] = np.round(x[3] / 2.0) * 2.0
    mask = rng.random((4, 50)) < 0.7
    mask[2, 2:] = False  # two real points: fewer than k, the nearest repeated
    for m in (None, mask):
        got = _kernels.local_covariances_f64(np.ascontiguousarray(x), k, m)
        assert np.allclose(got, _reference(x, k, m), rtol=0, atol=1e-12)


def _nn_both(q, r, rmask, use_mask):
    """``nn_one`` (the float64 scan) and ``nn_one32`` (float32 pre-pass) on one pair."""
    k = _kernels._k()
    Q, R = len(q), len(r)
    scratch = [np.empty(Q) for _ in range(5)]
    i0, d0 = np.empty(Q, np.int64), np.empty(Q)
    i1, d1 = np.empty(Q, np.int64), np.empty(Q)
    k.nn_one(q, r, rmask, use_mask, *scratch, i0, d0, np.empty((5, R)))
    k.nn_one32(q, r, rmask, use_mask, *scratch, i1, d1, np.empty((5, R)),
               np.empty((6, Q), np.float32), np.empty((5, R), np.float32),
               np.zeros(Q, np.int64), np.empty(Q), np.empty(Q), False)
    return (i0, d0), (i1, d1)


@pytest.mark.parametrize("kind", ["uniform", "grid", "copies", "far_grid", "nonfinite"])
def test_float32_prepass_nn_is_bit_identical_to_the_float64_scan(kind):
    """The run kernel's NN (``nn_one32``) must give ``nn_one``'s neighbours (ties to the
    lowest index, on the float64 scores) and distances bit for bit, also where the float32
    scores cannot tell neighbours apart: exact ties on integer grids, query copies of
    reference points nudged by 1e-9, grids far from the origin, masks and NaN/inf."""
    rng = np.random.default_rng(["uniform", "grid", "copies", "far_grid", "nonfinite"].index(kind))
    n_fallback_cases = 0
    for t in range(300):
        Q, R = int(rng.integers(1, 70)), int(rng.integers(1, 70))
        if kind == "uniform":
            q, r = rng.random((Q, 3)) * 80 - 40, rng.random((R, 3)) * 80 - 40
        elif kind == "grid":
            q, r = np.round(rng.random((Q, 3)) * 4), np.round(rng.random((R, 3)) * 4)
        elif kind == "copies":
            r = rng.random((R, 3)) * 10
            q = r[rng.integers(0, R, Q)] + (rng.random((Q, 3)) < 0.5) * 1e-9
        elif kind == "far_grid":
            q = np.round(rng.random((Q, 3)) * 3) * 0.5 + 1e6
            r = np.round(rng.random((R, 3)) * 3) * 0.5 + 1e6
        else:
            q, r = rng.random((Q, 3)), rng.random((R, 3))
            q[rng.random((Q, 3)) < 0.05] = np.nan
            r[rng.random((R, 3)) < 0.02] = np.inf
        rmask = rng.random(R) < 0.7
        for use_mask in (False, True):
            (i0, d0), (i1, d1) = _nn_both(q, r, rmask, use_mask)
            np.testing.assert_array_equal(i1, i0)
            np.testing.assert_array_equal(d1.view(np.int64), d0.view(np.int64))
            if kind == "grid" and not use_mask:
                # ties exist (the float64 rule decides them): the fallback was exercised
                dd = ((q[:, None] - r[None]) ** 2).sum(-1)
                n_fallback_cases += int(((dd == dd.min(1, keepdims=True)).sum(1) > 1).any())
    if kind == "grid":
        assert n_fallback_cases > 100


@pytest.mark.parametrize("kind", ["uniform", "grid", "copies"])
@pytest.mark.parametrize("moving", ["references", "queries"])
def test_warm_started_nn_stays_bit_identical_under_rigid_steps(kind, moving):
    """The warm start (keep the old neighbour where the distance bound ``lb - dl`` proves
    it) must give ``nn_one``'s answers bit for bit over a run of rigid steps, small ones
    (neighbours kept) and large ones (neighbours change), with masks and exact ties.
    (Checked to fail when the kernel ignores ``dl`` or halves it.)"""
    from bench.geometry import random_rotation

    k = _kernels._k()
    rng = np.random.default_rng(["uniform", "grid", "copies"].index(kind) + 7)
    gen = __import__("torch").Generator().manual_seed(0)
    for t in range(40):
        Q, R = int(rng.integers(2, 70)), int(rng.integers(2, 70))
        if kind == "uniform":
            q, r = rng.random((Q, 3)) * 80 - 40, rng.random((R, 3)) * 80 - 40
        elif kind == "grid":
            q, r = np.round(rng.random((Q, 3)) * 4), np.round(rng.random((R, 3)) * 4)
        else:
            r = rng.random((R, 3)) * 10
            q = r[rng.integers(0, R, Q)] + (rng.random((Q, 3)) < 0.5) * 1e-9
        rmask = rng.random(R) < 0.7
        use_mask = bool(t % 2)
        scratch = [np.empty(Q) for _ in range(5)]
        i0, d0, i1, d1 = np.empty(Q, np.int64), np.empty(Q), np.empty(Q, np.int64), np.empty(Q)
        kp, lb, dl = np.zeros(Q, np.int64), np.empty(Q), np.empty(Q)
        rs, q32, r32 = np.empty((5, R)), np.empty((6, Q), np.float32), np.empty((5, R), np.float32)
        for step in range(12):
            k.nn_one(q, r, rmask, use_mask, *scratch, i0, d0, rs)
            k.nn_one32(q, r, rmask, use_mask, *scratch, i1, d1, rs, q32, r32, kp, lb, dl, step > 0)
            np.testing.assert_array_equal(i1, i0)
            np.testing.assert_array_equal(d1.view(np.int64), d0.view(np.int64))
            size = 10.0 ** rng.uniform(-6, 0.5)  # rotation (deg) and shift scale of the step
            Rm = random_rotation(1, size, generator=gen)[0].double().numpy()
            sh = rng.normal(size=3) * size * 0.1
            if moving == "references":
                new = r @ Rm.T + sh
                disp = np.sqrt(((new - r) ** 2).sum(-1))
                dl[:] = (disp[rmask] if use_mask and rmask.any() else disp).max(initial=0.0) * (1 + 1e-12)
                r = new
            else:
                new = q @ Rm.T + sh
                dl[:] = np.sqrt(((new - q) ** 2).sum(-1)) * (1 + 1e-12)
                q = new
