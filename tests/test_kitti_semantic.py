"""Semantic objects (SGPR rules, one-hot class features) on the paper's four sequences in
../shared/data/semantickitti_paper (issue 26): per-sequence variants, empty bands reported and left out.

Real scans, read where they lie; each test crops the set to a few pairs (``sequences``, ``stride``)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree

from bench.api import BenchError
from bench.config import data_config
from bench.data import kitti_objects as ko
from bench.data import registry

ROOT = Path(__file__).resolve().parents[2] / "shared" / "data" / "semantickitti_paper"
needs_data = pytest.mark.skipif(not all((ROOT / "sequences" / s / "labels").is_dir() for s in ("00", "02", "04", "06")),
                                reason="shared semantickitti_paper test data absent")
#: a crop of the four sequences: 02 and 06, every fourth frame starts a pair (13 scans)
CROP = {"sequences": ["02", "06"], "stride": 4, "split": "all", "fixed_nodes": {"n": 96, "mode": "mask"}}


def _cfg(**over):
    return data_config("kitti_objects", "paper", {"root": str(ROOT), **CROP, **over})


@needs_data
def test_semantic_pairs_per_sequence_and_an_empty_band(tmp_path):
    said = []
    out = registry.build("kitti_objects", _cfg(per_sequence=True), 0, tmp_path, progress=False, report=said.append)
    # 02 starts pairs at frames 0, 4, 8 (1.6 m) and 0 (11.3 m); 06 the same; nothing is 24 m apart in ten frames
    assert list(out) == ["kitti_objects@1.6", "kitti_objects-seq02@1.6", "kitti_objects-seq06@1.6",
                         "kitti_objects@11.3", "kitti_objects-seq02@11.3", "kitti_objects-seq06@11.3"]
    assert [m.split(":")[0] for m in said] == ["data kitti_objects@24", "data kitti_objects-seq02@24",
                                               "data kitti_objects-seq06@24"]
    assert "no pair 21-27 m apart in sequence(s) 02, 06" in said[0] and said[0].endswith("the other variants go on")
    pooled = out["kitti_objects@1.6"].test
    assert len(pooled) == 6 and pooled.meta["pairs_per_sequence"] == {"02": 3, "06": 3}
    assert pooled.meta["pooled_over"] == ["02", "06"] and pooled.meta["sequences_without_pairs"] == []
    assert pooled.meta["mode"] == "labelled" and pooled.meta["split_rule"] == "all"
    assert len(out["kitti_objects@1.6"].train) == 0  # a test set: nothing trains on it
    # a sequence's variant is the pooled variant's pairs of that sequence, the same tensors
    seq06 = out["kitti_objects-seq06@1.6"].test
    idx = [k for k, i in enumerate(pooled.ids) if i.startswith("06/")]
    assert list(seq06.ids) == [pooled.ids[k] for k in idx] and torch.equal(seq06.src, pooled.src[idx])
    assert seq06.meta["sequence"] == "06" and seq06.meta["pairs_per_sequence"] == {"06": 3}
    assert abs(seq06.meta["mean_distance_m"] - 1.2) < 0.05  # sequence 06 moves 1.2 m a frame
    # classes as a one-hot node feature: every real node exactly one of the nine classes, padding none
    classes = pooled.meta["classes"]
    assert classes == ["car", "truck", "other-vehicle", "building", "fence", "vegetation", "trunk", "pole", "traffic-sign"]
    f = pooled.tgt_feat
    assert torch.equal(f.sum(-1), pooled.tgt_mask.float())
    seen = {classes[c] for c in f[pooled.tgt_mask].argmax(-1).unique().tolist()}
    assert {"vegetation", "trunk", "fence"} <= seen  # 02 is a tree-lined road with fences


def _mutual(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Residuals of the mutual nearest neighbours of ``A`` and ``B``."""
    dA, iA = cKDTree(A).query(B)
    _, iB = cKDTree(B).query(A)
    return dA[iB[iA] == np.arange(len(B))]


@needs_data
def test_ground_truth_aligns_same_class_centroids(tmp_path):
    """Known answer: under T_gt many same-class centroids of a pair are mutual neighbours within 0.5 m; without it
    almost none are (measured on this crop: 11-27 of 22-34 per 1.6 m pair, median 0.10-0.18 m; 7-8 at 11.3 m, where
    facades and hedges are seen from elsewhere; 0-2 without T_gt)."""
    sp = registry.build("kitti_objects", _cfg(), 0, tmp_path, progress=False, report=lambda m: None)
    for name, at_least in (("kitti_objects@1.6", 10), ("kitti_objects@11.3", 5)):
        ps = sp[name].test
        for k in range(len(ps)):
            s, t = ps.src[k][ps.src_mask[k]].double().numpy(), ps.tgt[k][ps.tgt_mask[k]].double().numpy()
            cs, ct = ps.src_feat[k][ps.src_mask[k]].argmax(-1).numpy(), ps.tgt_feat[k][ps.tgt_mask[k]].argmax(-1).numpy()
            T = ps.T_gt[k].double().numpy()
            moved = s @ T[:3, :3].T + T[:3, 3]
            res = np.concatenate([_mutual(moved[cs == c], t[ct == c]) for c in np.intersect1d(cs, ct)])
            res0 = np.concatenate([_mutual(s[cs == c], t[ct == c]) for c in np.intersect1d(cs, ct)])
            assert (res < 0.5).sum() >= at_least > 2 >= (res0 < 0.5).sum(), (ps.ids[k], (res < 0.5).sum(), (res0 < 0.5).sum())


