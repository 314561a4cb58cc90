"""The simulated street: bands, ground truth that aligns its centroids, seeded determinism."""
from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

from bench.config import data_config
from bench.data import street_sim as ss

SMALL = {"sizes": {"train": 6, "val": 3, "test": 3}, "pairs_per_street": 6}


def _mutual(A, B, gate=1.0):
    dA, iA = cKDTree(A).query(B)
    _, iB = cKDTree(B).query(A)
    keep = (iB[iA] == np.arange(len(B))) & (dA < gate)
    return dA[keep]


def test_bands_ground_truth_and_labels(tmp_path):
    cfg = {**data_config("street_sim", "quick"), **SMALL, "fixed_nodes": {"n": 64, "mode": "mask"}}
    out = ss.build(cfg, seed=0, cache_dir=tmp_path, progress=False)
    assert set(out) == {"street_sim@1.6", "street_sim@11.3", "street_sim@24"}
    for name, splits in out.items():
        lo, hi = cfg["bands"][name.split("@")[1]]
        for split, ps in splits.items():
            assert ps.meta["simulated"] is True and ps.meta["gt"] == "simulated"
            assert len(ps) == SMALL["sizes"][split] and ps.src_feat.shape[-1] == 9
            d = ps.T_gt[:, :3, 3].norm(dim=1)
            assert ((d >= lo - 0.3) & (d <= hi + 0.3)).all(), (name, d)
            res, res0 = [], []
            for k in range(len(ps)):
                s = ps.src[k][ps.src_mask[k]].double().numpy()
                t = ps.tgt[k][ps.tgt_mask[k]].double().numpy()
                T = ps.T_gt[k].double().numpy()
                res += list(_mutual(t, s @ T[:3, :3].T + T[:3, 3]))
                res0 += list(_mutual(t, s))
            assert len(res) >= 3 * len(ps) and np.median(res) < 0.4, (name, len(res), np.median(res))
            assert len(res0) < 0.5 * len(res)


def test_seeded_and_splits_from_different_streets(tmp_path):
    a = ss.build(SMALL, seed=1, cache_dir=tmp_path / "a", progress=False)["street_sim@11.3"]
    b = ss.build(SMALL, seed=1, cache_dir=tmp_path / "b", progress=False)["street_sim@11.3"]
    c = ss.build(SMALL, seed=2, cache_dir=tmp_path / "c", progress=False)["street_sim@11.3"]
    assert torch.equal(a.train.src, b.train.src) and torch.equal(a.test.T_gt, b.test.T_gt)
    assert not torch.equal(a.train.src, c.train.src)
    assert not torch.equal(a.train.src[:3], a.test.src[:3])


def test_occlusion_hides_objects_behind_a_facade():
    world = ss.World(
        samples=np.array([[10.0, 0.0, 4.0], [10.0, 1.0, 4.0], [10.0, -1.0, 4.0], [20.0, 0.0, 3.5], [0.0, 20.0, 3.5]]),
        owner=np.array([0, 0, 0, 1, 2]),
        classes=np.array([50, 80, 80], np.int32),
        poses=np.eye(4)[None],
    )
    seen = ss.observe(world, 0, np.random.default_rng(0), range_m=50.0, miss_prob=0.0)
    assert sorted(seen.classes.tolist()) == [50, 80]  # the pole behind the building is hidden
    assert seen.centroids[seen.classes == 80][0, 1] > 15


def test_node_order_does_not_give_away_correspondences(tmp_path):
    """Both scans of a street list objects in world order; the builder shuffles the target."""
    from bench.config import data_config
    from bench.data import street_sim

    cfg = data_config("street_sim", "quick", {"sizes": {"train": 4, "val": 2, "test": 16}})
    for name, sp in street_sim.build(cfg, 0, tmp_path, progress=False).items():
        a = sp.test.adj_gt
        on_diagonal = a.diagonal(dim1=1, dim2=2).sum().item() / max(1, a.sum().item())
        assert on_diagonal < 0.1, (name, on_diagonal)


def test_geotransformer_protocol_pairs_are_about_ten_metres_apart(tmp_path):
    from bench.config import data_config
    from bench.data.street_sim import build

    cfg = data_config("street_sim", "quick", {"protocol": "geotransformer", "sizes": {"train": 12, "val": 4, "test": 8}})
    out = build(cfg, 0, tmp_path, progress=False)
    assert list(out) == ["street_sim@10"]
    sp = out["street_sim@10"]
    d = sp.test.T_gt[:, :3, 3].norm(dim=-1)
    assert (d > 7.0).all() and (d <= 10.0 + 1e-4).all()
    assert sp.test.meta["protocol"] == "geotransformer" and sp.test.meta["simulated"]
    streets = {k: {i.split("/")[1] for i in v.ids} for k, v in sp.items()}
    assert streets["train"] and streets["test"]  # split names prefix ids: train/, val/, test/ use separate streets
    assert all(i.startswith("test/") for i in sp.test.ids) and all(i.startswith("train/") for i in sp.train.ids)
