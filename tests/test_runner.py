"""The runner end to end into a temporary SQLite store, read back from MLflow."""

import pytest

from bench import registry
from bench.api import BenchError, Method, Registration
from bench.config import compose
from bench.factory import create
from bench.runner import run
from bench.tracking import Tracker, default_uri

SMALL = ["datasets=[synthetic]", "+data_overrides.synthetic.sizes={train: 4, val: 2, test: 6}", "+data_overrides.synthetic.num_points=24",
         "progress=false"]


def _cfg(tmp_path, *extra):
    return compose([f"workdir={tmp_path}", *SMALL, *extra])


def test_suite_end_to_end_and_read_back(tmp_path):
    out = run(_cfg(tmp_path, "methods=[identity,o3d_p2p]"))
    res = out["results"]
    assert res["o3d_p2p"]["synthetic"]["gt/rte_m"] < res["identity"]["synthetic"]["gt/rte_m"]
    tr = Tracker(default_uri(tmp_path), "bench", tmp_path)
    suite = tr.get_suite(out["suite_run_id"])
    assert suite.info.status == "FINISHED"
    assert suite.data.tags["bench.seed"] == "0" and "bench.version.torch" in suite.data.tags
    cells = tr.cells(out["suite_run_id"])
    assert set(cells) == {"identity|synthetic", "o3d_p2p|synthetic"}
    for key, (cell,) in cells.items():
        assert cell.status == "FINISHED"
        run_ = tr.client.get_run(cell.run_id)
        for name in ("gt/rte_m", "gt/rre_deg", "gt/rr", "gt/mse_x", "gt/f1", "gt/precision", "gt/recall",
                     "gt/balanced_acc", "time/s_per_pair", "model/params"):
            assert name in run_.data.metrics, (key, name)
        assert run_.data.params["method"] == key.split("|")[0]
        table = tr.load_table(cell.run_id, "pairs.csv")
        assert len(table) == 6 and {"id", "ok", "seconds", "gt/rte_m"} <= set(table.columns)
        assert run_.data.metrics["gt/rte_m"] == pytest.approx(table["gt/rte_m"].mean())


def test_same_seed_same_metrics(tmp_path):
    a = run(_cfg(tmp_path / "a", "methods=[o3d_gicp]"))["results"]
    b = run(_cfg(tmp_path / "b", "methods=[o3d_gicp]"))["results"]
    c = run(_cfg(tmp_path / "c", "methods=[o3d_gicp]", "seed=5"))["results"]
    strip = lambda r: {k: v for k, v in r["o3d_gicp"]["synthetic"].items() if not k.startswith("time/")}  # noqa: E731
    assert strip(a) == strip(b)
    assert strip(a) != strip(c)


def test_the_runner_owns_the_clock():
    """Methods leave ``Registration.seconds`` None; ``evaluate`` times each batch around ``register``
    and gives each pair its share, or the method's own per-pair times where it measured them."""
    import time

    import torch

    from bench import geometry as G
    from bench.data.synthetic import DEFAULTS, make_split
    from bench.runner.evaluate import evaluate

    class Slow(Method):
        def register(self, batch):
            time.sleep(0.02)
            return Registration(T_tgt_src=G.identity(batch.batch_size))

    class PerPair(Slow):
        def register(self, batch):
            return Registration(T_tgt_src=G.identity(batch.batch_size),
                                pair_seconds=torch.full((batch.batch_size,), 5.0, dtype=torch.float64))

    test = make_split(dict(DEFAULTS, num_points=8), 6, 0, "test")
    ev = evaluate(Slow(), test, batch_size=3, progress=False)
    assert ev.seconds >= 0.04 and ev.pair_seconds.shape == (6,) and bool((ev.pair_seconds >= 0.02 / 3).all())
    assert ev.info["timing"] == ["batch / size"] * 6
    ev = evaluate(PerPair(), test, batch_size=3, progress=False)
    assert ev.pair_seconds.tolist() == [5.0] * 6 and ev.info["timing"] == ["per pair"] * 6


class _Flaky(Method):
    """Raises on the pair with id ending 00002, returns NaN on 00003, else the truth."""

    name = "flaky"
    kind = "classical"

    def register(self, batch):
        if any(i.endswith("00002") for i in batch.ids):
            raise RuntimeError("boom")
        T = batch.T_gt.clone()
        if any(i.endswith("00003") for i in batch.ids):
            T[:] = float("nan")
        return Registration(T_tgt_src=T)


class _Crash(Method):
    name = "crash"
    kind = "classical"

    def register(self, batch):
        raise BenchError("this method is broken")


