"""Frame protocols of the centroid datasets (issue 12 item 1): sensor (realistic, the
default), aligned (ground truth the identity), bounded perturbations, named protocols."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from bench.api import BenchError
from bench.cache import config_hash
from bench.config import data_config
from bench.data import centroid_pairs as cp
from bench.data import street_sim as ss
from bench.data.objects import Objects

SMALL = {"sizes": {"train": 3, "val": 2, "test": 6}, "pairs_per_street": 6, "bands": {"1.6": [1.0, 2.2], "11.3": None, "24": None}}
ROOT = Path(__file__).resolve().parents[2] / "shared" / "data" / "semantickitti"


def _angle_deg(R: np.ndarray) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(R) - 1) / 2))))


def _sim(tmp_path, **over):
    cfg = {**data_config("street_sim", "quick"), **SMALL, "fixed_nodes": {"n": 64, "mode": "mask"}, **over}
    return ss.build(cfg, seed=0, cache_dir=tmp_path, progress=False)


def test_default_is_realistic_names_and_cache_keys_unchanged(tmp_path):
    cfg = data_config("street_sim", "quick")
    assert cfg["frame"] == "sensor" and cfg["perturb"] is None and cfg["frame_protocol"] is None
    proto = cp.frame_protocol(cfg, "street_sim")
    assert proto.is_realistic and proto.label() == "realistic"
    # the config as it was before the frame options and object_points (off by default) existed
    old = {k: v for k, v in cfg.items() if k not in ("frame", "perturb", "frame_protocol", "object_points")}
    assert cfg["object_points"] in (0, None)
    assert config_hash(cp.hash_cfg(cfg, proto)) == config_hash(old)  # caches built before the options stay valid
    named = cp.frame_protocol({**cfg, "frame_protocol": "realistic"}, "street_sim")
    assert cp.hash_cfg(cfg, named) == cp.hash_cfg(cfg, proto)
    out = _sim(tmp_path)
    assert set(out) == {"street_sim@1.6"}
    meta = out["street_sim@1.6"].test.meta
    assert meta["frame"] == "sensor" and meta["frame_protocol"] == "realistic" and meta["perturb"] is None
    # the realistic protocol is the sensor frame: the ground truth is far from the identity at 1.6 m
    assert (out["street_sim@1.6"].test.T_gt[:, :3, 3].norm(dim=1) > 0.9).all()


def test_aligned_frame_gives_identity_ground_truth(tmp_path):
    sensor = _sim(tmp_path)["street_sim@1.6"].test
    aligned = _sim(tmp_path, frame="aligned")
    assert set(aligned) == {"street_sim-aligned@1.6"}
    al = aligned["street_sim-aligned@1.6"].test
    assert al.meta["frame"] == "aligned" and al.meta["frame_protocol"] == "aligned"
    assert torch.allclose(al.T_gt, torch.eye(4).expand_as(al.T_gt))
    # the same pairs: the aligned source is the sensor-frame source moved by the sensor-frame ground truth,
    # the target untouched, the ground-truth correspondences the same
    moved = sensor.src.double() @ sensor.T_gt[:, :3, :3].double().transpose(1, 2) + sensor.T_gt[:, None, :3, 3].double()
    assert torch.allclose(al.src.double()[al.src_mask], moved[sensor.src_mask], atol=1e-4)
    assert torch.equal(al.tgt, sensor.tgt) and torch.equal(al.adj_gt, sensor.adj_gt)


def test_perturbation_bounds_respected_and_ground_truth_follows(tmp_path):
    R_max, t_max = 7.0, 1.5
    out = _sim(tmp_path, frame="aligned", perturb={"rotation_deg": R_max, "translation_m": t_max})
    (name, splits), = out.items()
    assert name == "street_sim-aligned+perturb@1.6"
    ps = splits.test
    assert ps.meta["perturb"] == {"rotation_deg": R_max, "translation_m": t_max, "yaw_only": False}
    sensor = _sim(tmp_path)["street_sim@1.6"].test
    angles, shifts = [], []
    for k in range(len(ps)):
        D = np.linalg.inv(ps.T_gt[k].double().numpy())  # aligned: T_gt = D^-1
        angles.append(_angle_deg(D[:3, :3]))
        shifts.append(np.linalg.norm(D[:3, 3]))
        # T_gt still maps the (perturbed) source onto the sensor pair's moved source
        T = ps.T_gt[k].double().numpy()
        s = ps.src[k][ps.src_mask[k]].double().numpy()
        S = sensor.T_gt[k].double().numpy()
        s0 = sensor.src[k][sensor.src_mask[k]].double().numpy()
        assert np.allclose(s @ T[:3, :3].T + T[:3, 3], s0 @ S[:3, :3].T + S[:3, 3], atol=1e-3)
    assert max(angles) <= R_max + 1e-4 and max(shifts) <= t_max + 1e-4
    assert min(angles) > 0 and np.mean(angles) > 0.2 * R_max and np.mean(shifts) > 0.2 * t_max


def test_random_perturbation_known_bounds_and_yaw():
    rng = np.random.default_rng(0)
    Ts = [cp.random_perturbation(rng, 20.0, 3.0) for _ in range(500)]
    ang = np.array([_angle_deg(T[:3, :3]) for T in Ts])
    sh = np.array([np.linalg.norm(T[:3, 3]) for T in Ts])
    assert ang.max() <= 20.0 + 1e-6 and ang.max() > 18.0 and sh.max() <= 3.0 + 1e-9 and sh.max() > 2.8
    for T in Ts[:20]:
        assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12) and np.linalg.det(T[:3, :3]) > 0
    yaw = cp.random_perturbation(rng, 30.0, 0.0, yaw_only=True)
    assert np.allclose(yaw[2, :3], [0, 0, 1]) and np.allclose(yaw[:3, 3], 0)
    # a sensor-frame pair perturbed: T_gt becomes T D^-1, the target never moves
    src = Objects(rng.normal(size=(5, 3)), np.zeros(5, np.int32), np.ones(5, np.int32))
    T = cp.random_perturbation(rng, 40.0, 5.0)
    pair = cp.CentroidPair(src, src, T, "x")
    out = cp.reframe(pair, cp.FrameProtocol("sensor", 10.0, 1.0), np.random.default_rng(1))
    D = cp.random_perturbation(np.random.default_rng(1), 10.0, 1.0)
    assert np.allclose(out.T_tgt_src, T @ np.linalg.inv(D)) and out.tgt is pair.tgt
    back = out.src.centroids @ out.T_tgt_src[:3, :3].T + out.T_tgt_src[:3, 3]
    assert np.allclose(back, src.centroids @ T[:3, :3].T + T[:3, 3])


def test_named_paper_protocol_is_named_everywhere(tmp_path):
    out = _sim(tmp_path, frame_protocol="paper")
    (name, splits), = out.items()
    assert name == "street_sim-paper@1.6"
    meta = splits.test.meta
    assert meta["frame_protocol"] == "paper" and meta["description"].startswith("paper: ")
    assert meta["frame"] == cp.NAMED_PROTOCOLS["paper"].frame


@pytest.mark.parametrize("over, field", [
    ({"frame": "world"}, "frame must be one of sensor, aligned"),
    ({"perturb": 5}, "perturb must be null or a mapping"),
    ({"perturb": {"rotation_deg": -1}}, "perturb.rotation_deg must be a number"),
    ({"perturb": {"rotation_deg": 10, "translation": 1}}, "perturb.translation is not a perturbation setting"),
    ({"perturb": {"translation_m": "2"}}, "perturb.translation_m must be a number"),
    ({"perturb": {"yaw_only": "yes"}}, "perturb.yaw_only must be true or false"),
    ({"frame_protocol": "nope"}, "frame_protocol must be one of realistic, paper"),
    ({"frame_protocol": "paper", "frame": "aligned"}, "frame_protocol: paper sets the frame"),
])
def test_bad_frame_settings_name_the_field(tmp_path, over, field):
    with pytest.raises(BenchError, match="data street_sim: " + field.replace(".", r"\.")):
        _sim(tmp_path, **over)


@pytest.mark.skipif(not (ROOT / "sequences" / "00").is_dir(), reason="shared SemanticKITTI test data absent")
def test_kitti_aligned_frame_on_real_scans(tmp_path):
    from bench.data import kitti_objects as ko

    base = {**data_config("kitti_objects", "quick"), "root": str(ROOT), "sequences": ["00"], "split": "all",
            "geometry_only": True, "bands": {"1.6": [1.0, 2.2]}, "max_pairs": {"test": 4}}
    sensor = ko.build(base, 0, tmp_path, progress=False)["kitti_objects@1.6"].test
    al = ko.build({**base, "frame": "aligned"}, 0, tmp_path, progress=False)["kitti_objects-aligned@1.6"].test
    assert len(al) == len(sensor) > 0 and al.ids == sensor.ids
    assert torch.allclose(al.T_gt, torch.eye(4).expand_as(al.T_gt))
    assert al.meta["frame"] == "aligned" and sensor.meta["frame"] == "sensor"
    moved = sensor.src.double() @ sensor.T_gt[:, :3, :3].double().transpose(1, 2) + sensor.T_gt[:, None, :3, 3].double()
    assert torch.allclose(al.src.double(), moved, atol=1e-3)
    with pytest.raises(BenchError, match="data kitti_objects: frame must be one of"):
        ko.build({**base, "frame": "camera"}, 0, tmp_path, progress=False)
