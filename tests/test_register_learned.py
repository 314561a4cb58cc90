"""``bench register --checkpoint`` (issue 29 item 9): a learned model trained on tens of nodes is given its
training clouds' kind, object centroids of a scan or as many points as it trained on, said on stderr; never a
40,000-point scan in silence."""
from __future__ import annotations

import json
import time

import numpy as np
import pytest

from bench.api import BenchError
from bench.data.centroid_pairs import CentroidPair, make_pairset
from bench.data.model_inputs import SCAN_ABOVE, prepare, training_record
from bench.data.objects import Objects
from conftest import run_cli

N = 16


def _object_set(n: int = N, classes=("car",)):
    rng = np.random.default_rng(0)
    label = 0 if classes == ("object",) else 10  # geometry-only objects are class 0, else cars

    def objs(k):
        return Objects(rng.uniform(-30, 30, (k, 3)), np.full(k, label, np.int32), np.ones(k, np.int32))

    pairs = [CentroidPair(objs(20), objs(20), np.eye(4), f"p{i}", 10.0) for i in range(8)]
    return make_pairset(pairs, list(classes), n=n, mode="repeat", seed=0,
                        meta={"dataset": "street_sim", "simulated": True})


@pytest.fixture(scope="module")
def model_pt(tmp_path_factory):
    """A DiffICP trained for two steps on 16-node street-like object centroids, saved as a cell saves it."""
    from bench.api import FitContext
    from bench.checkpoint import save_checkpoint
    from bench.config import method_config
    from bench.registry import build

    ps = _object_set()
    cfg = {**method_config("difficp", "quick"), "steps": 2, "val_every": 1, "checkpoint_every": 1}
    m = build("difficp", cfg)
    m.fit(ps, None, FitContext(progress=False))
    out = tmp_path_factory.mktemp("model")
    state = {"bench_method": "difficp", "method_cfg": cfg, "state": m.state_dict()}
    save_checkpoint(out / "model.pt", {**state, "trained_on": training_record("street_sim@10", ps)}, key="t")
    save_checkpoint(out / "old.pt", state, key="t")  # as model.pt was before it recorded its training data
    return out


@pytest.fixture(scope="module")
def scans(shared_data, tmp_path_factory):
    """Two raw KITTI scans 10 frames apart, every 3rd point (about 41,000 points each: still scans)."""
    out = tmp_path_factory.mktemp("scans")
    paths = []
    for frame in ("000000", "000010"):
        raw = np.fromfile(shared_data / "semantickitti" / "sequences" / "00" / "velodyne" / f"{frame}.bin", np.float32)
        np.save(out / f"{frame}.npy", raw.reshape(-1, 4)[::3, :3].astype(np.float64))
        paths.append(str(out / f"{frame}.npy"))
    return paths


def test_a_scan_is_given_as_object_centroids_and_that_is_said(model_pt, scans):
    t0 = time.perf_counter()
    r = run_cli("register", *scans, "--method", "difficp", "--checkpoint", str(model_pt / "model.pt"), "--json")
    assert r.returncode == 0, r.stderr
    assert time.perf_counter() - t0 < 90
    assert "difficp was trained on street_sim@10 (object centroids, simulated; 16 nodes a cloud)" in r.stderr
    for line in ("000000.npy: 41,", "000010.npy: 40,"):
        said = next(x for x in r.stderr.splitlines() if line in x)
        assert "object centroids (geometry-only" in said and "-> a random 16 of them" in said
    assert "registering 16 onto 16 nodes with difficp" in r.stderr
    T = np.asarray(json.loads(r.stdout)["T_tgt_src"])
    assert np.isfinite(T).all() and np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-4)


def test_a_model_pt_without_its_training_data_is_not_given_a_scan(model_pt, scans, capsys):
    from bench.cli import main

    assert main(["register", *scans, "--method", "difficp", "--checkpoint", str(model_pt / "old.pt")]) == 2
    err = capsys.readouterr().err
    assert "records no training data" in err and "41,556" in err and f"at most {SCAN_ABOVE:,} points" in err


def test_object_level_clouds_get_the_training_node_count(model_pt, capsys, tmp_path):
    from bench.cli import main

    rng = np.random.default_rng(1)
    src = rng.uniform(-20, 20, (9, 3))
    np.save(tmp_path / "a.npy", src)
    np.save(tmp_path / "b.npy", src + [1.0, 0.0, 0.0])
    assert main(["register", str(tmp_path / "a.npy"), str(tmp_path / "b.npy"), "--method", "difficp",
                 "--checkpoint", str(model_pt / "model.pt")]) == 0
    err = capsys.readouterr().err
    assert "a.npy: 9 centroids taken as given -> 16 nodes (repeat: 7 more)" in err


def test_a_points_model_gets_as_many_points_as_it_trained_on():
    from bench.data.synthetic import DEFAULTS, make_split

    ps = make_split({**DEFAULTS, "num_points": 24}, 2, 0, "train")
    rec = training_record("synthetic", ps)
    assert rec["clouds"] == "points" and rec["nodes"] == 24 and rec["features"] == 0
    cloud = np.random.default_rng(0).normal(size=(SCAN_ABOVE * 2, 3))
    p = prepare(rec, cloud, "scan.ply")
    assert p.points.shape == (24, 3) and bool(p.mask.all()) and p.feat is None
    assert p.said == f"{SCAN_ABOVE * 2:,} points taken as given -> a random 24 of them"
    assert any(np.allclose(p.points[0], c) for c in cloud)  # a subset of the cloud's own points
    assert np.array_equal(prepare(rec, cloud, "scan.ply").points, p.points)  # seeded


def test_a_model_that_reads_semantic_classes_is_refused_a_raw_cloud():
    rec = training_record("kitti_objects@1.6", _object_set(classes=("car", "pole")))
    assert rec["clouds"] == "objects" and rec["features"] == 2 and rec["classes"] == ["car", "pole"]
    with pytest.raises(BenchError, match="reads the semantic classes car, pole as node features"):
        prepare(rec, np.zeros((10, 3)), "a.ply", features=True)
    geometry = training_record("kitti_objects@1.6", _object_set(classes=("object",)))
    p = prepare(geometry, np.random.default_rng(0).normal(size=(10, 3)), "a.ply", features=True)
    assert p.feat.shape == (N, 1) and bool((p.feat == 1).all())  # the geometry-only one-hot: every node an object
