"""What a new user hits (one test per item of the issue; each failed before its fix):
plugins that run from their own package, a CLI that behaves like hydra's, failures that exit
non-zero, MLflow used the way its users expect."""
from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import installed_plugin, run_cli

TINY_DATA = ["datasets=[synthetic]", "+data_overrides.synthetic.sizes={train: 8, val: 2, test: 6}",
             "+data_overrides.synthetic.num_points=16", "progress=false"]


# ----------------------------------------------------------------------------- 1. plugins bring their config
@pytest.mark.slow
def test_1_an_installed_plugin_runs_with_its_own_yaml(tmp_path):
    env = installed_plugin(tmp_path)
    listed = run_cli("list", "--json", env=env)
    assert listed.returncode == 0, listed.stderr
    row = next(r for r in json.loads(listed.stdout) if r["name"] == "soft_match")
    assert row["kind"] == "learned" and row["target"] == "softmatch_pkg.soft_match:SoftMatch"
    r = run_cli("run", "methods=[identity,soft_match]", f"workdir={tmp_path}", *TINY_DATA,
                "+method_overrides.soft_match.steps=5", cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert "gt/rte_m" in out["results"]["soft_match"]["synthetic"]
    assert out["results"]["soft_match"]["synthetic"]["model/params"] > 0


# ----------------------------------------------------------------------------- 3. hydra's flags
def test_3_run_help_and_cfg_behave_like_hydra(tmp_path):
    h = run_cli("run", "--help", cwd=tmp_path)
    assert h.returncode == 0, h.stderr
    assert "experiment" in h.stdout and "benchmarks" in h.stdout and "preset" in h.stdout
    c = run_cli("run", "--cfg", "job", "experiment=benchmarks", cwd=tmp_path)
    assert c.returncode == 0, c.stderr
    assert "dcp" in c.stdout and "rr_protocol: paper" in c.stdout
    assert not (tmp_path / "mlflow.db").exists()


# ----------------------------------------------------------------------------- 4, 5, 6, 8: typed config
@pytest.mark.parametrize("args, message", [
    (["seed=abc"], "config key 'seed': expected an integer, got 'abc'"),
    (["seed="], "config key 'seed': expected an integer"),
    (["-m", "seed=a,b"], "config key 'seed': expected an integer, got 'a'"),
    (["progress=maybe"], "config key 'progress': expected true or false"),
    (["device=cuda"], "device=cuda"),
    (["-m", "seed=1,2", "methods=[foo]"], "unknown method 'foo'"),
])
def test_4_6_8_bad_values_are_one_line_and_rc_2_before_anything_runs(tmp_path, args, message, capfd, monkeypatch):
    if args == ["device=cuda"] and torch.cuda.is_available():
        pytest.skip("a GPU is here")
    if args == ["seed=abc"]:  # one through the console script, as a user runs it (its exit status included)
        r = run_cli("run", *args, f"workdir={tmp_path}", cwd=tmp_path)
        rc, out, err = r.returncode, r.stdout, r.stderr
    else:  # the rest through the same door in this process (bench.cli.main), without paying a start-up each
        from bench.cli import main

        monkeypatch.chdir(tmp_path)
        monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
        capfd.readouterr()
        rc = main(["run", *args, f"workdir={tmp_path}"])
        out, err = capfd.readouterr()
    assert rc == 2, (out, err)
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "mlflow.db").exists() and not (tmp_path / ".bench" / "multirun").exists()


def test_5_a_bare_method_name_is_one_method(tmp_path):
    from bench.config import compose
    from bench.schema import validate

    assert validate(compose(["methods=identity"]))["methods"] == ["identity"]


def _fault_cli(args, tmp_path, cfg):
    import os
    import subprocess
    import sys

    env = {**os.environ, "BENCH_FAULT_CFG": json.dumps(cfg)}
    env.pop("MLFLOW_TRACKING_URI", None)
    return subprocess.run([sys.executable, str(Path(__file__).resolve().parent / "_fault_methods.py"), *args],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)


