"""SemanticKITTI reader on the real scans in ../shared/data, and on broken copies."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from bench.api import InputError
from bench.data import semantickitti as sk

ROOT = Path(__file__).resolve().parents[2] / "shared" / "data" / "semantickitti"
needs_data = pytest.mark.skipif(not (ROOT / "sequences" / "00").is_dir(), reason="shared SemanticKITTI test data absent")


@needs_data
def test_reads_real_scan_and_labels():
    seq = sk.Sequence(ROOT, "00")
    assert seq.frames == list(range(31))
    scan = seq.read(0)
    assert scan.points.dtype == np.float32 and scan.points.shape[1] == 4
    assert 100_000 < scan.points.shape[0] < 150_000
    assert scan.labels is not None and scan.labels.shape[0] == scan.points.shape[0]
    classes = set(np.unique(scan.labels).tolist())
    assert {40, 50, 70, 80}.issubset(classes)  # road, building, vegetation, pole
    assert seq.read(5).labels is None  # unlabelled frame: points only


@needs_data
def test_relative_transform_convention():
    seq = sk.Sequence(ROOT, "00")
    T02 = seq.T(0, 2)
    # the car drives forward (+x in the Velodyne frame) about 1.4 m between frames 0 and 2
    assert 1.2 < T02[0, 3] < 1.6 and abs(T02[1, 3]) < 0.1
    np.testing.assert_allclose(seq.T(2, 0), np.linalg.inv(T02), atol=1e-9)
    np.testing.assert_allclose(seq.T(0, 1) @ seq.T(1, 2), T02, atol=1e-9)


def _copy_seq(tmp_path: Path, frames=(0, 1)) -> Path:
    src = ROOT / "sequences" / "00"
    dst = tmp_path / "sequences" / "00"
    (dst / "velodyne").mkdir(parents=True)
    (dst / "labels").mkdir()
    for f in frames:
        shutil.copy(src / "velodyne" / f"{f:06d}.bin", dst / "velodyne")
        shutil.copy(src / "labels" / f"{f:06d}.label", dst / "labels")
    shutil.copy(src / "poses.txt", dst)
    shutil.copy(src / "calib.txt", dst)
    return tmp_path


@needs_data
def test_truncated_bin_named(tmp_path):
    root = _copy_seq(tmp_path)
    p = root / "sequences" / "00" / "velodyne" / "000001.bin"
    p.write_bytes(p.read_bytes()[:-6])
    with pytest.raises(InputError, match="000001.bin.*multiple of 16"):
        sk.Sequence(root, "00").read(1)


@needs_data
def test_label_count_mismatch_named(tmp_path):
    root = _copy_seq(tmp_path)
    p = root / "sequences" / "00" / "labels" / "000000.label"
    p.write_bytes(p.read_bytes()[:-40])
    with pytest.raises(InputError, match="000000.label.*labels for a scan of"):
        sk.Sequence(root, "00").read(0)


@needs_data
def test_missing_calibration_and_pose_named(tmp_path):
    root = _copy_seq(tmp_path)
    d = root / "sequences" / "00"
    (d / "calib.txt").write_text("P0: 1 0 0 0 0 1 0 0 0 0 1 0\n")
    with pytest.raises(InputError, match="calib.txt.*Tr"):
        sk.Sequence(root, "00").T(0, 1)
    (d / "calib.txt").unlink()
    with pytest.raises(InputError, match="calib.txt.*not found"):
        sk.Sequence(root, "00").T(0, 1)
    shutil.copy(ROOT / "sequences" / "00" / "calib.txt", d)
    (d / "poses.txt").write_text("\n".join((ROOT / "sequences" / "00" / "poses.txt").read_text().splitlines()[:1]))
    with pytest.raises(InputError, match="poses.txt.*no pose for frame 1"):
        sk.Sequence(root, "00").T(0, 1)


def test_missing_folder_named(tmp_path):
    with pytest.raises(InputError, match="velodyne"):
        sk.Sequence(tmp_path, "03")
