"""The teachers' numpy scan path (``bench.icp.scan``: what ``bench register`` runs for p2p_icp, p2l_icp and g_icp
on a scan pair, without torch) equals their torch scan path (``TeacherMethod.register`` -> ``_register_large`` ->
``run_icp``, what ``bench run`` runs) on the real pairs, and meets the known answers the other tests hold the
teachers and peers to on them (tests/test_cli.py, tests/test_user_edges.py)."""
from __future__ import annotations

import numpy as np
import pytest

from bench.api import Method
from bench.config import method_config
from bench.factory import create

TEACHERS = ("p2p_icp", "p2l_icp", "g_icp")


def _err(T, G):
    """Translation (m) and rotation (degrees) error of ``T`` against ``G``."""
    d = np.linalg.inv(G) @ T
    return float(np.linalg.norm(d[:3, 3])), float(np.degrees(np.arccos(np.clip((np.trace(d[:3, :3]) - 1) / 2, -1, 1))))


def _pair(data, which):
    from bench.data import semantickitti as sk
    from bench.io import read_cloud

    if which == "small_gicp_outdoor":
        d = data / "pairs" / "small_gicp_outdoor"
        return read_cloud(d / "source.ply"), read_cloud(d / "target.ply"), np.loadtxt(d / "T_target_source.txt")
    if which == "3dmatch_demo":
        d = data / "pairs" / "3dmatch_demo"
        return (np.load(d / "src.npy").astype(np.float64), np.load(d / "ref.npy").astype(np.float64),
                np.load(d / "gt.npy"))
    seq = data / "semantickitti" / "sequences" / "00"
    poses, Tr = sk.read_poses(seq / "poses.txt"), sk.read_calib(seq / "calib.txt")
    if which == "kitti_00_2_to_0":  # the full scans of tests/test_cli.py
        return (read_cloud(seq / "velodyne" / "000002.bin"), read_cloud(seq / "velodyne" / "000000.bin"),
                np.asarray(sk.relative_transform(poses[0], poses[2], Tr)))
    # kitti_00_0_to_2_every_3rd: tests/test_user_edges.py's (every 3rd point, still a scan)
    return (sk.read_bin(seq / "velodyne" / "000000.bin")[::3, :3].astype(np.float64),
            sk.read_bin(seq / "velodyne" / "000002.bin")[::3, :3].astype(np.float64),
            np.asarray(sk.relative_transform(poses[2], poses[0], Tr)))


#: (translation m, rotation degrees) the other tests require on the pair, per method; None: no known answer
#: (3dmatch_demo's pair is 17.8 degrees and 40 % overlap apart: ICP from the identity does not reach it)
KNOWN = {
    "small_gicp_outdoor": {"g_icp": (0.05, 0.6), "p2p_icp": (0.1, 1.0), "p2l_icp": (0.1, 1.0)},
    "kitti_00_0_to_2_every_3rd": {t: (0.15, 0.3) for t in TEACHERS},
    "kitti_00_2_to_0": {t: (0.2, 1.0) for t in TEACHERS},
    "3dmatch_demo": None,
}


@pytest.mark.parametrize("which", [
    "small_gicp_outdoor",
    "kitti_00_0_to_2_every_3rd",
    pytest.param("kitti_00_2_to_0", marks=pytest.mark.slow),
    pytest.param("3dmatch_demo", marks=pytest.mark.slow),
])
def test_numpy_scan_path_equals_the_torch_scan_path_on_real_pairs(shared_data, which):
    src, tgt, T_gt = _pair(shared_data, which)
    for name in TEACHERS:
        m = create(name, **method_config(name))
        assert m.prep.is_large(len(src), len(tgt))  # the scan path, both ways
        T_np, ok_np = m.register_pair(src, tgt, which)  # numpy (bench register)
        T_torch, ok_torch = Method.register_pair(m, src, tgt, which)  # one float64 batch through register (torch)
        assert ok_np and ok_torch, name
        assert np.abs(T_np[:3, :3] - T_torch[:3, :3]).max() < 1e-6, (name, T_np, T_torch)
        assert np.abs(T_np[:3, 3] - T_torch[:3, 3]).max() < 1e-6, (name, T_np, T_torch)
        assert np.array_equal(T_np[3], [0, 0, 0, 1])
        if KNOWN[which] is not None:
            t_err, r_err = _err(T_np, T_gt)
            t_max, r_max = KNOWN[which][name]
            assert t_err < t_max and r_err < r_max, (name, t_err, r_err)


