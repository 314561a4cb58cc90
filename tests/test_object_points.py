"""Object points beside each centroid (a dataset's ``object_points`` option): in the object's frame, carried with
their node through padding, target shuffles and frame protocols, off by default with every cache key as before;
real SemanticKITTI scans, the street simulator's class shapes and the synthetic set."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from bench.config import data_config
from bench.data import centroid_pairs as cp
from bench.data.object_points import sample_object_points
from bench.data.objects import LABEL_IDS, SGPR_MERGE, ExtractConfig, Objects, extract_labelled
from bench.data.registry import build

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "semantickitti_paper"


def test_sampling_keeps_every_point_of_a_small_object_and_distinct_points_of_a_large_one():
    pts = np.arange(30, dtype=float).reshape(10, 3)
    lab = np.array([0] * 3 + [1] * 7)
    cen = np.stack([pts[:3].mean(0), pts[3:].mean(0)])
    out = sample_object_points(pts, lab, cen, 5, seed=0)
    assert out.shape == (2, 5, 3) and out.dtype == np.float32
    small = {tuple(p) for p in (out[0] + cen[0]).round(6)}
    assert small == {tuple(p) for p in pts[:3]}  # all three, then repeats
    large = out[1] + cen[1]
    assert len({tuple(p) for p in large.round(6)}) == 5 and all(any(np.allclose(p, q) for q in pts[3:]) for p in large)
    again = sample_object_points(pts, lab, cen, 5, seed=0)
    assert np.array_equal(out, again)


def _scan():
    """Two cars (boxes 4 x 2 x 1.5 m, 400 points each, 10 m apart) and a pole, labelled."""
    g = np.random.default_rng(0)
    car = g.uniform([-2, -1, 0], [2, 1, 1.5], (400, 3))
    pole = np.c_[g.normal(0, 0.03, (150, 2)), g.uniform(0, 5, 150)]
    pts = np.concatenate([car + [10, 0, 0], car + [20, 0, 0], pole + [15, 5, 0]])
    labels = np.array([LABEL_IDS["car"]] * 800 + [LABEL_IDS["pole"]] * 150)
    return pts, labels


def test_labelled_objects_keep_their_points_in_their_own_frame():
    pts, labels = _scan()
    off = extract_labelled(pts, labels, ExtractConfig())
    assert off.points is None and "points" not in off.to_dict()
    on = extract_labelled(pts, labels, ExtractConfig(), object_points=32)
    assert np.array_equal(on.centroids, off.centroids) and np.array_equal(on.classes, off.classes)
    assert on.points.shape == (3, 32, 3)
    for k in range(3):
        world = on.points[k].astype(float) + on.centroids[k]
        d = np.abs(world[:, None, :] - pts[None]).sum(-1).min(1)
        assert d.max() < 1e-4  # real points of the scan ...
        assert np.linalg.norm(world - on.centroids[k], axis=1).max() < 3.0  # ... of this object, around its centroid
    car, pole = on.points[on.classes == LABEL_IDS["car"]][0], on.points[on.classes == LABEL_IDS["pole"]][0]
    assert np.ptp(car[:, 0]) > 2.5 and np.ptp(pole[:, :2], 0).max() < 0.3 and np.ptp(pole[:, 2]) > 3.0


def _objects(centroids, tag):
    """Objects whose points say which object they are: every point is (tag, index, 0)."""
    K = len(centroids)
    pts = np.zeros((K, 4, 3), np.float32)
    pts[:, :, 0] = tag
    pts[:, :, 1] = np.arange(K)[:, None]
    return Objects(np.asarray(centroids, float), np.full(K, LABEL_IDS["car"], np.int32), np.full(K, 10, np.int32), pts)


@pytest.mark.parametrize("mode", ["repeat", "mask"])
def test_object_points_follow_their_node_through_padding_and_the_target_shuffle(mode):
    rng = np.random.default_rng(1)
    pairs = [cp.CentroidPair(_objects(rng.normal(size=(5, 3)), 1), _objects(rng.normal(size=(6, 3)), 2), np.eye(4), f"p{i}")
             for i in range(3)]
    ps = cp.make_pairset(pairs, ["car"], n=8, mode=mode, seed=0)
    plain = cp.make_pairset([cp.CentroidPair(Objects(p.src.centroids, p.src.classes, p.src.counts),
                                             Objects(p.tgt.centroids, p.tgt.classes, p.tgt.counts), p.T_tgt_src, p.id)
                             for p in pairs], ["car"], n=8, mode=mode, seed=0)
    assert plain.src_points is None and "src_points" not in plain.to_dict()
    for f in ("src", "tgt", "src_mask", "tgt_mask", "adj_gt"):
        assert torch.equal(getattr(ps, f), getattr(plain, f)), f  # no draw more: the same pairs
    assert ps.src_points.shape == (3, 8, 4, 3) and ps.meta["object_points"] == 4
    for k, p in enumerate(pairs):
        for side, obj, tag in (("src", p.src, 1), ("tgt", p.tgt, 2)):
            x, m, pts = getattr(ps, side)[k], getattr(ps, f"{side}_mask")[k], getattr(ps, f"{side}_points")[k]
            for node in torch.nonzero(m).flatten():
                which = int(pts[node, 0, 1])
                assert pts[node, 0, 0] == tag
                assert torch.allclose(x[node].double(), torch.as_tensor(obj.centroids[which]), atol=1e-6)
            assert (pts[~m] == 0).all()
    shuffled = ps.shuffle_targets(3)
    for k in range(3):
        for node in torch.nonzero(shuffled.tgt_mask[k]).flatten():
            which = int(shuffled.tgt_points[k, node, 0, 1])
            assert torch.allclose(shuffled.tgt[k, node].double(), torch.as_tensor(pairs[k].tgt.centroids[which]), atol=1e-6)


def test_a_frame_protocol_turns_the_object_points_with_their_scan():
    g = np.random.default_rng(2)
    src = Objects(g.normal(size=(4, 3)), np.full(4, 10, np.int32), np.ones(4, np.int32), g.normal(size=(4, 6, 3)).astype(np.float32))
    T = np.eye(4)
    T[:3, :3] = cp.random_perturbation(g, 90.0, 0.0)[:3, :3]
    T[:3, 3] = [1.0, 2.0, 0.5]
    moved = cp.reframe(cp.CentroidPair(src, src, T, "p"), cp.FrameProtocol("aligned"))
    assert np.allclose(moved.src.points, src.points @ T[:3, :3].T, atol=1e-5)
    assert np.allclose(moved.src.centroids, src.centroids @ T[:3, :3].T + T[:3, 3])


def test_off_is_the_option_before_it_existed():
    cfg = {"sizes": {"train": 1}, "root": "/r"}
    proto = cp.frame_protocol(cfg, "x")
    assert cp.hash_cfg({**cfg, "object_points": 0}, proto) == cp.hash_cfg(cfg, proto)
    assert cp.hash_cfg({**cfg, "object_points": None}, proto) == cp.hash_cfg(cfg, proto)
    assert cp.hash_cfg({**cfg, "object_points": 16}, proto) != cp.hash_cfg(cfg, proto)
    with pytest.raises(Exception, match="object_points"):
        cp.object_points_of({"object_points": -3}, "x")


@pytest.mark.parametrize("profile", ["legacy", "semantic4"])
def test_street_objects_are_their_class_shapes_seen_from_the_sensor(profile, tmp_path):
    base = {"sizes": {"train": 6, "val": 2, "test": 2}, "bands": {"1.6": [1.0, 2.2], "11.3": None, "24": None},
            "profile": profile, "pairs_per_street": 10, "street_length_m": 150.0}
    (_, off), = build("street_sim", data_config("street_sim", "quick", base), 0, tmp_path).items()
    (_, on), = build("street_sim", data_config("street_sim", "quick", {**base, "object_points": 24}), 0, tmp_path).items()
    assert off.train.src_points is None
    for f in ("src", "tgt", "src_mask", "tgt_mask", "T_gt", "adj_gt", "src_feat"):
        assert torch.equal(getattr(on.train, f), getattr(off.train, f)), f
    ps = on.train
    pts, cls = ps.src_points[ps.src_mask], ps.src_feat[ps.src_mask].argmax(-1)
    assert pts.shape[1:] == (24, 3) and torch.isfinite(pts).all()
    assert pts.mean(1).norm(dim=-1).max() < 0.5 * pts.norm(dim=-1).amax(1).max()  # about their own mean
    names = ps.meta["classes"]
    horiz = (pts[..., :2].amax(1) - pts[..., :2].amin(1)).norm(dim=-1)  # the footprint's diagonal

    def median(name):
        return float(horiz[cls == names.index(name)].median())

    assert median("pole") < 0.4 and median("trunk") < 0.8  # thin vertical cylinders
    assert median("building") > 4.0 and median("car") > 1.5  # long walls, boxes
    if profile == "legacy":  # seeded (one profile: a semantic4 street takes seconds to build)
        again = build("street_sim", data_config("street_sim", "quick", {**base, "object_points": 24}), 0, tmp_path / "b")
        assert torch.equal(next(iter(again.values())).train.src_points, ps.src_points)


def test_synthetic_nodes_get_objects_turned_with_their_pair(tmp_path):
    base = {"num_points": 8, "sizes": {"train": 3, "val": 1, "test": 1}}
    (_, off), = build("synthetic", base, 0, tmp_path).items()
    (_, on), = build("synthetic", {**base, "object_points": 16}, 0, tmp_path).items()
    assert off.train.src_points is None and on.train.meta["hash"] != off.train.meta["hash"]
    assert torch.equal(on.train.src, off.train.src) and torch.equal(on.train.T_gt, off.train.T_gt)
    ps = on.train
    # a target's object is its ground-truth source's, turned by T_gt: the same spread about its mean
    k, j = 0, 0
    i = int(ps.adj_gt[k, :, j].double().argmax())
    spread = lambda x: torch.linalg.svdvals(x - x.mean(0)).max()
    assert spread(ps.src_points[k, i]) == pytest.approx(float(spread(ps.tgt_points[k, j])), rel=0.6)


@pytest.mark.skipif(not REAL.is_dir(), reason="needs ../shared/data/semantickitti_paper")
def test_real_scans_keep_their_objects_points(tmp_path):
    from bench.data import semantickitti as sk
    from bench.data.kitti_scans import scan_objects

    seq = sk.Sequence(REAL, "00")
    off = scan_objects(seq, 0, ExtractConfig(), False, tmp_path)
    on = scan_objects(seq, 0, ExtractConfig(), False, tmp_path, object_points=32)
    assert off.points is None and np.array_equal(on.centroids, off.centroids)
    assert len(list((tmp_path / "kitti_objects").glob("objects-*"))) == 2  # its own cache, the old one untouched
    scan = seq.read(0)
    from scipy.spatial import cKDTree

    tree = cKDTree(scan.points[:, :3])
    for k in range(0, len(on), 5):
        d, idx = tree.query(on.points[k].astype(float) + on.centroids[k])
        assert d.max() < 1e-3  # points of the scan, of the object's class (SGPR's merged classes in it)
        cls = int(on.classes[k])
        merged = {cls} | {LABEL_IDS[a] for a, b in SGPR_MERGE.items() if LABEL_IDS[b] == cls}
        assert set(scan.labels[idx].tolist()) <= merged
