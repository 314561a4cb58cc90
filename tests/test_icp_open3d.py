"""Our teachers against the trusted implementation (Open3D), like for like: the same
correspondence direction, no distance cut-off, the same normals / covariances, the same
number of iterations, float64."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from bench.api import PairBatch
from bench.geometry import apply_transform, make_transform, normals, random_rotation, regularized_covariances
from bench.icp import TeacherConfig, run_icp

o3d = pytest.importorskip("open3d")
reg = o3d.pipelines.registration
DATA = Path(__file__).parents[2] / "shared" / "data"


def synthetic(B: int, N: int = 64, max_deg: float = 30.0, noise: float = 0.3, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    src = torch.rand(B, N, 3, generator=g, dtype=torch.float64) * 80 - 40
    T = make_transform(random_rotation(B, max_deg, generator=g, dtype=torch.float64),
                       torch.randn(B, 3, generator=g, dtype=torch.float64))
    tgt = apply_transform(T, src) + noise * torch.randn(B, N, 3, generator=g, dtype=torch.float64)
    return src, tgt, T


def cloud(x: torch.Tensor, n: torch.Tensor | None = None, C: torch.Tensor | None = None):
    p = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(x.numpy()))
    if n is not None:
        p.normals = o3d.utility.Vector3dVector(n.numpy())
    if C is not None:
        p.covariances = o3d.utility.Matrix3dVector(C.numpy())
    return p


def open3d_icp(alg: str, s, t, iters: int, n_t=None, C_s=None, C_t=None) -> np.ndarray:
    """Open3D legacy ICP from the identity, forced to run ``iters`` iterations
    (negative relative thresholds never trigger its early stop), no cut-off."""
    crit = reg.ICPConvergenceCriteria(relative_fitness=-1.0, relative_rmse=-1.0, max_iteration=iters)
    if alg == "p2p_icp":
        r = reg.registration_icp(cloud(s), cloud(t), 1e9, np.eye(4), reg.TransformationEstimationPointToPoint(), crit)
    elif alg == "p2l_icp":
        r = reg.registration_icp(cloud(s), cloud(t, n=n_t), 1e9, np.eye(4), reg.TransformationEstimationPointToPlane(), crit)
    else:
        r = reg.registration_generalized_icp(cloud(s, C=C_s), cloud(t, C=C_t), 1e9, np.eye(4),
                                             reg.TransformationEstimationForGeneralizedICP(1e-3), crit)
    return np.asarray(r.transformation)


def max_diff(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    return float(np.abs(A[:3, :3] - B[:3, :3]).max()), float(np.abs(A[:3, 3] - B[:3, 3]).max())


def test_p2p_final_transform_equals_open3d_on_100_pairs():
    src, tgt, _ = synthetic(100)
    tr = run_icp(PairBatch(src=src, tgt=tgt), TeacherConfig("p2p_icp", 30, tolerance=-1.0, direction="src_to_tgt"))
    assert (tr.iterations == 30).all()
    for b in range(100):
        dr, dt = max_diff(tr.T_final[b].numpy(), open3d_icp("p2p_icp", src[b], tgt[b], 30))
        assert dr < 1e-6 and dt < 1e-6, (b, dr, dt)


def test_p2p_every_iteration_equals_open3d_tensor_api():
    treg = o3d.t.pipelines.registration
    src, tgt, _ = synthetic(5, seed=3)
    tr = run_icp(PairBatch(src=src, tgt=tgt),
                 TeacherConfig("p2p_icp", 12, tolerance=-1.0, direction="src_to_tgt", hints="P2"))
    for b in range(5):
        seen: list[tuple[int, np.ndarray]] = []

        def after(d):
            seen.append((int(d["iteration_index"].item()), d["transformation"].numpy().copy()))

        s = o3d.t.geometry.PointCloud(o3d.core.Tensor(src[b].numpy()))
        t = o3d.t.geometry.PointCloud(o3d.core.Tensor(tgt[b].numpy()))
        treg.icp(s, t, 1e9, o3d.core.Tensor(np.eye(4)), treg.TransformationEstimationPointToPoint(),
                 treg.ICPConvergenceCriteria(-1.0, -1.0, 12), -1.0, after)
        assert [i for i, _ in seen] == list(range(12))
        for i, T_i in seen:  # P2: step i + 1 is the state after iteration i
            dr, dt = max_diff(tr.T_h[b, i + 1].numpy(), T_i)
            assert dr < 1e-9 and dt < 1e-9, (b, i, dr, dt)


@pytest.mark.parametrize("alg", ["p2l_icp", "g_icp"])
def test_p2l_and_gicp_equal_open3d(alg):
    src, tgt, _ = synthetic(60, seed=1)
    tr = run_icp(PairBatch(src=src, tgt=tgt), TeacherConfig(alg, 30, tolerance=-1.0, direction="src_to_tgt"))
    n_t = normals(tgt, 20)
    C_s, C_t = regularized_covariances(src, 20), regularized_covariances(tgt, 20)
    compared = 0
    for b in range(60):
        T_o3d = open3d_icp(alg, src[b], tgt[b], 30, n_t=n_t[b], C_s=C_s[b], C_t=C_t[b])
        if tr.degenerate[b] or not np.isfinite(T_o3d).all():
            continue
        dr, dt = max_diff(tr.T_final[b].numpy(), T_o3d)
        assert dr < 1e-4 and dt < 1e-4, (b, dr, dt)
        compared += 1
    assert compared >= 55


@pytest.mark.parametrize("alg", ["p2p_icp", "p2l_icp", "g_icp"])
def test_paper_direction_is_open3d_with_the_clouds_swapped(alg):
    """tgt_to_src (each target point takes its nearest moved source point) is Open3D run
    from the target onto the source; its transform is the inverse of ours. Point-to-plane
    uses the matched (source) point's plane, GICP both clouds' covariances."""
    src, tgt, _ = synthetic(20, seed=2)
    tr = run_icp(PairBatch(src=src, tgt=tgt), TeacherConfig(alg, 30, tolerance=-1.0))
    n_s = normals(src, 20)
    C_s, C_t = regularized_covariances(src, 20), regularized_covariances(tgt, 20)
    for b in range(20):
        T_o3d = open3d_icp(alg, tgt[b], src[b], 30, n_t=n_s[b], C_s=C_t[b], C_t=C_s[b])
        dr, dt = max_diff(tr.T_final[b].numpy(), np.linalg.inv(T_o3d))
        assert dr < 1e-6 and dt < 1e-6, (b, dr, dt)


def kitti_centroid_pair():
    from bench.data.objects import extract
    from bench.data.semantickitti import read_bin, read_calib, read_label, read_poses, relative_transform

    root = DATA / "semantickitti" / "sequences" / "00"
    if not (root / "labels" / "000002.label").exists():
        pytest.skip("shared SemanticKITTI data absent")
    cen = {}
    for f in (0, 2):
        pts = read_bin(root / "velodyne" / f"{f:06d}.bin")
        sem, _ = read_label(root / "labels" / f"{f:06d}.label", len(pts))
        cen[f] = torch.as_tensor(extract(pts, sem).centroids, dtype=torch.float64)
    T_0_2 = relative_transform(read_poses(root / "poses.txt")[0], read_poses(root / "poses.txt")[2],
                               read_calib(root / "calib.txt"))
    return cen[2], cen[0], torch.as_tensor(T_0_2)


@pytest.mark.parametrize("alg", ["p2p_icp", "p2l_icp", "g_icp"])
def test_real_centroid_pair_equals_open3d(alg):
    """Object centroids of SemanticKITTI 00 frames 2 -> 0 (a real pair, 1.4 m apart, known pose)."""
    src, tgt, T_gt = kitti_centroid_pair()
    assert len(src) >= 20 and len(tgt) >= 20
    batch = PairBatch(src=src[None], tgt=tgt[None])
    tr = run_icp(batch, TeacherConfig(alg, 30, tolerance=-1.0, direction="src_to_tgt", k_normals=10))
    T_o3d = open3d_icp(alg, src, tgt, 30, n_t=normals(tgt[None], 10)[0],
                       C_s=regularized_covariances(src[None], 10)[0], C_t=regularized_covariances(tgt[None], 10)[0])
    dr, dt = max_diff(tr.T_final[0].numpy(), T_o3d)
    assert dr < 1e-4 and dt < 1e-4, (dr, dt)
    # and the teacher moves towards the pose-derived transform (1.4 m away at the start; no
    # cut-off and partial overlap keep centroid ICP from doing much better: 0.4-0.7 m)
    assert float((tr.T_final[0, :3, 3] - T_gt[:3, 3]).norm()) < 0.6 * float(T_gt[:3, 3].norm())
