"""Known answers for the shared geometry kernels, checked against scipy and Open3D."""
import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from bench import geometry as G
from bench.api import InputError


def _pairs(B=8, N=50, seed=0, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(B, N, 3, generator=g, dtype=dtype) * 20 - 10
    R = G.random_rotation(B, None, g, dtype)
    t = torch.randn(B, 3, generator=g, dtype=dtype) * 3
    return x, G.make_transform(R, t)


def test_procrustes_recovers_applied_transform():
    x, T = _pairs()
    T_est, ok = G.procrustes(x, G.apply_transform(T, x))
    assert ok.all()
    assert torch.allclose(T_est, T, atol=1e-10)


def test_procrustes_weights_ignore_outliers():
    x, T = _pairs(B=2)
    y = G.apply_transform(T, x)
    y[:, :5] += 100.0  # five gross outliers with weight zero
    w = torch.ones(x.shape[:2], dtype=x.dtype)
    w[:, :5] = 0
    T_est, ok = G.procrustes(x, y, w)
    assert torch.allclose(T_est, T, atol=1e-10) and ok.all()


def test_procrustes_fixes_reflection_and_matches_scipy():
    g = torch.Generator().manual_seed(3)
    x = torch.randn(1, 30, 3, generator=g, dtype=torch.float64)
    y = x * torch.tensor([1.0, 1.0, -1.0], dtype=torch.float64)  # a mirror image: best proper rotation wanted
    T, _ = G.procrustes(x, y)
    R = T[0, :3, :3]
    assert torch.det(R).item() == pytest.approx(1.0, abs=1e-12)
    xs, ys = (x[0] - x[0].mean(0)).numpy(), (y[0] - y[0].mean(0)).numpy()
    R_sp, _ = Rotation.align_vectors(ys, xs)
    assert np.allclose(R.numpy(), R_sp.as_matrix(), atol=1e-8)


def test_procrustes_degenerate_is_flagged_not_nan():
    line = torch.zeros(2, 10, 3, dtype=torch.float64)
    line[..., 0] = torch.arange(10.0)
    T, ok = G.procrustes(line, line + 1.0)
    assert not ok.any() and torch.isfinite(T).all()
    T, ok = G.procrustes(line, line, torch.zeros(2, 10))
    assert not ok.any() and torch.allclose(T, G.identity(2, torch.float64))


def test_regularized_procrustes_is_exact_on_clean_matches_and_proper_on_a_line():
    g = torch.Generator().manual_seed(2)
    src = torch.randn(2, 10, 3, generator=g, dtype=torch.float64) * 10
    T = G.make_transform(G.random_rotation(2, 40.0, generator=g, dtype=torch.float64), torch.ones(2, 3) * 3.0)
    est, ok = G.regularized_procrustes(src, G.apply_transform(T, src), torch.ones(2, 10, dtype=torch.float64), 1e-6)
    assert ok.all() and (est - T).abs().max() < 1e-4
    line = torch.linspace(0, 1, 10, dtype=torch.float64)[None, :, None] * torch.tensor([1.0, 2.0, 3.0])
    est, _ = G.regularized_procrustes(line, line + 1.0, torch.ones(1, 10, dtype=torch.float64), 1e-6)
    R = est[0, :3, :3]
    assert torch.isfinite(est).all() and abs(float(torch.det(R)) - 1) < 1e-9


def test_regularized_procrustes_is_kabsch_of_the_regularised_cross_covariance():
    """Known answer: the six virtual pairs add ``reg * a^2 * I`` to the weighted cross-covariance
    (``a^2`` = the weighted mean squared radius / 3) and move neither centroid; the SVD of that
    matrix, written out here, gives the same transform. A large ``reg`` so that it matters."""
    x, T = _pairs(B=4, N=30, seed=3)
    g = torch.Generator().manual_seed(4)
    y = G.apply_transform(T, x) + 2.0 * torch.randn(x.shape, generator=g, dtype=x.dtype)
    w = torch.rand(4, 30, generator=g, dtype=x.dtype)
    reg = 0.5
    wn = w / w.sum(1, keepdim=True)
    mu_s, mu_t = (wn[..., None] * x).sum(1), (wn[..., None] * y).sum(1)
    xs, xt = x - mu_s[:, None], y - mu_t[:, None]
    a2 = (wn * xs.square().sum(-1)).sum(1) / 3
    H = (xs * wn[..., None]).transpose(1, 2) @ xt + reg * a2[:, None, None] * torch.eye(3, dtype=x.dtype)
    U, _, Vh = torch.linalg.svd(H)
    d = torch.sign(torch.det(Vh.transpose(1, 2) @ U.transpose(1, 2)))
    D = torch.diag_embed(torch.stack([torch.ones_like(d), torch.ones_like(d), d], -1))
    R = Vh.transpose(1, 2) @ D @ U.transpose(1, 2)
    expected = G.make_transform(R, mu_t - (R @ mu_s[..., None])[..., 0])
    est, ok = G.regularized_procrustes(x, y, w, reg)
    assert ok.all() and (est - expected).abs().max() < 1e-9
    plain, _ = G.procrustes(x, y, w)
    assert (plain - expected).abs().max() > 1e-3  # the regulariser changed the answer


def test_is_proper_rotation_rejects_reflections_scalings_and_nan():
    _, T = _pairs(B=4, seed=5)
    assert G.is_proper_rotation(T).all()
    bad = T.clone()
    bad[0, :3, 0] *= -1  # a reflection: orthonormal, det -1
    bad[1, :3, :3] *= 1.01  # not orthonormal
    bad[2, 0, 3] = float("nan")
    assert G.is_proper_rotation(bad).tolist() == [False, False, False, True]


def test_nn_spacing_is_the_median_gap_to_the_nearest_distinct_real_point():
    """Known answer: points on a line 2 m apart (the ends' gaps too), one repeated, one padded far away."""
    x = torch.tensor([[[0.0, 0, 0], [2, 0, 0], [4, 0, 0], [4, 0, 0], [10, 0, 0], [100, 0, 0]]])
    mask = torch.tensor([[True, True, True, True, True, False]])
    # gaps to the nearest distinct real point: 2, 2, 2, 2, 6 -> median 2 (the repeat is not its own neighbour)
    assert float(G.nn_spacing(x, mask)[0]) == 2.0
    assert torch.isnan(G.nn_spacing(x, torch.zeros_like(mask))).all()
    v = torch.tensor([[3.0, 1.0, 2.0, 9.0], [5.0, 0.0, 0.0, 0.0]])
    valid = torch.tensor([[True, True, True, False], [True, False, False, False]])
    assert G.masked_median(v, valid).tolist() == [2.0, 5.0]


def _with_outliers(seed=0, frac=0.4, noise=0.0):
    x, T = _pairs(B=4, N=60, seed=seed)
    g = torch.Generator().manual_seed(seed + 1)
    y = G.apply_transform(T, x) + noise * torch.randn(x.shape, generator=g, dtype=x.dtype)
    k = int(frac * x.shape[1])
    y[:, :k] += (torch.rand(4, k, 3, generator=g, dtype=x.dtype) - 0.5) * 30  # gross mismatches, metres off
    return x, y, T


@pytest.mark.parametrize("kernel", G.ROBUST_KERNELS)
def test_robust_procrustes_recovers_the_transform_through_outliers(kernel):
    """Known answer: 40 % of the pairs are wrong; the plain fit is pulled off, the robust one is not."""
    from bench.metrics import rre_deg, rte_m

    x, y, T = _with_outliers()
    plain, _ = G.procrustes(x, y)
    rob, ok = G.robust_procrustes(x, y, sigma=1.0, kernel=kernel, iterations=30)
    assert ok.all()
    assert (rte_m(plain, T) > 0.3).all()
    # a kernel never reaches zero, so the wrong pairs keep a trace of weight: centimetres, not the plain fit's metres
    assert (rte_m(rob, T) < 0.05).all() and (rre_deg(rob, T) < 0.2).all()
    # clean pairs: the robust fit is the plain one
    clean = G.apply_transform(T, x)
    assert torch.allclose(G.robust_procrustes(x, clean)[0], G.procrustes(x, clean)[0], atol=1e-10)


def test_robust_procrustes_cauchy_matches_scipy_least_squares():
    """Peer check: IRLS with the Cauchy weight is the minimiser of sum log(1 + (r / sigma)^2), which
    scipy's least_squares(loss='cauchy', f_scale=sigma) finds over (rotation vector, translation)."""
    from scipy.optimize import least_squares

    x, y, _ = _with_outliers(seed=5, noise=0.05)
    T0, _ = G.procrustes(x, y)
    T, _ = G.robust_procrustes(x, y, sigma=0.5, kernel="cauchy", iterations=200)
    for b in range(x.shape[0]):
        xs, ys = x[b].numpy(), y[b].numpy()

        def res(p):
            return np.linalg.norm(Rotation.from_rotvec(p[:3]).apply(xs) + p[3:] - ys, axis=1)

        p0 = np.r_[Rotation.from_matrix(T0[b, :3, :3].numpy()).as_rotvec(), T0[b, :3, 3].numpy()]
        sol = least_squares(res, p0, loss="cauchy", f_scale=0.5, xtol=1e-14, ftol=1e-14, gtol=1e-14)
        assert np.allclose(Rotation.from_rotvec(sol.x[:3]).as_matrix(), T[b, :3, :3].numpy(), atol=1e-6)
        assert np.allclose(sol.x[3:], T[b, :3, 3].numpy(), atol=1e-5)


def test_robust_procrustes_rejects_a_bad_kernel_or_scale():
    x, T = _pairs(B=1)
    with pytest.raises(ValueError, match="kernel must be one of"):
        G.robust_procrustes(x, x, kernel="huberish")
    with pytest.raises(ValueError, match="sigma must be a positive"):
        G.robust_procrustes(x, x, sigma=0.0)


def test_inverse_compose_and_angles():
    _, T = _pairs(B=16)
    assert torch.allclose(G.compose(G.invert(T), T), G.identity(16, torch.float64).expand(16, 4, 4), atol=1e-12)
    axis = torch.randn(16, 3, dtype=torch.float64)
    ang = torch.rand(16, dtype=torch.float64) * np.pi
    R = G.axis_angle_to_matrix(axis, ang)
    assert torch.allclose(G.rotation_angle_deg(R), torch.rad2deg(ang), atol=1e-9)
    sp = Rotation.from_rotvec((axis / axis.norm(dim=-1, keepdim=True) * ang[:, None]).numpy()).as_matrix()
    assert np.allclose(R.numpy(), sp, atol=1e-12)


def test_random_rotation_is_bounded_and_uniform():
    g = torch.Generator().manual_seed(0)
    R = G.random_rotation(4000, 30.0, g, torch.float64)
    assert torch.allclose(R @ R.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand_as(R), atol=1e-12)
    assert G.rotation_angle_deg(R).max() <= 30.0 + 1e-9
    U = G.random_rotation(20000, None, g, torch.float64)
    # Haar measure: the angle density is (1 - cos a) / pi, so E[cos a] = -1/2... of the trace: E[tr R] = 0
    assert abs(U.diagonal(dim1=-2, dim2=-1).sum(-1).mean().item()) < 0.05
    assert torch.det(U).min() > 0.999


def test_nearest_neighbor_matches_kdtree_with_masks_and_chunks():
    g = torch.Generator().manual_seed(1)
    q = torch.rand(3, 500, 3, generator=g, dtype=torch.float64)
    r = torch.rand(3, 300, 3, generator=g, dtype=torch.float64)
    mask = torch.rand(3, 300, generator=g) > 0.3
    d, i = G.nearest_neighbor(q, r, mask, chunk=64)
    for b in range(3):
        real = np.flatnonzero(mask[b].numpy())
        dd, ii = cKDTree(r[b, real].numpy()).query(q[b].numpy())
        assert np.array_equal(real[ii], i[b].numpy())
        assert np.allclose(dd**2, d[b].numpy(), atol=1e-12)


def test_knn_matches_kdtree():
    g = torch.Generator().manual_seed(2)
    x = torch.rand(2, 200, 3, generator=g, dtype=torch.float64)
    d, i = G.knn(x, 8, chunk=50)
    for b in range(2):
        dd, ii = cKDTree(x[b].numpy()).query(x[b].numpy(), k=8)
        assert np.allclose(np.sort(dd**2, -1), np.sort(d[b].numpy(), -1), atol=1e-12)


def test_normals_and_covariances_match_open3d():
    o3d = pytest.importorskip("open3d")
    g = torch.Generator().manual_seed(4)
    # a noisy wavy surface: normals well defined
    uv = torch.rand(1, 400, 2, generator=g, dtype=torch.float64) * 10
    z = torch.sin(uv[..., :1]) * 0.5 + 0.01 * torch.randn(1, 400, 1, generator=g, dtype=torch.float64)
    x = torch.cat([uv, z], -1)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(x[0].numpy()))
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(20))
    n_o3d = np.asarray(pc.normals)
    n = G.normals(x, 20)[0].numpy()
    cos = np.abs((n * n_o3d).sum(-1))
    assert np.median(cos) > 0.9999
    C = G.local_covariances(x, 20)[0].numpy()
    C_o3d = np.asarray(o3d.geometry.PointCloud.estimate_point_covariances(pc, o3d.geometry.KDTreeSearchParamKNN(20)))
    assert np.allclose(C, C_o3d, atol=1e-9)
    Creg = G.regularized_covariances(x, 20)[0].numpy()
    ev = np.linalg.eigvalsh(Creg)
    assert np.allclose(ev, [1e-3, 1, 1], atol=1e-9)


def test_correspondences_directions():
    x, T = _pairs(B=2, N=20)
    y = G.apply_transform(T, x)
    idx, dist, adj = G.correspondences(G.apply_transform(T, x), y, direction="tgt_to_src")
    assert torch.equal(idx, torch.arange(20).expand(2, 20)) and dist.max() < 1e-9
    assert torch.equal(adj, torch.eye(20, dtype=torch.bool).expand(2, 20, 20))
    _, _, adj2 = G.correspondences(x[:, :5], y, direction="src_to_tgt")
    assert adj2.shape == (2, 5, 20) and (adj2.sum(-1) == 1).all()


@pytest.mark.parametrize("pts, what", [
    (torch.zeros(0, 3), "empty"),
    (torch.tensor([[0.0, 0, 0], [1, 1, 1]]), "at least 3"),
    (torch.tensor([[0.0, 0, float("nan")], [1, 1, 1], [2, 0, 1]]), "NaN"),
    (torch.ones(10, 3), "identical"),
    (torch.arange(30.0).reshape(10, 3), "collinear"),
    (torch.zeros(5, 2), "shape"),
])
def test_check_cloud_rejects_bad_clouds(pts, what):
    with pytest.raises(InputError, match=what):
        G.check_cloud(pts, "my.ply")
