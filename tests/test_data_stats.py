"""``bench data stats`` (issue 12 item 4): statistics of centroid datasets, on a hand-built set."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from bench.data import cli
from bench.data.centroid_pairs import CentroidPair, make_pairset
from bench.data.objects import Objects
from bench.data.stats import compare, pairset_stats, scan_stats


def _objects(pts):
    pts = np.asarray(pts, float)
    return Objects(pts, np.zeros(len(pts), np.int32), np.ones(len(pts), np.int32))


def test_stats_on_a_hand_built_dataset():
    # scan A: 4 centroids on a 3 m grid line at z = -0.5; scan B: 3 centroids 5 m apart at z = +1
    A = _objects([[0, 0, -0.5], [3, 0, -0.5], [6, 0, -0.5], [9, 0, -0.5]])
    B = _objects([[0, 0, 1.0], [5, 0, 1.0], [10, 0, 1.0]])
    yaw = math.radians(10)
    T = np.eye(4)
    T[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    T[:3, 3] = [3.0, 4.0, 0.0]  # 5 m, 10 deg
    pairs = [CentroidPair(B, A, T, "p0"), CentroidPair(A, B, np.eye(4), "p1"), CentroidPair(A, B, T, "p2")]
    ps = make_pairset(pairs, ["object"], n=8, mode="mask", seed=0)
    s = pairset_stats(ps)
    # targets: A, B, B -> counts 4, 3, 3; NN spacings 3,3,3,3 and 5,5,5 twice -> median 5; heights median 1.0
    assert s["pairs"] == 3 and s["objects_per_scan"] == 3 and s["objects_min"] == 3 and s["objects_max"] == 4
    assert s["nn_spacing_m"] == pytest.approx(5.0) and s["height_m"] == pytest.approx(1.0)
    assert s["motion_m"] == pytest.approx(5.0) and s["motion_deg"] == pytest.approx(10.0, abs=1e-3)
    # repeat padding is counted once per distinct node
    rep = pairset_stats(make_pairset(pairs, ["object"], n=8, mode="repeat", seed=0))
    assert rep["objects_per_scan"] == 3 and rep["objects_max"] == 4
    assert scan_stats([A.centroids])["nn_spacing_m"] == pytest.approx(3.0)


def test_correspondence_floor_is_zero_for_shared_objects_and_not_for_subsets():
    """Known answers: a scan and its moved copy give a zero floor; keeping different objects in
    source and target leaves one that the identity can undercut."""
    rng = np.random.default_rng(0)
    pts = rng.uniform(-20, 20, (12, 3))
    T = np.eye(4)
    T[:3, 3] = [0.5, 0.2, 0.0]  # a small motion: the identity errs by 0.54 m
    moved = pts @ T[:3, :3].T + T[:3, 3]
    same = pairset_stats(make_pairset([CentroidPair(_objects(pts), _objects(moved), T, "p")], ["object"], n=16,
                                      mode="mask", seed=0))
    assert same["floor_m"] < 1e-5 and same["floor_deg"] < 1e-4  # float32 storage
    part = pairset_stats(make_pairset([CentroidPair(_objects(pts[:8]), _objects(moved[4:]), T, "p")], ["object"],
                                      n=16, mode="mask", seed=0))
    assert part["floor_m"] > 0.54  # half of the source has no counterpart: worse than not moving
    # the robust read-out's fit lets the four shared objects decide (the others are metres off)
    assert same["robust_floor_m"] < 1e-5 and part["robust_floor_m"] < 0.05 < part["floor_m"]


def test_compare_within_tolerance():
    c = compare({"objects_per_scan": 55, "nn_spacing_m": 3.6, "height_m": -0.2, "motion_deg": 4.0},
                {"objects_per_scan": 62, "nn_spacing_m": 2.92, "height_m": -0.28, "motion_deg": 4.3})
    assert c["objects_per_scan"]["ok"] and not c["nn_spacing_m"]["ok"] and c["height_m"]["ok"] and c["motion_deg"]["ok"]


def test_data_stats_cli_on_the_simulator(tmp_path, capsys):
    rc = cli.main(["stats", "street_sim", "--preset", "quick", "--out", str(tmp_path), "--set",
                   "sizes={train: 2, val: 2, test: 6}", "--set", "pairs_per_street=6"])
    assert rc == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("| variant | pairs | sequences | objects/scan")
    out = json.loads(lines[-1])
    rows = out["variants"]
    assert set(out["scans"]) == {"street_sim (target scans of the test pairs, every band)"} and out["fit"] == {}
    assert set(rows) == {"street_sim@1.6", "street_sim@11.3", "street_sim@24"}
    for band, r in rows.items():
        assert r["pairs"] == 6 and r["objects_per_scan"] > 5 and r["nn_spacing_m"] > 0
        assert abs(r["motion_m"] - float(band.split("@")[1])) < 3.5


def test_data_stats_cli_bad_override(tmp_path, capsys):
    assert cli.main(["stats", "street_sim", "--out", str(tmp_path), "--set", "frame_protocol=nope"]) == 2
    assert "frame_protocol must be one of" in capsys.readouterr().err


def test_data_stats_cli_kitti00_profile(tmp_path, capsys):
    rc = cli.main(["stats", "street_sim", "--preset", "quick", "--out", str(tmp_path), "--set", "profile=kitti00",
                   "--set", "sizes={train: 2, val: 2, test: 6}", "--set", "pairs_per_street=6"])
    assert rc == 0
    rows = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["variants"]
    assert set(rows) == {"street_sim-kitti00@1.6", "street_sim-kitti00@11.3", "street_sim-kitti00@24"}
    assert all(r["pairs"] == 6 and r["objects_per_scan"] > 30 for r in rows.values())
    assert cli.main(["stats", "street_sim", "--out", str(tmp_path), "--set", "profile=nope"]) == 2
    assert "profile must be one of legacy, kitti00, semantic4" in capsys.readouterr().err


def test_bench_data_stats_runs_from_the_top_level_cli(tmp_path, capsys):
    """`bench data stats` goes through bench.cli, which calls bench.data.cli.run for every data command."""
    from bench.cli import main

    assert main(["data", "stats", "street_sim", "--out", str(tmp_path), "--set", "sizes={train: 4, val: 4, test: 4}"]) == 0
    assert "street_sim@11.3" in capsys.readouterr().out