def test_numpy_scan_path_takes_the_same_iterations_and_fallback_as_run_icp(shared_data):
    """Step for step: the iterations run and the degeneracy flag of ``run_icp`` on the same prepared clouds (the
    teachers and the icp_one_step floor, a TeacherMethod too); and
    point-to-plane's stability fallback (a flat reference cloud runs as point-to-point) taken alike."""
    import torch

    from bench.api import PairBatch
    from bench.icp import run_icp
    from bench.icp.scan import register_scan

    src, tgt, _ = _pair(shared_data, "small_gicp_outdoor")
    early = []
    runs = [(name, "quick") for name in (*TEACHERS, "icp_one_step")]  # the floor: p2p_icp with one iteration
    runs.append(("g_icp", "paper"))  # 30 iterations at most, not bench register's quick 10
    for name, preset in runs:
        m = create(name, **method_config(name, preset))
        s, t = m._downsample(src), m._downsample(tgt)
        T, ok, it = register_scan(s, t, m.scan_config())
        tr = run_icp(PairBatch(src=torch.as_tensor(s)[None], tgt=torch.as_tensor(t)[None]), m.scan_config())
        assert it == int(tr.iterations[0]), (name, it, tr.iterations)
        assert ok == (not bool(tr.degenerate[0]))
        assert np.abs(T - tr.T_final[0].numpy()).max() < 1e-9
        early.append(it < m.cfg.max_iterations)
    assert any(early)  # the relative stopping rule ended a run (not only max_iterations)
    # a flat scan: unstable under point-to-plane (p2l_stability), so both run point-to-point
    g = np.random.default_rng(0)
    flat = np.c_[g.uniform(-20, 20, (8000, 2)), 0.01 * g.standard_normal(8000)]
    bump = flat + [0.3, -0.2, 0.0]
    m = create("p2l_icp", **method_config("p2l_icp"))
    T_np, ok_np = m.register_pair(bump, flat)
    T_torch, ok_torch = Method.register_pair(m, bump, flat)
    assert ok_np == ok_torch and np.abs(T_np - T_torch).max() < 1e-6


@pytest.mark.parametrize("bad", ["nan", "line"])
def test_a_scan_the_teacher_cannot_take_is_not_registered_either_way(bad):
    x = np.linspace(0, 100, 6000)[:, None] * [1.0, 2.0, 3.0]  # collinear: refused after downsampling
    if bad == "nan":
        x = np.random.default_rng(1).uniform(-10, 10, (6000, 3))
        x[17, 1] = np.nan
    y = np.random.default_rng(2).uniform(-10, 10, (6000, 3))
    for name in TEACHERS:
        m = create(name, **method_config(name))
        T_np, ok_np = m.register_pair(x, y)
        T_torch, ok_torch = Method.register_pair(m, x, y)
        assert not ok_np and not ok_torch and np.array_equal(T_np, np.eye(4)) and np.array_equal(T_torch, np.eye(4))


def test_the_numpy_scan_path_copies_the_torch_constants():
    from bench.geometry.alignment import DEGENERATE_RATIO
    from bench.icp import scan, steps

    assert scan.SOLVE_RATIO == steps.SOLVE_RATIO and scan.DEGENERATE_RATIO == DEGENERATE_RATIO
