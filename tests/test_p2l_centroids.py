"""Point-to-plane on object centroids (issue 12 item 3): why it diverges (near-vertical
normals of a street's centroids make the point-to-plane system unstable, Gelfand et al.
2003) and the stability fallback (``TeacherConfig.p2l_stability``) that fixes it without
changing any dense-cloud run (still equal to Open3D)."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from bench.api import BenchError, PairBatch
from bench.config import data_config
from bench.data import street_sim as ss
from bench.geometry import apply_transform, make_transform, normals, random_rotation
from bench.icp import TeacherConfig, run_icp
from bench.icp.stability import p2l_condition
from bench.metrics import rre_deg, rte_m

o3d = pytest.importorskip("open3d")
ROOT = Path(__file__).resolve().parents[2] / "shared" / "data" / "semantickitti"
STABLE = 100.0


def dense(B: int, N: int = 64, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    src = torch.rand(B, N, 3, generator=g, dtype=torch.float64) * 80 - 40
    T = make_transform(random_rotation(B, 30.0, generator=g, dtype=torch.float64), torch.randn(B, 3, generator=g, dtype=torch.float64))
    return src, apply_transform(T, src) + 0.3 * torch.randn(B, N, 3, generator=g, dtype=torch.float64), T


@pytest.fixture(scope="module")
def street(tmp_path_factory):
    cfg = {**data_config("street_sim", "quick"), "sizes": {"train": 2, "val": 2, "test": 24}, "pairs_per_street": 12,
           "bands": {"1.6": [1.0, 2.2], "11.3": None, "24": None}}
    return ss.build(cfg, 0, tmp_path_factory.mktemp("sim"), progress=False)["street_sim@1.6"].test


def _errors(tr, T_gt):
    return rte_m(tr.T_final.double(), T_gt.double()), rre_deg(tr.T_final.double(), T_gt.double())


def test_condition_number_separates_dense_clouds_from_centroids(street):
    src, _, _ = dense(50)
    kd = p2l_condition(src, 20)
    assert (kd < 50).all(), kd.max()
    b = street.batch(slice(0, len(street)))
    kc = p2l_condition(b.src.double(), 20, b.src_mask)
    assert (kc > STABLE).double().mean() >= 0.9 and kc.min() > 50, kc
    # why: the normals of a street's centroids are nearly all vertical
    n = normals(b.src.double(), 20, b.src_mask)[b.src_mask]
    assert (n[:, 2].abs() > 0.9).double().mean() > 0.9
    flat = src.clone()
    flat[..., 2] = 0
    assert torch.isinf(p2l_condition(flat[:2], 20)).all()


def test_p2l_on_centroids_fails_no_more_pairs_than_p2p(street):
    b = street.batch(slice(0, len(street))).replace(T_gt=None, adj_gt=None)
    p2p = run_icp(b, TeacherConfig("p2p_icp", 30, hints="P2"))
    plain = run_icp(b, TeacherConfig("p2l_icp", 30, hints="P2"))
    fixed = run_icp(b, TeacherConfig("p2l_icp", 30, hints="P2", p2l_stability=STABLE))
    e_p2p, _ = _errors(p2p, street.T_gt)
    e_plain, _ = _errors(plain, street.T_gt)
    e_fix, a_fix = _errors(fixed, street.T_gt)
    # the bug: Open3D's point-to-plane on centroids flags many pairs and runs off by tens of metres
    assert int(plain.degenerate.sum()) >= 3 and float(e_plain.mean()) > 5 * float(e_p2p.mean())
    # the fix: no more failed pairs than P2P, errors of the same order
    assert int(fixed.degenerate.sum()) <= int(p2p.degenerate.sum())
    assert float(e_fix.mean()) <= 2.0 * float(e_p2p.mean()) + 0.1 and torch.isfinite(a_fix).all()
    fell = fixed.meta["p2p_fallback"]
    assert len(fell) == len(street) and sum(fell) >= 0.9 * len(street)
    assert fixed.meta["teacher"]["algorithm"] == "p2l_icp" and fixed.meta["teacher"]["p2l_stability"] == STABLE


def test_fallback_off_and_dense_clouds_unchanged_equal_open3d():
    src, tgt, _ = dense(12)
    batch = PairBatch(src=src, tgt=tgt)
    cfg = TeacherConfig("p2l_icp", 30, tolerance=-1.0, direction="src_to_tgt")
    assert "p2l_stability" not in cfg.to_dict()  # off: the teacher's cache keys as before the option
    a = run_icp(batch, cfg)
    b = run_icp(batch, replace(cfg, p2l_stability=STABLE))
    assert torch.equal(a.T_final, b.T_final) and torch.equal(a.src_h, b.src_h) and "p2p_fallback" not in b.meta
    reg = o3d.pipelines.registration
    crit = reg.ICPConvergenceCriteria(relative_fitness=-1.0, relative_rmse=-1.0, max_iteration=30)
    n_t = normals(tgt, 20)
    for k in range(3):
        s = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(src[k].numpy()))
        t = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(tgt[k].numpy()))
        t.normals = o3d.utility.Vector3dVector(n_t[k].numpy())
        T = reg.registration_icp(s, t, 1e9, np.eye(4), reg.TransformationEstimationPointToPlane(), crit).transformation
        assert np.abs(b.T_final[k].numpy() - np.asarray(T)).max() < 1e-6


def test_mixed_batch_keeps_order_and_each_pair_runs_its_own_algorithm(street):
    d_src, d_tgt, _ = dense(2, N=64, seed=3)
    b = street.batch(slice(0, 2))
    src = torch.stack([d_src[0], b.src[0].double(), d_src[1], b.src[1].double()])
    tgt = torch.stack([d_tgt[0], b.tgt[0].double(), d_tgt[1], b.tgt[1].double()])
    sm = torch.stack([torch.ones(64, dtype=torch.bool), b.src_mask[0], torch.ones(64, dtype=torch.bool), b.src_mask[1]])
    tm = torch.stack([torch.ones(64, dtype=torch.bool), b.tgt_mask[0], torch.ones(64, dtype=torch.bool), b.tgt_mask[1]])
    batch = PairBatch(src=src, tgt=tgt, src_mask=sm, tgt_mask=tm)
    cfg = TeacherConfig("p2l_icp", 10, hints="P12", p2l_stability=STABLE)
    tr = run_icp(batch, cfg)
    assert tr.meta["p2p_fallback"] == [False, True, False, True]
    p2l = run_icp(batch.select([0, 2]), replace(cfg, p2l_stability=None))
    p2p = run_icp(batch.select([1, 3]), replace(cfg, algorithm="p2p_icp", p2l_stability=None))
    assert torch.allclose(tr.T_final[[0, 2]], p2l.T_final) and torch.allclose(tr.T_final[[1, 3]], p2p.T_final)
    for k, (ref, j) in enumerate([(p2l, 0), (p2p, 0), (p2l, 1), (p2p, 1)]):
        L = int(ref.lengths[j])
        assert int(tr.lengths[k]) == L and torch.equal(tr.corr[k, :L], ref.corr[j, :L])


def test_bad_stability_value_names_the_field():
    with pytest.raises(BenchError, match="p2l_stability"):
        TeacherConfig("p2l_icp", p2l_stability=0.5)


@pytest.mark.skipif(not (ROOT / "sequences" / "00").is_dir(), reason="shared SemanticKITTI test data absent")
def test_real_centroid_pairs_p2l_no_worse_than_p2p(tmp_path):
    from bench.data import kitti_objects as ko

    cfg = {**data_config("kitti_objects", "quick"), "root": str(ROOT), "sequences": ["00"], "split": "all",
           "geometry_only": True, "bands": {"1.6": [1.0, 2.2]}, "max_pairs": {"test": 8}}
    ps = ko.build(cfg, 0, tmp_path, progress=False)["kitti_objects@1.6"].test
    b = ps.batch(slice(0, len(ps))).replace(T_gt=None, adj_gt=None)
    p2p = run_icp(b, TeacherConfig("p2p_icp", 30, hints="P2"))
    fixed = run_icp(b, TeacherConfig("p2l_icp", 30, hints="P2", p2l_stability=STABLE))
    plain = run_icp(b, TeacherConfig("p2l_icp", 30, hints="P2"))
    e_p2p, _ = _errors(p2p, ps.T_gt)
    e_fix, _ = _errors(fixed, ps.T_gt)
    e_plain, _ = _errors(plain, ps.T_gt)
    assert int(fixed.degenerate.sum()) <= int(p2p.degenerate.sum()) < int(plain.degenerate.sum()) + 1
    assert float(e_fix.mean()) <= 2.0 * float(e_p2p.mean()) + 0.1 < float(e_plain.mean())