def test_failing_pair_and_crashing_method(tmp_path, monkeypatch):
    monkeypatch.setitem(registry.BUILTIN, "flaky", f"{__name__}:_Flaky")
    monkeypatch.setitem(registry.BUILTIN, "crash", f"{__name__}:_Crash")
    (tmp_path / "conf").mkdir()
    import bench.config as C

    real = C._load_group
    monkeypatch.setattr(C, "_load_group", lambda g, n, p, o: {} if n in ("flaky", "crash") else real(g, n, p, o))
    out = run(_cfg(tmp_path, "methods=[flaky,crash,identity]"))
    flaky = out["results"]["flaky"]["synthetic"]
    assert flaky["gt/failed"] == 2.0  # one raised, one NaN
    assert flaky["gt/rr"] == pytest.approx(100 * 4 / 6)
    assert "error" in out["results"]["crash"]["synthetic"]
    tr = Tracker(default_uri(tmp_path), "bench", tmp_path)
    cells = tr.cells(out["suite_run_id"])
    assert cells["crash|synthetic"][0].status == "FAILED"
    assert cells["identity|synthetic"][0].status == "FINISHED"  # the suite went on
    statuses = [r.info.status for r in tr.client.search_runs([tr.experiment_id])]
    assert "RUNNING" not in statuses


class _NeedsExtra(Method):
    kind = "classical"
    name = "needs_extra"

    @staticmethod
    def unavailable() -> str:
        return "unavailable: frob not installed (pip install -e '.[frob]')"

    def register(self, batch):  # pragma: no cover - never reached
        raise AssertionError("an unavailable method must not run")


def test_an_unavailable_method_fails_its_cells_with_the_install_line_and_the_suite_goes_on(tmp_path, monkeypatch):
    monkeypatch.setitem(registry.BUILTIN, "needs_extra", f"{__name__}:_NeedsExtra")
    import bench.config as C

    real = C._load_group
    monkeypatch.setattr(C, "_load_group", lambda g, n, p, o: {} if n == "needs_extra" else real(g, n, p, o))
    out = run(_cfg(tmp_path, "methods=[needs_extra,identity]"))
    err = out["results"]["needs_extra"]["synthetic"]["error"]
    assert "frob not installed" in err and "pip install" in err and "AssertionError" not in err
    assert "gt/rte_m" in out["results"]["identity"]["synthetic"]


def test_user_mistakes_write_nothing(tmp_path):
    with pytest.raises(BenchError, match="did you mean|Did you mean"):
        run(_cfg(tmp_path, "methods=[o3d_gcip]"))
    with pytest.raises(BenchError, match="unknown dataset"):
        run(_cfg(tmp_path, "datasets=[synthetik]"))
    with pytest.raises(BenchError, match="bad config"):
        run(_cfg(tmp_path, "methods=[o3d_p2p]", "+method_overrides.o3d_p2p.no_such_key=1"))
    with pytest.raises(BenchError, match="bad override"):
        _cfg(tmp_path, "no_such_key=1")
    assert not (tmp_path / "mlflow.db").exists()


@pytest.mark.parametrize("override, message", [
    ("preset=fast", "preset=fast: no such preset (no file bench/conf/preset/fast.yaml). Valid preset values: paper, quick"),
    ("experiment=algoritms", "Did you mean 'algorithms'?"),
])
def test_an_unknown_option_lists_the_valid_ones(override, message):
    with pytest.raises(BenchError) as e:
        compose([override])
    assert message in str(e.value)


@pytest.mark.parametrize("key, value, reason", [
    ("max_iterations", "abc", "max_iterations: expected an integer, got 'abc'"),
    ("max_correspondence_distance", "far", "max_correspondence_distance: expected a number or null, got 'far'"),
    ("nope", "1", "unknown key(s) nope; known: max_iterations, tolerance"),
])
def test_a_bad_method_value_is_said_once_with_its_key(tmp_path, key, value, reason):
    with pytest.raises(BenchError) as e:
        run(_cfg(tmp_path, "methods=[p2p_icp]", f"+method_overrides.p2p_icp.{key}={value}"))
    msg = str(e.value)
    assert msg.startswith("method 'p2p_icp': bad config in bench/conf/method/p2p_icp.yaml or overrides: ")
    assert msg.count("method 'p2p_icp'") == 1 and msg.count("bad config") == 1 and reason in msg


def test_resume_skips_finished_cells(tmp_path):
    first = run(_cfg(tmp_path, "methods=[identity,o3d_p2p]"))
    tr = Tracker(default_uri(tmp_path), "bench", tmp_path)
    sid = first["suite_run_id"]
    # pretend the suite died during o3d_p2p: delete that cell's finished run
    (cell,) = tr.cells(sid)["o3d_p2p|synthetic"]
    tr.client.delete_run(cell.run_id)
    again = run(_cfg(tmp_path, "methods=[identity,o3d_p2p]", f"resume={sid}"))
    assert again["suite_run_id"] == sid
    cells = tr.cells(sid)
    assert len(cells["identity|synthetic"]) == 1  # not recomputed, not logged twice
    strip = lambda r: {k: v for k, v in r.items() if not k.startswith("time/")}  # noqa: E731
    assert strip(again["results"]["o3d_p2p"]["synthetic"]) == strip(first["results"]["o3d_p2p"]["synthetic"])


@pytest.mark.server
@pytest.mark.slow
def test_suite_against_a_real_mlflow_server(tmp_path, mlflow_server, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_server)
    out = run(_cfg(tmp_path, "methods=[identity]"))
    tr = Tracker(mlflow_server, "bench", tmp_path)
    (cell,) = tr.cells(out["suite_run_id"])["identity|synthetic"]
    assert cell.status == "FINISHED" and "gt/rte_m" in cell.metrics
    assert len(tr.load_table(cell.run_id, "pairs.csv")) == 6
    assert not (tmp_path / "mlflow.db").exists()


