"""``experiment=paper``'s machinery: method variants, a tables run (one suite per table), models
trained once and shared across suites, and a second run that keeps what finished."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import mlflow
import pytest

from bench.api import BenchError
from bench.config import compose
from bench.runner import run
from bench.runner.plan import method_spec
from bench.runner.tables import run_tables, table_jobs
from bench.schema import validate
from bench.tracking import default_uri

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conftest import run_cli  # noqa: E402

TINY = ["datasets=[synthetic]", "+data_overrides.synthetic.sizes={train: 8, val: 4, test: 4}",
        "+data_overrides.synthetic.num_points=12", "progress=false", "share_models=always"]
VARIANT = ["+method_variants.nar_tf0={base: naricp_p2pv2, teacher_forcing: 0.0}",
           "+method_overrides.nar_tf0={steps: 2, val_every: 2, checkpoint_every: 2}"]


def test_a_variant_is_its_base_with_the_settings_changed():
    base = method_spec("naricp_p2pv2", "quick", None, None)
    var = method_spec("nar_tf0", "quick", {"nar_tf0": {"base": "naricp_p2pv2", "teacher_forcing": 0.0}}, {"hidden": 8})
    assert var.base == "naricp_p2pv2" and var.cls is base.cls
    assert var.cfg == {**base.cfg, "teacher_forcing": 0.0, "hidden": 8}


@pytest.mark.parametrize("variants, words", [
    ({"v": {"processor": "mpnn"}}, "needs `base"),
    ({"v": {"base": "naricp_p2pv2", "no_such_key": 1}}, "method_variants.v"),
    ({"p2p_icp": {"base": "naricp_p2pv2"}}, "already a registered method"),
    ({"v": {"base": "w"}, "w": {"base": "p2p_icp"}}, "itself a variant"),
])
def test_a_bad_variant_is_named(variants, words):
    with pytest.raises(BenchError, match=words):
        method_spec("v" if "v" in variants else "p2p_icp", "quick", variants, None)


def _cells(uri: str, suite_id: str) -> dict[str, mlflow.entities.Run]:
    client = mlflow.MlflowClient(uri)
    exp = client.get_experiment_by_name("bench")
    runs = client.search_runs([exp.experiment_id], filter_string=f"tags.`mlflow.parentRunId` = '{suite_id}'")
    return {r.data.tags["bench.method"]: r for r in runs}


def test_tables_share_one_trained_model_and_a_rerun_keeps_them(tmp_path):
    tables = ("tables=[{experiment: termination, overrides: ['methods=[identity,p2p_icp,nar_tf0]']},"
              "{experiment: ablation_hints, overrides: ['methods=[p2p_icp,nar_tf0]']}]")
    args = [f"workdir={tmp_path}", tables, *TINY, *VARIANT]
    cfg = compose(args)
    out = run_tables(validate(cfg), args)
    assert [t["status"] for t in out["tables"]] == ["ran", "ran"]
    uri = default_uri(tmp_path)
    first, second = (_cells(uri, t["suite_run_id"]) for t in out["tables"])
    trained, reused = first["nar_tf0"], second["nar_tf0"]
    assert trained.data.tags["bench.method_base"] == "naricp_p2pv2"
    assert "bench.model_reused_from" not in trained.data.tags
    assert reused.data.tags["bench.model_reused_from"] == trained.info.run_id
    assert reused.data.tags["bench.model_key"] == trained.data.tags["bench.model_key"]
    # the same model on the same pairs: the same numbers
    for k in ("gt/rte_m", "gt/rre_deg", "teacher/mse_x"):
        assert reused.data.metrics[k] == pytest.approx(trained.data.metrics[k], rel=1e-9, abs=1e-12)
    assert reused.data.metrics["time/fit_s"] == pytest.approx(trained.data.metrics["time/fit_s"])
    # each suite is one table (its experiment's name), both of one group
    client = mlflow.MlflowClient(uri)
    suites = [client.get_run(t["suite_run_id"]) for t in out["tables"]]
    assert [s.data.params["name"] for s in suites] == ["termination", "ablation_hints"]
    assert {s.data.tags["bench.group"] for s in suites} == {out["group_id"]}
    # a model's step-by-step outputs on one pair, for the qualitative figure
    traj = json.loads(Path(client.download_artifacts(trained.info.run_id, "trajectory.json", str(tmp_path))).read_text())
    assert traj["method"] == "nar_tf0" and traj["teacher"] == "p2p_icp"
    assert len(traj["src"]) == 12 and traj["model"]["steps"] == len(traj["model"]["trace"])
    assert all(len(step) == 12 for step in traj["model"]["trace"] + traj["teacher_run"]["trace"])
    assert traj["teacher_run"]["steps"] >= 1

    # run again (share_models=always stands in for a clean commit): nothing is trained twice
    again = run_tables(validate(compose(args)), args)
    assert [t["status"] for t in again["tables"]] in (["kept", "kept"], ["ran", "ran"])
    if again["tables"][0]["status"] == "ran":  # a dirty tree: suites are not kept, models still shared
        cells = _cells(uri, again["tables"][0]["suite_run_id"])
        assert cells["nar_tf0"].data.tags["bench.model_reused_from"] == trained.info.run_id


def test_a_tables_run_at_another_seed_runs_again_and_at_the_same_seed_keeps(tmp_path, monkeypatch):
    """A finished table is kept only for the same config *and seed*: seed=1 after seed=0 runs its own suite."""
    from bench import tracking
    from bench.runner import suite, tables

    def clean(seed=None):  # a clean checkout (tests run from any tree)
        return {**tracking.provenance(seed), "bench.git_commit": "c0ffee", "bench.git_dirty": "false"}

    monkeypatch.setattr(tables, "provenance", clean)
    monkeypatch.setattr(suite, "provenance", clean)
    args = [f"workdir={tmp_path}", "tables=[{experiment: peers, overrides: ['methods=[identity]']}]", *TINY]
    ran = {s: run_tables(validate(compose([*args, f"seed={s}"])), [*args, f"seed={s}"])["tables"][0] for s in (0, 1)}
    assert [ran[s]["status"] for s in (0, 1)] == ["ran", "ran"] and ran[0]["suite_run_id"] != ran[1]["suite_run_id"]
    again = run_tables(validate(compose([*args, "seed=0"])), [*args, "seed=0"])["tables"][0]
    assert again == {**ran[0], "status": "kept"}


def test_table_entries_follow_the_preset_and_sweep():
    cfg = validate(compose(["experiment=paper"]))
    jobs = table_jobs(cfg, ["experiment=paper", "seed=3"])
    labels = [j["label"] for j in jobs]
    assert labels[:2] == ["algorithms", "ground_truth_step"]
    assert "robustness [noise_std_m=0.0]" in labels and "robustness [noise_std_m=2.0]" in labels
    assert labels.count("termination") == 1  # the quick entry only
    for j in jobs:
        assert "seed=3" in j["overrides"] and "experiment=paper" not in j["overrides"]
        assert "++data_overrides.synthetic.num_points=32" in j["overrides"]
    paper = table_jobs(validate(compose(["experiment=paper", "preset=paper"])), ["experiment=paper", "preset=paper"])
    assert sum(j["label"].startswith("robustness") for j in paper) == 5
    assert not any("num_points=32" in o for j in paper for o in j["overrides"])


def test_the_paper_run_has_the_contrastive_tables_restricted_at_quick():
    """Tables XV and XVI: the synthetic set and the simulator, then the real semantic pairs trained on the simulator's
    1.6 m band; at quick the P2Pv2 family only (coordinate and contrastive, with and without the + step)."""
    quick = {j["label"]: validate(compose(j["overrides"])) for j in table_jobs(validate(compose(["experiment=paper"])),
                                                                               ["experiment=paper"])}
    paper = {j["label"]: validate(compose(j["overrides"])) for j in table_jobs(
        validate(compose(["experiment=paper", "preset=paper"])), ["experiment=paper", "preset=paper"])}
    for jobs, n in ((quick, 4), (paper, 16)):
        syn, real = jobs["contrastive"], jobs["contrastive_semantic"]
        assert len(syn["methods"]) == n and real["methods"] == syn["methods"]
        assert sum(m.endswith("_contrastive") for m in syn["methods"]) == n // 2
        assert all(m.replace("_contrastive", "") in syn["methods"] for m in syn["methods"])  # each beside its twin
        assert syn["datasets"] == ["synthetic", "street_sim"] and real["datasets"] == ["kitti_objects"]
        assert real["train_data"] == "street_sim"
        for cfg, names in ((syn, ("synthetic", "street_sim")), (real, ("kitti_objects", "street_sim"))):
            assert all(cfg["data_overrides"][d]["object_points"] == 32 for d in names)
    assert set(quick["contrastive"]["methods"]) == {"naricp_p2pv2", "naricp_p2pv2_contrastive", "naricp_p2pv2_plus",
                                                    "naricp_p2pv2_plus_contrastive"}
    from bench.config import data_config

    real = quick["contrastive_semantic"]["data_overrides"]
    sim = data_config("street_sim", "quick", real["street_sim"])
    kitti = data_config("kitti_objects", "quick", real["kitti_objects"])
    assert sim["protocol"] == "paper" and sim["profile"] == "semantic4"  # its 1.6 m band trains the real band's models
    assert {b for b, v in sim["bands"].items() if v} == {b for b, v in kitti["bands"].items() if v} == {"1.6"}
    assert sim["fixed_nodes"]["n"] == kitti["fixed_nodes"]["n"] == 32
    assert kitti["split"] == "all" and not kitti["geometry_only"] and kitti["root"].endswith("semantickitti_paper")


def test_a_bad_table_entry_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(BenchError, match=r"tables\[0\].*unknown key"):
        table_jobs(validate(compose(["tables=[{experiment: algorithms, sweeps: {}}]"])), [])
    with pytest.raises(BenchError, match="run_tables"):
        run(compose([f"workdir={tmp_path}", "tables=[algorithms]"]))
    r = run_cli("run", f"workdir={tmp_path}", "tables=[no_such_table]", cwd=tmp_path)
    assert r.returncode == 2 and "no_such_table" in r.stderr, r.stderr
    assert not (tmp_path / "mlflow.db").exists()


def test_one_cell_trains_on_another_dataset_and_the_report_says_so(tmp_path):
    from bench.report import render

    args = [f"workdir={tmp_path}", "methods=[identity,constant_motion,cm_street]",
            "+method_variants.cm_street={base: constant_motion, train_data: street_sim}",
            "+data_overrides.street_sim.sizes={train: 6, val: 2, test: 2}",
            *TINY]
    sid = run(compose(args))["suite_run_id"]
    cells = _cells(default_uri(tmp_path), sid)
    trained_on = cells["cm_street"].data.tags["bench.train_dataset"]
    assert trained_on.startswith("street_sim@")  # a test set without bands trains on the first band
    assert cells["constant_motion"].data.tags["bench.train_dataset"] == "synthetic"
    assert cells["cm_street"].data.metrics["gt/rte_m"] != cells["constant_motion"].data.metrics["gt/rte_m"]
    md = (Path(render(default_uri(tmp_path), sid, tmp_path / "rep")[0])).read_text()
    assert f"trained elsewhere: cm_street on {trained_on}" in md
    with pytest.raises(BenchError, match="train_data: a dataset name, for a method that trains"):
        method_spec("v", "quick", {"v": {"base": "p2p_icp", "train_data": "street_sim"}}, None)


def test_a_variant_that_changes_only_the_readout_reuses_the_trained_model(tmp_path):
    """``readout`` is one of NAR-*ICP's inference keys: within one suite the variant with ``model_of`` loads
    the model the other trained (same weights, same cell seed) and only reads its transform off differently.
    A ``model_of`` whose config differs in a training key is refused before anything runs."""
    args = [f"workdir={tmp_path}", "methods=[nar_a,nar_b]", *TINY,
            "+method_variants.nar_a={base: naricp_p2pv2_plus, steps: 2, val_every: 2, checkpoint_every: 2}",
            "+method_variants.nar_b={base: naricp_p2pv2_plus, steps: 2, val_every: 2, checkpoint_every: 2, "
            "readout: geman_mcclure, model_of: nar_a}"]
    out = run(validate(compose(args)))
    cells = _cells(default_uri(tmp_path), out["suite_run_id"])
    a, b = cells["nar_a"], cells["nar_b"]
    assert "bench.model_reused_from" not in a.data.tags
    assert b.data.tags["bench.model_reused_from"] == a.info.run_id
    assert b.data.tags["bench.model_key"] == a.data.tags["bench.model_key"]
    bad = [f"workdir={tmp_path}", "methods=[nar_a,nar_b]", *TINY,
           "+method_variants.nar_a={base: naricp_p2pv2_plus, steps: 2}",
           "+method_variants.nar_b={base: naricp_p2pv2_plus, steps: 3, readout: cauchy, model_of: nar_a}"]
    with pytest.raises(BenchError, match="method_variants.nar_b.model_of: .*keys steps differ"):
        run(validate(compose(bad)))


def test_a_killed_tables_run_says_the_command_that_continues_it(tmp_path, monkeypatch, capfd):
    """Ctrl-C or SIGTERM in a table: the run names the same command (a rerun keeps what finished, resumes the rest),
    not the inner suite's resume line, which would finish that one table only."""
    from bench.runner import tables

    def killed(job, threads=None):  # noqa: ARG001
        raise KeyboardInterrupt("signal 15")

    monkeypatch.setattr(tables, "run_one", killed)
    args = [f"workdir={tmp_path}", "tables=[{experiment: peers, overrides: ['methods=[identity]']}]", *TINY]
    with pytest.raises(KeyboardInterrupt):
        run_tables(validate(compose(args)), args)
    err = capfd.readouterr().err
    assert "KILLED; continue it with the same command" in err
    assert "bench run workdir=" + str(tmp_path) in err and "'tables=[{experiment: peers" in err
    assert "resume=" not in err
