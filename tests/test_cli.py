"""The CLI through a subprocess, as a user runs it, bad inputs included."""
import json

import numpy as np
import pytest

from bench.metrics import rre_deg, rte_m
from conftest import run_cli

import torch

SMALL = ["datasets=[synthetic]", "+data_overrides.synthetic.sizes={train: 2, val: 2, test: 4}", "+data_overrides.synthetic.num_points=16",
         "progress=false"]


def _err_T(T_est, T_ref):
    a = torch.as_tensor(np.asarray(T_est))[None]
    b = torch.as_tensor(np.asarray(T_ref))[None]
    return rte_m(a, b).item(), rre_deg(a, b).item()


@pytest.mark.slow  # make test-slow (CI); the default run stays under 5 minutes
def test_run_prints_one_json_line_and_report(tmp_path):
    r = run_cli("run", "methods=[identity,o3d_p2p]", f"workdir={tmp_path}", *SMALL, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    line = r.stdout.strip().splitlines()[-1]
    out = json.loads(line)
    assert set(out) == {"suite_run_id", "results"}
    assert set(out["results"]) == {"identity", "o3d_p2p"} and "gt/rte_m" in out["results"]["o3d_p2p"]["synthetic"]
    assert "mlflow.db" in r.stderr  # says where the store is
    rep = run_cli("report", "--out", str(tmp_path / "rep"), cwd=tmp_path)
    assert rep.returncode == 0, rep.stderr
    md = (tmp_path / "rep" / "suite.md").read_text()
    assert out["suite_run_id"] in md and "| o3d_p2p |" in md and "RTE < 2 m and RRE < 0.6 deg" in md
    for png in ("rte_rre_boxes.png", "recall_curves.png"):  # per-pair distributions, not mean bars
        assert (tmp_path / "rep" / png).stat().st_size > 1000


def test_list_shows_every_method_with_kind():
    r = run_cli("list")
    assert r.returncode == 0
    rows = dict(line.split()[:2] for line in r.stdout.strip().splitlines())
    assert rows["identity"] == "floor" and rows["o3d_gicp"] == "classical"


@pytest.mark.parametrize("args, message", [
    (["run", "methods=[o3d_gcip]"], "Did you mean 'o3d_gicp'"),
    (["run", "nonsense_key=3"], "Could not override 'nonsense_key'"),
    (["run", "datasets=[nope]"], "unknown dataset"),
])
def test_run_user_mistakes_exit_2_without_traceback(tmp_path, args, message):
    r = run_cli(*args, f"workdir={tmp_path}", cwd=tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert message in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "mlflow.db").exists()


def test_register_small_gicp_outdoor_pair(shared_data):
    d = shared_data / "pairs" / "small_gicp_outdoor"
    r = run_cli("register", str(d / "source.ply"), str(d / "target.ply"), "--method", "o3d_gicp", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert set(out) >= {"T_tgt_src", "seconds"}
    T_ref = np.loadtxt(d / "T_target_source.txt")
    t_err, r_err = _err_T(out["T_tgt_src"], T_ref)
    assert t_err < 0.05 and r_err < 0.5


def test_register_times_the_registration_apart_from_its_start_up(shared_data):
    """g_icp's first call in a process loads Open3D and its compiled kernels (seconds; issue 29 item 12): that goes
    to ``startup_seconds``, after an untimed warm-up on a subset; ``seconds`` is the registration's own."""
    d = shared_data / "pairs" / "small_gicp_outdoor"
    r = run_cli("register", str(d / "source.ply"), str(d / "target.ply"), "--method", "g_icp", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert 0 < out["seconds"] < out["startup_seconds"] < out["wall_seconds"], out
    assert "untimed warm-up on 6,000 and 6,000" in r.stderr
    t_err, r_err = _err_T(out["T_tgt_src"], np.loadtxt(d / "T_target_source.txt"))
    assert t_err < 0.05 and r_err < 0.6


def test_the_warm_up_pair_is_a_seeded_subset_on_the_same_path():
    import torch

    from bench.api import PairBatch
    from bench.cli.register import SCAN_POINTS, WARM_SCAN, WARM_SMALL, warm_up_batch

    g = torch.Generator().manual_seed(1)
    nodes = PairBatch(src=torch.rand(1, 16, 3, generator=g), tgt=torch.rand(1, 20, 3, generator=g),
                      src_mask=torch.ones(1, 16, dtype=torch.bool), tgt_mask=torch.ones(1, 20, dtype=torch.bool))
    assert warm_up_batch(nodes) is nodes  # a learned model's nodes: the pair itself
    scan = PairBatch(src=torch.rand(1, SCAN_POINTS + 2000, 3, generator=g), tgt=torch.rand(1, 900, 3, generator=g),
                     src_feat=torch.rand(1, SCAN_POINTS + 2000, 4, generator=g))
    w = warm_up_batch(scan)
    assert w.src.shape[1] == WARM_SCAN and w.tgt.shape[1] == 900 and w.src_feat.shape[1] == WARM_SCAN
    i = (scan.src[0, :, None] == w.src[0, None]).all(-1).nonzero()[:, 0]  # the subset's rows, in the pair's order
    assert torch.equal(scan.src_feat[0, i], w.src_feat[0]) and bool((i.diff() > 0).all())
    assert torch.equal(warm_up_batch(scan).src, w.src)  # seeded
    small = PairBatch(src=torch.rand(1, 1000, 3, generator=g), tgt=torch.rand(1, 1200, 3, generator=g))
    assert warm_up_batch(small).src.shape[1] == warm_up_batch(small).tgt.shape[1] == WARM_SMALL


def _kitti_T(seq, i, j):
    lines = (seq / "poses.txt").read_text().split("\n")
    P = [np.vstack([np.array(l.split(), float).reshape(3, 4), [0, 0, 0, 1]]) for l in lines if l.strip()]
    calib = {l.split(":")[0]: l.split(":")[1] for l in (seq / "calib.txt").read_text().splitlines() if ":" in l}
    Tr = np.vstack([np.array(calib["Tr"].split(), float).reshape(3, 4), [0, 0, 0, 1]])
    return np.linalg.inv(Tr) @ np.linalg.inv(P[i]) @ P[j] @ Tr


def test_register_full_kitti_scans_1_6_m_apart(shared_data):
    seq = shared_data / "semantickitti" / "sequences" / "00"
    r = run_cli("register", str(seq / "velodyne" / "000002.bin"), str(seq / "velodyne" / "000000.bin"),
                "--method", "o3d_gicp", "--json")
    assert r.returncode == 0, r.stderr
    T_ref = _kitti_T(seq, 0, 2)  # maps scan 2 (source) into scan 0 (target)
    assert np.linalg.norm(T_ref[:3, 3]) > 1.0
    t_err, r_err = _err_T(json.loads(r.stdout)["T_tgt_src"], T_ref)
    assert t_err < 0.2 and r_err < 1.0


@pytest.mark.slow  # make test-slow (CI); the default run stays under 5 minutes
def test_register_bad_inputs(tmp_path, shared_data):
    good = shared_data / "pairs" / "small_gicp_outdoor" / "target.ply"
    trunc = tmp_path / "trunc.bin"
    trunc.write_bytes((shared_data / "semantickitti/sequences/00/velodyne/000000.bin").read_bytes()[:1001])
    nan = tmp_path / "nan.xyz"
    nan.write_text("0 0 0\n1 nan 2\n3 4 5\n")
    line = tmp_path / "line.xyz"
    line.write_text("\n".join(f"{i} {2 * i} {3 * i}" for i in range(10)))
    empty = tmp_path / "empty.npy"
    np.save(empty, np.zeros((0, 3)))
    cases = [
        (trunc, "trunc.bin"), (nan, "nan"), (line, "collinear"), (empty, "empty"),
        (tmp_path / "missing.ply", "missing.ply"), (tmp_path / "x.abc", "x.abc"),
    ]
    (tmp_path / "x.abc").write_text("1 2 3")
    for path, message in cases:
        r = run_cli("register", str(path), str(good), "--method", "o3d_p2p")
        assert r.returncode == 2, (path, r.stderr)
        assert message.lower() in r.stderr.lower() and "Traceback" not in r.stderr, (path, r.stderr)
    r = run_cli("register", str(good), str(good), "--method", "nope")
    assert r.returncode == 2 and "unknown method" in r.stderr


def test_trained_cell_model_registers_from_the_cli_as_in_the_suite(tmp_path):
    """`bench run` saves each trained cell's model.pt; `bench register --checkpoint` with it
    reproduces the suite's own result on a test pair."""
    import pandas as pd

    from bench.config import compose
    from bench.data import synthetic
    from bench.runner import run
    from bench.tracking import Tracker, default_uri

    m = "naricp_p2pv2_plus"
    tiny = [f"+method_overrides.{m}.steps=3", f"+method_overrides.{m}.hidden=8",
            f"+method_overrides.{m}.max_iterations=2", f"+method_overrides.{m}.batch_size=2"]
    cfg = compose([f"workdir={tmp_path}", f"methods=[{m}]", *SMALL, *tiny])
    out = run(cfg)
    tr = Tracker(default_uri(tmp_path), "bench", tmp_path)
    (cell,) = tr.cells(out["suite_run_id"])[f"{m}|synthetic"]
    model = tr.client.download_artifacts(cell.run_id, "model.pt", str(tmp_path / "dl"))
    pairs = pd.DataFrame(tr.load_table(cell.run_id, "pairs.csv"))
    data_cfg = {**cfg.data_overrides.synthetic}
    from bench.config import data_config

    test = synthetic.build(data_config("synthetic", "quick", data_cfg), 0, tmp_path / ".bench" / "cache",
                           progress=False)["synthetic"].test
    np.save(tmp_path / "s.npy", test.src[0].double().numpy())
    np.save(tmp_path / "t.npy", test.tgt[0].double().numpy())
    r = run_cli("register", str(tmp_path / "s.npy"), str(tmp_path / "t.npy"), "--method", m, "--checkpoint", model,
                "--json")
    assert r.returncode == 0, r.stderr
    t_err, _ = _err_T(json.loads(r.stdout)["T_tgt_src"], test.T_gt[0].double().numpy())
    assert t_err == pytest.approx(pairs["gt/rte_m"].iloc[0], abs=1e-3)
    r = run_cli("register", str(tmp_path / "s.npy"), str(tmp_path / "t.npy"), "--method", m)
    assert r.returncode == 2 and "--checkpoint" in r.stderr


def test_run_help_puts_the_projects_own_page_before_hydras(tmp_path):
    r = run_cli("run", "--help", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    text = r.stdout
    assert text.startswith("bench run [KEY=VALUE ...]: one suite")
    five = text.index("== Five commands to start with ==")
    for command in ("bench run  ", "bench run experiment=algorithms", "bench report", "bench list", "bench register"):
        assert command in text[five:text.index("== What a suite")], command
    experiments = text.index("== Experiments (experiment=NAME) ==")
    hydra = text.index("== Hydra's page ==")
    assert five < experiments < hydra
    own = text[experiments:hydra]
    assert "  algorithms " in own and "Paper Tables I, III, VI, VII" in own and "naricp_claim" in own
    assert "preset: paper, quick" in text[hydra:] and "methods:" in text[hydra:]  # hydra's groups and config
    assert "${" not in text[:hydra] and "$APP_CONFIG_GROUPS" not in text  # every placeholder filled in
    assert not (tmp_path / "mlflow.db").exists()


_IMPORTS_OF_REGISTER = """
import sys
from bench.cli import main
main(sys.argv[1:])
print("MODULES", " ".join(sorted(m for m in sys.modules if m.split(".")[0] in
      ("torch", "mlflow", "hydra", "omegaconf", "numba", "scipy", "open3d", "dash", "plotly", "pandas",
       "matplotlib"))))
"""


def _register_imports(*args: str) -> set[str]:
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", _IMPORTS_OF_REGISTER, "register", *args], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    line = [x for x in r.stdout.splitlines() if x.startswith("MODULES")][-1]
    return {m.split(".")[0] for m in line.split()[1:]}


def test_register_with_a_classical_method_imports_no_torch_mlflow_or_hydra(shared_data):
    """Issue 28 item 4 (a fast CLI): an Open3D peer runs on numpy arrays (Method.register_pair), so neither torch nor
    the suite's machinery (mlflow, hydra) is imported, nor Open3D's web viewer (plotly, dash); nor do our teachers on
    a scan pair (their numpy scan path, bench.icp.scan; nor numba, whose first load costs more than their whole run,
    nor scipy: the searches use Open3D's k-d tree, already loaded to downsample).
    What is imported, not how long it takes."""
    d = shared_data / "pairs" / "small_gicp_outdoor"
    peer = _register_imports(str(d / "source.ply"), str(d / "target.ply"), "--method", "o3d_gicp", "--json")
    assert "open3d" in peer and not peer & {"torch", "mlflow", "hydra", "dash", "plotly", "pandas", "matplotlib"}, peer
    for name in ("p2p_icp", "p2l_icp", "g_icp"):
        teacher = _register_imports(str(d / "source.ply"), str(d / "target.ply"), "--method", name, "--json")
        assert "open3d" in teacher, (name, teacher)
        heavy = {"torch", "numba", "scipy", "mlflow", "hydra", "dash", "plotly", "pandas", "matplotlib"}
        assert not teacher & heavy, (name, teacher)


def test_register_json_reports_wall_seconds_from_the_process_start(shared_data):
    d = shared_data / "pairs" / "small_gicp_outdoor"
    r = run_cli("register", str(d / "source.ply"), str(d / "target.ply"), "--method", "o3d_p2p", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert 0 < out["seconds"] and out["wall_seconds"] >= out["startup_seconds"] + out["seconds"] - 0.02, out


def test_open3d_without_its_viewer_still_gives_the_viewer_on_first_use():
    import subprocess
    import sys

    code = ("import sys; from bench._open3d import load; o3d = load(); assert 'dash' not in sys.modules\n"
            "pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector([[0, 0, 0], [1, 0, 0], [0, 1, 0.]]))\n"
            "fig = o3d.visualization.get_plotly_fig([pc]); assert 'dash' in sys.modules and fig.data\n"
            "real = sys.modules['open3d.visualization.draw_plotly']\n"
            "assert o3d.visualization.get_plotly_fig is real.get_plotly_fig")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