@pytest.mark.slow  # make test-slow (CI); the default run stays under 5 minutes
def test_6_a_suite_whose_cells_all_failed_exits_non_zero_and_some_failed_says_so(tmp_path):
    diverges = {"toy_translation": {"steps": 4, "nan_at_step": 0}}
    bad = _fault_cli(["run", "methods=[toy_translation]", f"workdir={tmp_path / 'a'}", *TINY_DATA], tmp_path, diverges)
    assert bad.returncode == 1, bad.stderr
    some = _fault_cli(["run", "methods=[identity,toy_translation]", f"workdir={tmp_path / 'b'}", *TINY_DATA],
                      tmp_path, diverges)
    assert some.returncode == 0, some.stderr
    assert "1 of 2 cell(s) FAILED: toy_translation|synthetic" in some.stderr.strip().splitlines()[-1]
    assert json.loads(some.stdout.strip().splitlines()[-1])["failed_cells"] == ["toy_translation|synthetic"]


# ----------------------------------------------------------------------------- 7, 19: multirun
@pytest.mark.slow  # make test-slow (CI); the default run stays under 5 minutes
def test_7_19_multirun_stdout_is_json_only_and_suites_share_a_sweep_id(tmp_path):
    r = run_cli("run", "-m", "seed=1,2", "methods=[identity]", f"workdir={tmp_path}", *TINY_DATA, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 2 and all(json.loads(line)["suite_run_id"] for line in lines)
    assert "Launching" in r.stderr  # hydra's lines are still there, on stderr
    from bench.tracking import Tracker, default_uri

    tr = Tracker(default_uri(tmp_path), "bench", tmp_path)
    sweeps = {tr.get_suite(json.loads(line)["suite_run_id"]).data.tags.get("bench.sweep") for line in lines}
    assert len(sweeps) == 1 and None not in sweeps


# ----------------------------------------------------------------------------- 9: reading never writes
@pytest.mark.slow  # make test-slow (CI); the default run stays under 5 minutes
def test_9_report_errors_name_the_report_and_never_create_a_store(tmp_path):
    r = run_cli("report", cwd=tmp_path)
    assert r.returncode == 2 and "no tracking store" in r.stderr
    assert not (tmp_path / "mlflow.db").exists()
    run_cli("run", "methods=[identity]", f"workdir={tmp_path}", *TINY_DATA, cwd=tmp_path)
    r = run_cli("report", "--suite", "deadbeef", cwd=tmp_path)
    assert r.returncode == 2 and "bench report --suite deadbeef" in r.stderr and "resume" not in r.stderr


# ----------------------------------------------------------------------------- 10, 11: register
@pytest.mark.slow
def test_10_11_register_checks_its_preset_takes_settings_and_an_initial_guess(tmp_path):
    from bench import geometry as G

    g = torch.Generator().manual_seed(0)
    src = (torch.rand(40, 3, generator=g, dtype=torch.float64) * 2 - 1) * 20
    R = G.axis_angle_to_matrix(torch.tensor([[0.2, 1.0, 0.1]], dtype=torch.float64), torch.tensor([2.5]))[0]
    T = G.make_transform(R, torch.tensor([30.0, -4.0, 2.0], dtype=torch.float64))
    np.save(tmp_path / "s.npy", src.numpy())
    np.save(tmp_path / "t.npy", G.apply_transform(T, src).numpy())
    np.savetxt(tmp_path / "init.txt", T.numpy())
    s, t = str(tmp_path / "s.npy"), str(tmp_path / "t.npy")
    assert run_cli("register", s, t, "--method", "p2p_icp", "--preset", "papr").returncode == 2
    far = run_cli("register", s, t, "--method", "p2p_icp", "--json", "--set", "max_iterations=3")
    near = run_cli("register", s, t, "--method", "p2p_icp", "--json", "--init", str(tmp_path / "init.txt"))
    assert far.returncode == 0 and near.returncode == 0, (far.stderr, near.stderr)
    err = lambda r: float(np.abs(np.asarray(json.loads(r.stdout)["T_tgt_src"]) - T.numpy()).max())  # noqa: E731
    assert err(near) < 1e-6 < err(far)  # 143 deg from the identity is beyond ICP; from the guess it is exact
    assert "registering 40 onto 40 points with p2p_icp" in near.stderr  # says what it is doing before it starts
    bad = run_cli("register", s, t, "--method", "p2p_icp", "--set", "nonsense")
    assert bad.returncode == 2 and "key=value" in bad.stderr


def test_11_evaluation_progress_counts_pairs(tmp_path):
    from bench.config import compose
    from bench.runner import run

    import io
    import contextlib

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        run(compose(["methods=[identity]", f"workdir={tmp_path}", *TINY_DATA[:-1], "progress=true"]))
    assert "0/6 [" in err.getvalue() and "pair/s" in err.getvalue()  # 6 test pairs in one batch of 64: counted in pairs


# ----------------------------------------------------------------------------- 12: list
@pytest.mark.slow  # make test-slow (CI); the default run stays under 5 minutes
def test_12_list_shows_a_description_and_how_each_method_prepares():
    r = run_cli("list", "--json", "--prepares")
    rows = {row["name"]: row for row in json.loads(r.stdout)}
    assert rows["naricp_p2pv1"]["description"].startswith("NAR-P2Pv1")
    assert rows["o3d_gicp"]["prepares"].startswith("clouds over 5000 points")
    text = run_cli("list", "--prepares").stdout
    assert "prepares:" in text and "NAR-GICP+" in text


# ----------------------------------------------------------------------------- 14-18: MLflow as its users expect
def test_14_to_18_runs_tell_themselves_apart_and_fill_mlflows_panels(tmp_path):
    from bench.config import compose
    from bench.report import render
    from bench.runner import run
    from bench.tracking import Tracker, default_uri

    cfg = compose(["experiment=peers", "methods=[identity,o3d_p2p,constant_motion]", f"workdir={tmp_path}", *TINY_DATA])
    out = run(cfg)
    tr = Tracker(default_uri(tmp_path), "bench", tmp_path)
    suite = tr.get_suite(out["suite_run_id"])
    # 14; issue 29 item 10: the suite's own id in its name, so a second suite of the same config is told apart
    name = "peers: identity,o3d_p2p,constant_motion on synthetic, seed 0"
    assert suite.info.run_name == f"{name} ({suite.info.run_id[:8]})"
    summary = json.loads(Path(tr.client.download_artifacts(suite.info.run_id, "summary.json", str(tmp_path))).read_text())
    assert {"method", "dataset", "gt/rte_m"} <= set(summary["columns"]) and len(summary["data"]) == 3
    render(default_uri(tmp_path), out["suite_run_id"], tmp_path / "rep")
    assert "report/suite.md" in {a.path for a in tr.client.list_artifacts(suite.info.run_id, "report")}
    cells = tr.cells(out["suite_run_id"])
    for key, (cell,) in cells.items():
        run_ = tr.client.get_run(cell.run_id)
        tags = run_.data.tags
        assert tags["mlflow.source.git.commit"] == tags["bench.git_commit"] and tags["mlflow.user"]  # 15
        assert tags["mlflow.source.name"] == "bench run"
        contexts = {i.tags[0].value for i in run_.inputs.dataset_inputs}  # 16
        assert "test" in contexts and all(i.dataset.digest for i in run_.inputs.dataset_inputs)
        pairs = tr.load_table(cell.run_id, "pairs.csv")  # 18
        expect = "per pair" if key.startswith("o3d_p2p") else "batch / size"
        assert set(pairs["seconds_measured"]) == {expect}
    learned = tr.client.get_run(cells["constant_motion|synthetic"][0].run_id)
    assert {"train", "val", "test"} <= {i.tags[0].value for i in learned.inputs.dataset_inputs}
    model = tr.client.get_logged_model(learned.data.tags["bench.model_id"])  # 17
    assert model.source_run_id == learned.info.run_id and model.tags["bench.method"] == "constant_motion"


# ----------------------------------------------------------------------------- 20: no warning in training
def test_20_training_raises_no_requires_grad_warning(tmp_path):
    from bench.api import FitContext
    from bench.config import method_config
    from bench.data.synthetic import DEFAULTS, make_split
    from bench.registry import build

    cfg = dict(DEFAULTS, num_points=8)
    m = build("naricp_p2pv2_plus", method_config("naricp_p2pv2_plus", "quick",
                                                 {"hidden": 8, "steps": 2, "max_iterations": 2}))
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        m.fit(make_split(cfg, 4, 0, "train"), None, FitContext(progress=True, checkpoint_dir=str(tmp_path)))


# ----------------------------------------------------------------------------- 13: teachers on a real scan
def test_13_kdtree_search_equals_the_exact_scan_above_the_threshold():
    from bench import geometry as G

    g = torch.Generator().manual_seed(0)
    q = torch.rand(1, 1500, 3, generator=g, dtype=torch.float64) * 50
    r = torch.rand(1, 1400, 3, generator=g, dtype=torch.float64) * 50
    mask = torch.rand(1, 1400, generator=g) > 0.2
    assert G.use_kdtree(q, r)  # above KDTREE_ABOVE: the k-d tree path
    d, i = G.nearest_neighbor(q, r, ref_mask=mask)
    full = torch.cdist(q, r).square().masked_fill(~mask[:, None], float("inf"))
    assert torch.equal(i, full.argmin(-1)) and torch.allclose(d, full.min(-1).values, rtol=1e-12, atol=1e-9)
    dk, ik = G.knn(q, 5, ref=r, ref_mask=mask)
    assert torch.equal(ik, full.topk(5, largest=False).indices) and bool(mask[0, ik[0]].all())


@pytest.mark.parametrize("name, peer", [("p2p_icp", "o3d_p2p"), ("g_icp", "o3d_gicp")])
def test_13_teachers_register_a_real_scan_pair_as_the_open3d_peers_do(shared_data, name, peer):
    """A raw KITTI pair (every 3rd point: ~41k a scan, still a scan): prepared as the peers
    prepare it, the teachers agree with Open3D on the same prepared clouds (before: minutes of
    brute-force search over every point, and metres off)."""
    from bench import metrics as M
    from bench.api import PairBatch
    from bench.data import semantickitti as sk
    from bench.factory import create

    seq = shared_data / "semantickitti" / "sequences" / "00"
    poses, Tr = sk.read_poses(seq / "poses.txt"), sk.read_calib(seq / "calib.txt")
    src = torch.as_tensor(sk.read_bin(seq / "velodyne" / "000000.bin")[::3, :3], dtype=torch.float64)
    tgt = torch.as_tensor(sk.read_bin(seq / "velodyne" / "000002.bin")[::3, :3], dtype=torch.float64)
    gt = torch.as_tensor(sk.relative_transform(poses[2], poses[0], Tr))[None]
    batch = PairBatch(src=src[None], tgt=tgt[None])
    ours, theirs = create(name), create(peer)
    assert "voxels" in ours.prepares
    r = ours.register(batch)
    T, T_o3d = r.T_tgt_src, theirs.register(batch).T_tgt_src
    assert bool(r.ok[0]) and r.info["prepared_pairs"] == [0]
    assert float(M.rte_m(T, gt)[0]) < 0.15 and float(M.rre_deg(T, gt)[0]) < 0.3
    assert float(M.rte_m(T, gt)[0]) < float(M.rte_m(T_o3d, gt)[0]) + 0.05