class _Taught(Method):
    """Returns exactly what p2p_icp gives after ONE iteration, and says so."""

    name = "taught"
    kind = "learned"
    teacher = "p2p_icp"
    teacher_cfg = {"max_iterations": 1, "hints": "P12"}  # hints: not a teacher-method key, ignored

    def register(self, batch):
        return create("p2p_icp", max_iterations=1).register(batch)


def test_teacher_metrics_use_the_settings_that_made_the_hints(tmp_path, monkeypatch):
    monkeypatch.setitem(registry.BUILTIN, "taught", f"{__name__}:_Taught")
    import bench.config as C

    real = C._load_group
    monkeypatch.setattr(C, "_load_group", lambda g, n, p, o: {} if n == "taught" else real(g, n, p, o))
    out = run(_cfg(tmp_path, "methods=[p2p_icp,taught]", "+data_overrides.synthetic.rotation_max_deg=60"))
    taught = out["results"]["taught"]["synthetic"]
    assert taught["teacher/rte_m"] < 1e-5 and taught["teacher/rre_deg"] < 1e-3  # the 1-iteration teacher
    # ... while the p2p_icp row (its own config) iterated further and differs from it
    assert abs(out["results"]["p2p_icp"]["synthetic"]["gt/rte_m"] - taught["gt/rte_m"]) > 1e-3


def test_train_on_one_dataset_test_on_another(tmp_path):
    """train_data: the learned cells fit on another dataset's train split (here: the street
    simulator's mean motion as constant_motion's prior) and are tested on `datasets`."""
    from bench.methods.floors.constant_motion import mean_transform
    from bench.runner import plan

    street = ["+data_overrides.street_sim.sizes={train: 6, val: 2, test: 2}",
              "+data_overrides.street_sim.protocol=geotransformer"]
    cfg = _cfg(tmp_path, "methods=[identity,constant_motion]", "train_data=street_sim", *street)
    p = plan(cfg)
    name, splits = p.training_for("synthetic")
    assert name == "street_sim@10" and len(splits.train) == 6
    out = run(cfg)
    tr = Tracker(default_uri(tmp_path), "bench", tmp_path)
    (cell,) = tr.cells(out["suite_run_id"])["constant_motion|synthetic"]
    run_ = tr.client.get_run(cell.run_id)
    assert run_.data.tags["bench.train_dataset"] == "street_sim@10"
    expected = mean_transform(splits.train.T_gt)[:3, 3].norm()
    assert run_.data.metrics["fit/translation_m"] == pytest.approx(float(expected), rel=1e-5)
    (ident,) = tr.cells(out["suite_run_id"])["identity|synthetic"]
    assert tr.client.get_run(ident.run_id).data.tags["bench.train_dataset"] == ""


def test_report_renders_several_suites_as_one_table(tmp_path):
    """Datasets run side by side (one suite each) render into one report; the same dataset
    in two suites is refused (means over seeds are not rendered yet)."""
    from bench.report import render

    a = run(_cfg(tmp_path, "methods=[identity]"))["suite_run_id"]
    b = run(compose([f"workdir={tmp_path}", "methods=[identity]", "datasets=[street_sim]", "progress=false",
                     "+data_overrides.street_sim.sizes={train: 2, val: 2, test: 2}",
                     "+data_overrides.street_sim.protocol=geotransformer"]))["suite_run_id"]
    render(default_uri(tmp_path), f"{a},{b}", tmp_path / "rep")
    md = (tmp_path / "rep" / "suite.md").read_text()
    assert f"# Suites {a}, {b}" in md and "### synthetic" in md and "### street_sim@10 (simulated)" in md
    c = run(_cfg(tmp_path, "methods=[identity]"))["suite_run_id"]
    with pytest.raises(BenchError, match="dataset synthetic is in suites"):
        render(default_uri(tmp_path), f"{a},{c}", tmp_path / "rep2")


def test_cell_seeds_suite_gives_every_cell_the_suite_seed(tmp_path):
    """cell_seeds: per_cell derives a seed per method and dataset; suite gives every cell the suite's seed (the
    learners of experiment=learner_vs_clrs then see one batch order). A bad value names the key."""
    def seeds(wd, *extra):
        out = run(_cfg(wd, "methods=[identity,constant_motion]", "seed=3", *extra))
        tr = Tracker(default_uri(wd), "bench", wd)
        return {k: tr.client.get_run(c.run_id).data.params["cell_seed"] for k, (c,) in tr.cells(out["suite_run_id"]).items()}

    own = seeds(tmp_path / "a")
    assert len(set(own.values())) == 2 and "3" not in own.values()
    assert set(seeds(tmp_path / "b", "cell_seeds=suite").values()) == {"3"}
    with pytest.raises(BenchError, match="cell_seeds"):
        run(_cfg(tmp_path / "c", "methods=[identity]", "cell_seeds=shared"))
