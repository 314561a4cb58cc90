"""SemanticKITTI object centroids and pairs on the real scans in ../shared/data."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree

from bench.api import BenchError
from bench.data import kitti_objects as ko
from bench.data import semantickitti as sk
from bench.data.centroid_pairs import CentroidPair, make_pairset
from bench.data.objects import LABEL_IDS, ExtractConfig, Objects, euclidean_clusters, extract_labelled

ROOT = Path(__file__).resolve().parents[2] / "shared" / "data" / "semantickitti"
needs_data = pytest.mark.skipif(not (ROOT / "sequences" / "00").is_dir(), reason="shared SemanticKITTI test data absent")
STATIC = [LABEL_IDS[c] for c in ("pole", "trunk", "traffic-sign", "building")]


def _moved(T, x):
    return x @ T[:3, :3].T + T[:3, 3]


def _class_residual(ref: Objects, other: Objects, T: np.ndarray, classes) -> np.ndarray:
    """Each centroid of ``other`` (moved by ``T``) to the nearest ``ref`` centroid of its class."""
    out = []
    for c in classes:
        A, B = ref.centroids[ref.classes == c], other.centroids[other.classes == c]
        if len(A) and len(B):
            out += list(cKDTree(A).query(_moved(T, B))[0])
    return np.asarray(out)


def _mutual(A: np.ndarray, B: np.ndarray, gate: float = 1.0) -> np.ndarray:
    """Residuals of mutual nearest neighbours closer than ``gate``."""
    dA, iA = cKDTree(A).query(B)
    _, iB = cKDTree(B).query(A)
    keep = (iB[iA] == np.arange(len(B))) & (dA < gate)
    return dA[keep]


@needs_data
def test_labelled_static_centroids_align_frames_0_2():
    seq = sk.Sequence(ROOT, "00")
    s0, s2 = seq.read(0), seq.read(2)
    o0, o2 = extract_labelled(s0.points, s0.labels), extract_labelled(s2.points, s2.labels)
    assert len(o0) >= 15 and set(STATIC) <= set(o0.classes.tolist())
    assert not np.isin(o0.classes, [0, 1, 40, 44, 48, 49, 60, 72]).any() and (o0.classes < 252).all()
    with_T = _class_residual(o0, o2, seq.T(0, 2), STATIC)
    without = _class_residual(o0, o2, np.eye(4), STATIC)
    assert len(with_T) >= 8
    assert np.median(with_T) < 0.15, np.median(with_T)
    assert np.median(without) > 1.0, np.median(without)


def test_euclidean_clusters_known_answer():
    rng = np.random.default_rng(0)
    a = rng.normal(0, 0.05, (200, 3))
    b = rng.normal(0, 0.05, (150, 3)) + [3, 0, 0]
    c = rng.normal(0, 0.05, (5, 3)) + [0, 3, 0]  # too small
    pts = np.concatenate([a, b, c])
    for vf in (0.0, 0.5):
        lab = euclidean_clusters(pts, 0.5, min_points=10, voxel_fraction=vf)
        assert (lab[:200] == 0).all() and (lab[200:350] == 1).all() and (lab[350:] == -1).all()
    # a chain of points 0.3 m apart is one cluster at 0.35 m and singletons at 0.25 m
    line = np.stack([np.arange(20) * 0.3, np.zeros(20), np.zeros(20)], 1)
    assert set(euclidean_clusters(line, 0.35, voxel_fraction=0).tolist()) == {0}
    assert len(set(euclidean_clusters(line, 0.25, voxel_fraction=0).tolist())) == 20


@needs_data
def test_geometry_only_31_frames_gives_aligned_pairs_in_every_band(tmp_path):
    cfg = {"root": str(ROOT), "sequences": ["00"], "geometry_only": True, "split": "random",
           "fixed_nodes": {"n": 96, "mode": "mask"}}
    out = ko.build(cfg, seed=0, cache_dir=tmp_path, progress=False)
    assert set(out) == {"kitti_objects@1.6", "kitti_objects@11.3", "kitti_objects@24"}
    pooled = []
    for name, splits in out.items():
        centre = float(name.split("@")[1])
        res, res0, dists = [], [], []
        for _, ps in splits.items():
            assert len(ps) >= 1
            assert ps.meta["mode"] == "geometry-only" and ps.meta["gt"] == "poses.txt" and not ps.meta["simulated"]
            for k in range(len(ps)):
                s = ps.src[k][ps.src_mask[k]].double().numpy()
                t = ps.tgt[k][ps.tgt_mask[k]].double().numpy()
                T = ps.T_gt[k].double().numpy()
                dists.append(float(np.linalg.norm(T[:3, 3])))
                res += list(_mutual(t, _moved(T, s)))
                res0 += list(_mutual(t, s))
        assert abs(np.mean(dists) - centre) < 0.25 * centre + 0.3, (name, np.mean(dists))
        # measured: 1.6 m ~0.12, 11.3 m ~0.2, 24 m ~0.38 (viewpoint-dependent partial clusters): the
        # issue's 0.3 m holds for the two nearer bands only; 24 m is held to 0.45 m and reported
        limit = 0.3 if centre < 20 else 0.45
        assert len(res) >= 10 and np.median(res) < limit, (name, len(res), np.median(res))
        assert len(res0) < 0.5 * len(res), (name, len(res0), len(res))  # without T almost nothing matches
        pooled += res
    # the issue's figure: over all the 31 frames' pairs, the median residual is under 0.3 m
    assert np.median(pooled) < 0.3, np.median(pooled)
    # a band set to null is dropped (a config merge cannot delete a key), as street_sim does; all null: an error
    one = ko.build({**cfg, "split": "all", "bands": {"1.6": [1.0, 2.2], "11.3": None, "24": None}}, seed=0, cache_dir=tmp_path, progress=False)
    assert set(one) == {"kitti_objects@1.6"}
    with pytest.raises(BenchError, match="bands: every band is null"):
        ko.build({**cfg, "bands": {"1.6": None, "11.3": None, "24": None}}, seed=0, cache_dir=tmp_path, progress=False)


@needs_data
def test_sequence_08_revisit_pair():
    d = ROOT / "sequences" / "08"
    seq = sk.Sequence(ROOT, "08")
    assert seq.frames == [720, 1500]
    a, b = seq.read(720), seq.read(1500)
    oa, ob = extract_labelled(a.points, a.labels), extract_labelled(b.points, b.labels)
    T = sk.read_transform(d / "T_720_1500_icp_refined_lidar.txt")  # maps 1500 into 720
    yaw = math.degrees(math.atan2(T[1, 0], T[0, 0]))
    assert abs(abs(yaw) - 148.6) < 1.0
    ps = make_pairset([CentroidPair(ob, oa, T, "08/001500-000720")], list(ExtractConfig().rules), n=64, mode="repeat")
    assert len(ps) == 1 and ps.src_feat.shape == (1, 64, 9) and ps.adj_gt.shape == (1, 64, 64)
    # seen from the opposite direction few static objects repeat, but those that do align under T
    res, res0 = _class_residual(oa, ob, T, STATIC), _class_residual(oa, ob, np.eye(4), STATIC)
    assert (res < 0.35).sum() >= 3 and (res0 < 0.35).sum() == 0, (np.round(res, 2), np.round(res0, 2))


def test_padding_repeat_mask_subsample_and_seed():
    rng = np.random.default_rng(1)
    def objs(k):
        return Objects(rng.normal(0, 10, (k, 3)), np.full(k, LABEL_IDS["pole"], np.int32), np.full(k, 50, np.int32))
    src, tgt = objs(10), objs(80)
    T = np.eye(4); T[:3, 3] = [1, 2, 0]
    classes = ["car", "pole"]
    rep = make_pairset([CentroidPair(src, tgt, T, "a")], classes, n=32, mode="repeat", seed=3)
    assert rep.src_mask.all() and rep.tgt_mask.all()
    # repetitions are copies of real nodes; the 80 target nodes are subsampled to 32 distinct ones
    real = torch.as_tensor(src.centroids, dtype=torch.float32)
    assert (torch.cdist(rep.src[0], real).min(1).values < 1e-2).all()
    assert torch.unique(rep.tgt[0], dim=0).shape[0] == 32
    assert torch.equal(rep.src_feat[0, :, 1], torch.ones(32)) and rep.src_feat[0, :, 0].sum() == 0
    msk = make_pairset([CentroidPair(src, tgt, T, "a")], classes, n=32, mode="mask", seed=3)
    assert msk.src_mask[0].sum() == 10 and not msk.adj_gt[0, 10:].any() and msk.src_feat[0, 10:].sum() == 0
    # each real target node has exactly one ground-truth partner
    assert torch.equal(msk.adj_gt[0].sum(0), torch.ones(32, dtype=torch.long))
    again = make_pairset([CentroidPair(src, tgt, T, "a")], classes, n=32, mode="repeat", seed=3)
    other = make_pairset([CentroidPair(src, tgt, T, "a")], classes, n=32, mode="repeat", seed=4)
    assert torch.equal(rep.src, again.src) and torch.equal(rep.adj_gt, again.adj_gt)
    assert not torch.equal(rep.src, other.src)


def test_dgr_pair_rule_straight_line():
    pos = np.stack([np.arange(50.0), np.zeros(50), np.zeros(50)], 1)  # 1 m spacing
    pairs = ko.dgr_pairs(pos, 10.0)
    assert [(a, b) for a, b, _ in pairs] == [(0, 10), (11, 21), (22, 32), (33, 43)]
    assert all(d == 10.0 for *_, d in pairs)


def test_band_rule_picks_centre():
    pos = np.stack([np.arange(60) * 0.8, np.zeros(60), np.zeros(60)], 1)
    pairs = ko.band_pairs(pos, 9.0, 13.6, 11.3)
    assert pairs[0][:2] == (0, 14) and all(9.0 <= d <= 13.6 for *_, d in pairs)
    # every frame takes the partner closest to 11.3 m (14 frames on); the last ones settle for less
    assert all(b - a == 14 for a, b, _ in pairs[:46]) and [p[:2] for p in pairs[46:]] == [(46, 59), (47, 59)]


def _fake_root(tmp, seqs, frames=25):
    for s in seqs:
        d = tmp / "sequences" / s
        (d / "velodyne").mkdir(parents=True)
        for f in range(frames):
            np.zeros((4, 4), np.float32).tofile(d / "velodyne" / f"{f:06d}.bin")
        rows = [f"1 0 0 0 0 1 0 0 0 0 1 {float(f)}" for f in range(frames)]  # camera z forward, 1 m apart
        (d / "poses.txt").write_text("\n".join(rows) + "\n")
    return tmp


def test_geotransformer_split_on_synthetic_poses(tmp_path):
    root = _fake_root(tmp_path, [f"{i:02d}" for i in range(11) if i != 3])
    cfg = {"protocol": "geotransformer", "geometry_only": True}
    pairs, info = ko.select(cfg, root)
    assert list(pairs) == ["10"]
    per = pairs["10"]
    assert {s for s, *_ in per["train"]} == {"00", "01", "02", "04", "05"}
    assert {s for s, *_ in per["val"]} == {"06", "07"} and {s for s, *_ in per["test"]} == {"08", "09", "10"}
    assert [(i, j) for s, i, j, _ in per["test"] if s == "08"] == [(0, 10), (11, 21)]
    assert info["sequences_missing"] == ["03"]


def test_missing_root_or_split_is_a_clear_error(tmp_path):
    with pytest.raises(BenchError, match="kitti_root=PATH"):
        ko.build({"root": None}, 0, tmp_path, progress=False)
    with pytest.raises(BenchError, match=str(tmp_path / "nowhere") + ".*kitti_root"):
        ko.build({"root": str(tmp_path / "nowhere")}, 0, tmp_path, progress=False)
    root = _fake_root(tmp_path / "r", ["00", "01"])
    with pytest.raises(BenchError, match="val, test are empty"):
        ko.select({"protocol": "geotransformer", "geometry_only": True}, root)
    with pytest.raises(BenchError, match="none of the sequences"):
        ko.select({"sequences": ["04"], "geometry_only": True}, root)


def test_frames_split_keeps_scans_apart(tmp_path):
    root = _fake_root(tmp_path, ["00", "02"], frames=60)
    pairs, info = ko.select({"split": "frames", "geometry_only": True, "bands": {"1.6": [1.0, 2.2]}}, root)
    per = pairs["1.6"]
    frames = {k: {(s, f) for s, i, j, _ in v for f in (i, j)} for k, v in per.items()}
    assert all(per[k] for k in ko.SPLITS)
    assert not (frames["train"] & frames["val"]) and not (frames["train"] & frames["test"]) and not (frames["val"] & frames["test"])
    assert info["sequences_used"] == ["00", "02"] and info["sequences_missing"] == ["04", "06"]


@needs_data
def test_icp_refinement_recovers_a_perturbed_pose():
    seq = sk.Sequence(ROOT, "00")
    T = seq.T(2, 0)
    off = np.eye(4)
    off[:3, 3] = [0.3, -0.2, 0.05]
    refined = ko.icp_refine(seq, 2, 0, off @ T)
    assert np.linalg.norm(refined[:3, 3] - T[:3, 3]) < 0.1 < np.linalg.norm((off @ T)[:3, 3] - T[:3, 3])
