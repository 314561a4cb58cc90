"""What MLflow's 3.x UI shows of a suite (issue 29 items 10, 13-16): the experiment opens on its runs table,
a parent run is named apart from every other suite and carries the suite's metrics and its rendered report,
a logged model is linked to the run that made it, and a plugin method's cell says which distribution it came
from."""
from __future__ import annotations

import pytest

from bench import registry
from bench.tracking import KIND, KIND_TAG, Tracker, default_uri, ui_url

TINY = ["datasets=[synthetic]", "+data_overrides.synthetic.sizes={train: 8, val: 2, test: 6}",
        "+data_overrides.synthetic.num_points=16", "progress=false"]

PLUGIN = '''"""Still: a plugin floor that returns the identity."""
import torch

from bench.api import Method, Registration


class Still(Method):
    kind = "floor"

    def register(self, batch):
        B = batch.src.shape[0]
        eye = torch.eye(4, dtype=batch.src.dtype).expand(B, 4, 4).clone()
        return Registration(T_tgt_src=eye, ok=torch.ones(B, dtype=torch.bool))
'''


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    """``still``: a method installed by the distribution ``tinyplug-dist`` 0.3 (its entry point)."""
    site = tmp_path / "site"
    (site / "tinyplug").mkdir(parents=True)
    (site / "tinyplug" / "__init__.py").write_text(PLUGIN)
    info = site / "tinyplug_dist-0.3.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: tinyplug-dist\nVersion: 0.3\n")
    (info / "entry_points.txt").write_text("[bench.methods]\nstill = tinyplug:Still\n")
    monkeypatch.syspath_prepend(str(site))
    registry._entry_point_objects.cache_clear()
    yield site
    registry._entry_point_objects.cache_clear()


def _run(tmp_path, *args):
    from bench.config import compose
    from bench.runner import run

    return run(compose([f"workdir={tmp_path}", *TINY, *args]))


def test_a_suite_fills_the_panels_of_its_runs(tmp_path, plugin, capsys):
    out = _run(tmp_path, "methods=[identity,constant_motion,still]", "attach_report=true")
    tr = Tracker(default_uri(tmp_path), "bench", tmp_path)
    c = tr.client
    # 13: the experiment is a model-training one (MLflow's UI then opens the runs table), and the link says so
    assert c.get_experiment(tr.experiment_id).tags[KIND_TAG] == KIND
    assert "workflowType=machine_learning" in capsys.readouterr().err
    suite = c.get_run(out["suite_run_id"])
    cells = {k: c.get_run(v[0].run_id) for k, v in tr.cells(out["suite_run_id"]).items()}
    # 15: one metric per summary column, method and dataset on the parent, equal to the cell's own
    for key, run_ in cells.items():
        method, dataset = key.split("|")
        assert suite.data.metrics[f"gt/rte_m/{method}/{dataset}"] == pytest.approx(run_.data.metrics["gt/rte_m"])
        assert f"time/s_per_pair/{method}/{dataset}" in suite.data.metrics
    # 15: the rendered report is attached to the parent run
    attached = {a.path for a in c.list_artifacts(suite.info.run_id, "report")}
    assert {"report/index.html", "report/suite.md"} <= attached
    # 14: the logged model is one of its run's outputs (the run page's "Logged models")
    learned = cells["constant_motion|synthetic"]
    model_id = learned.data.tags["bench.model_id"]
    assert [o.model_id for o in learned.outputs.model_outputs] == [model_id]
    assert c.get_logged_model(model_id).source_run_id == learned.info.run_id
    # 9: model.pt says what its training clouds were (bench register gives a user's clouds the same)
    from bench.checkpoint import load_checkpoint

    saved = load_checkpoint(c.download_artifacts(learned.info.run_id, "model.pt", str(tmp_path)))
    assert saved["trained_on"]["dataset"] == "synthetic" and saved["trained_on"]["clouds"] == "points"
    assert saved["trained_on"]["nodes"] == 16
    # 16: the plugin's cell names its distribution, version, module and file; bench's own cells name none
    tags = cells["still|synthetic"].data.tags
    assert tags["bench.plugin.distribution"] == "tinyplug-dist" and tags["bench.plugin.version"] == "0.3"
    assert tags["bench.plugin.module"] == "tinyplug" and tags["bench.plugin.target"] == "tinyplug:Still"
    assert tags["bench.plugin.file"] == str(plugin / "tinyplug" / "__init__.py")
    assert not any(k.startswith("bench.plugin.") for k in cells["identity|synthetic"].data.tags)


def test_two_suites_of_one_config_have_two_names(tmp_path):
    ids = [_run(tmp_path, "methods=[identity]")["suite_run_id"] for _ in range(2)]
    tr = Tracker(default_uri(tmp_path), "bench", tmp_path)
    names = [tr.client.get_run(i).info.run_name for i in ids]
    assert names[0] != names[1] and all(n.endswith(f"({i[:8]})") for n, i in zip(names, ids))
    assert not tr.client.list_artifacts(ids[0], "report")  # attach_report=false (the tests' default): none


def test_a_report_that_fails_to_render_does_not_fail_the_suite(tmp_path, monkeypatch, capsys):
    import bench.report

    def broken(**_):
        raise RuntimeError("no figures today")

    monkeypatch.setattr(bench.report, "render", broken)
    out = _run(tmp_path, "methods=[identity]", "attach_report=true")
    assert "gt/rte_m" in out["results"]["identity"]["synthetic"]
    err = capsys.readouterr().err
    assert "could not render the suite's report" in err and "no figures today" in err
    assert Tracker(default_uri(tmp_path), "bench", tmp_path).status(out["suite_run_id"]) == "FINISHED"


def test_an_existing_experiment_is_marked_and_a_chosen_kind_is_kept(tmp_path):
    from mlflow.tracking import MlflowClient

    uri = default_uri(tmp_path)
    Tracker(uri, "bench", tmp_path)
    c = MlflowClient(uri)
    exp = c.get_experiment_by_name("bench").experiment_id
    c.delete_experiment_tag(exp, KIND_TAG)
    Tracker(uri, "bench", tmp_path)  # an experiment made before bench marked it: marked now
    assert c.get_experiment(exp).tags[KIND_TAG] == KIND
    c.set_experiment_tag(exp, KIND_TAG, "genai_development")  # someone chose otherwise in the UI: kept
    Tracker(uri, "bench", tmp_path)
    assert c.get_experiment(exp).tags[KIND_TAG] == "genai_development"


def test_the_ui_link_opens_the_model_training_view():
    assert ui_url("sqlite:////tmp/mlflow.db", "3") == \
        "http://127.0.0.1:5000/#/experiments/3/runs?workflowType=machine_learning"
    assert ui_url("http://host:5000/", "3", "abc") == \
        "http://host:5000/#/experiments/3/runs/abc?workflowType=machine_learning"


def test_summary_metric_names_are_valid_mlflow_names():
    from mlflow.utils.validation import _validate_metric_name

    from bench.runner.suite import summary_metric

    name = summary_metric("gt/rte_m", "naricp_p2pv2", "street_sim-kitti00@11.3")
    assert name == "gt/rte_m/naricp_p2pv2/street_sim-kitti00_at_11.3"
    _validate_metric_name(name)
