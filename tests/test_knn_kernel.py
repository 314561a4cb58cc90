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