@needs_data
def test_only_empty_bands_is_an_error_and_so_is_a_split_to_train_on_without_pairs(tmp_path):
    with pytest.raises(BenchError, match=r"data kitti_objects: no variant has a pair: kitti_objects@24: no pair 21-27 m"):
        registry.build("kitti_objects", _cfg(bands={"1.6": None, "11.3": None}), 0, tmp_path, progress=False)
    # a split to train on must have pairs: the error names the dataset, the band and the empty splits
    with pytest.raises(BenchError, match=r"data kitti_objects@24: split\(s\) train, val, test are empty .*split: all"):
        registry.build("kitti_objects", _cfg(split="random", bands={"1.6": None, "11.3": None}), 0, tmp_path,
                       progress=False)
    # with keep_empty (bench data stats) the empty band is there, saying why
    every = registry.build("kitti_objects", _cfg(), 0, tmp_path, progress=False, keep_empty=True)
    assert len(every["kitti_objects@24"].test) == 0 and "21-27 m" in every["kitti_objects@24"].test.meta["empty"]


def _fake_root(tmp, seqs, frames=12):
    for s in seqs:
        d = tmp / "sequences" / s
        (d / "velodyne").mkdir(parents=True)
        for f in range(frames):
            np.zeros((4, 4), np.float32).tofile(d / "velodyne" / f"{f:06d}.bin")
        (d / "poses.txt").write_text("".join(f"1 0 0 0 0 1 0 0 0 0 1 {1.5 * f}\n" for f in range(frames)))
    return tmp


def test_split_all_selects_around_an_empty_band(tmp_path):
    """Selection from poses alone: twelve frames 1.5 m apart give 1.6 m and 11.3 m pairs, none at 24 m."""
    root = _fake_root(tmp_path, ["02", "04"])
    pairs, info = ko.select({"split": "all", "geometry_only": True}, root)
    assert [len(pairs[b]["test"]) for b in ("1.6", "11.3", "24")] == [22, 12, 0]
    assert set(info["empty"]) == {"24"} and "02, 04" in info["empty"]["24"]
    with pytest.raises(BenchError, match=r"kitti_objects@24: split\(s\) train, val, test are empty"):
        ko.select({"split": "random", "geometry_only": True}, root)


@needs_data
def test_data_stats_per_sequence_with_empty_bands_and_a_simulator_beside(tmp_path, capsys):
    """`bench data stats` on the crop: per-sequence and pooled rows, the empty band a row that says so, the scans by
    class, a simulator's fit beside them, the page written."""
    from bench.cli import main

    page = tmp_path / "page.md"
    rc = main(["data", "stats", "kitti_objects", "--root", str(ROOT), "--preset", "paper", "--out", str(tmp_path),
               "--sequences", "02", "06", "--set", "stride=4",
               "--against", "street_sim:{profile: semantic4, sizes: {train: 1, val: 1, test: 4}, pairs_per_street: 4}",
               "--markdown", str(page)])
    assert rc == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    v = out["variants"]
    assert v["kitti_objects@1.6"]["pairs"] == 6 and v["kitti_objects@1.6 seq 02"]["pairs"] == 3
    assert v["kitti_objects@11.3 seq 06"]["pairs"] == 1
    assert v["kitti_objects@24"] == {"pairs": 0, "empty": v["kitti_objects@24"]["empty"]}
    assert v["kitti_objects@24"]["empty"].startswith("no pair 21-27 m apart in sequence(s) 02, 06")
    assert v["kitti_objects@24 seq 02"] == {"pairs": 0, "empty": "none of sequence 02 in this band"}
    assert v["street_sim-semantic4@24"]["pairs"] == 4
    # scan by scan: frames 0, 4, 8 of each sequence (stride 4); 02 has no car or building in its first ten frames
    s02 = out["scans"]["kitti_objects 02 (semantic)"]
    assert s02["scans"] == 3 and s02["classes"]["car"] == 0 and s02["classes"]["building"] == 0 and s02["classes"]["trunk"] > 3
    assert out["scans"]["kitti_objects 02, 06 pooled (semantic)"]["scans"] == 6
    assert set(out["fit"]) == {"street_sim[profile=semantic4, sizes={'train': 1, 'val': 1, 'test': 4}, pairs_per_street=4]"}
    fit = next(iter(out["fit"].values()))
    assert {"objects_per_scan", "share vegetation", "shared @1.6", "motion_m @11.3"} <= set(fit) and "shared @24" not in fit
    text = page.read_text()
    assert "| kitti_objects@24 | 0 | none of 02, 06 | no pairs: no pair 21-27 m apart" in text
    assert "| 11.3 m | 1 | 1 | 2 over 02, 06 | " in text and "No real pairs at 24 m: nothing to fit there." in text


def test_protocol_line_names_what_a_pooled_band_pools_over():
    """Under every table of a suite: a pooled real variant names its sequences and those without pairs."""
    from bench.report.protocol import facts

    rows = [{"dataset": "kitti_objects@11.3", "pairs": "9", "split": "test", "pooled_over": '["02", "04", "06"]',
             "without_pairs": '["00"]', "method": "p2p_icp", "seed": "0"},
            {"dataset": "kitti_objects-seq02@11.3", "pairs": "4", "pooled_over": '["02"]', "without_pairs": "[]",
             "method": "p2p_icp", "seed": "0"},
            {"dataset": "street_sim@1.6", "pairs": "64", "simulated": True, "method": "p2p_icp", "seed": "0"}]
    ds = dict(facts(rows, "means"))["dataset"]
    assert ds == ("kitti_objects@11.3 (not simulated, 9 test pairs, pooled over 02, 04, 06; 00: no pairs); "
                  "kitti_objects-seq02@11.3 (not simulated, 4 test pairs); street_sim@1.6 (simulated, 64 test pairs)")
