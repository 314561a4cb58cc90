"""`bench report --experiment paper`: every table and figure from a small real tables run (three
table experiments on a tiny synthetic set, NAR models trained for 2 steps), in a temporary store."""
from __future__ import annotations

import re
import sys
import tempfile
from html.parser import HTMLParser
from pathlib import Path

import mlflow
import numpy as np
import pandas as pd
import pytest

from bench.config import compose
from bench.report import render
from bench.runner.tables import run_tables
from bench.schema import validate
from bench.tracking import default_uri

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _browser import Page, find_browser  # noqa: E402

FAST = "{steps: 2, val_every: 2, checkpoint_every: 2, hidden: 8}"
NARS = ["naricp_p2pv2", "naricp_p2pv2_plus", "naricp_p2pv2_mpnn", "naricp_p2pv2_plus_mpnn", "naricp_p2pv2_tf0"]
TABLES = ("tables=[{experiment: algorithms, overrides: ['methods=[identity,p2p_icp,naricp_p2pv2]']},"
          "{experiment: ablation_processors, overrides: ['methods=[p2p_icp,naricp_p2pv2,naricp_p2pv2_mpnn,"
          "naricp_p2pv2_plus,naricp_p2pv2_plus_mpnn]']},"
          "{experiment: ablation_teacher_forcing, overrides: ['methods=[p2p_icp,naricp_p2pv2,naricp_p2pv2_tf0]']}]")


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    wd = tmp_path_factory.mktemp("paper_store")
    args = [f"workdir={wd}", TABLES, "datasets=[synthetic]", "+data_overrides.synthetic.sizes={train: 8, val: 4, test: 6}",
            "+data_overrides.synthetic.num_points=12", "progress=false", "share_models=always",
            *[f"+method_overrides.{m}={FAST}" for m in NARS]]
    result = run_tables(validate(compose(args)), args)
    assert all(t["status"] == "ran" for t in result["tables"]), result
    out = wd / "reports"
    paths = render(uri=default_uri(wd), out_dir=out, name="paper")
    return wd, out, paths, result


def _metric(wd: Path, suite_id: str, method: str, key: str) -> float:
    client = mlflow.MlflowClient(default_uri(wd))
    exp = client.get_experiment_by_name("bench")
    runs = client.search_runs([exp.experiment_id], filter_string=f"tags.`mlflow.parentRunId` = '{suite_id}' and "
                                                                 f"tags.`bench.method` = '{method}'")
    return runs[0].data.metrics[key]


def test_every_table_of_the_run_is_rendered_and_the_rest_are_not(store):
    wd, out, paths, _ = store
    md = (out / "paper.md").read_text()
    for tab in ("tab:y_good", "tab:y_icp_rte_rre", "tab:mse_pred", "tab:class_pred", "tab:ablation_model",
                "fig:ablation_teacher"):
        assert tab in md, tab
    for absent in ("tab:benchmarks", "tab:terminations", "tab:y_gt_rte_rre", "tab:ablation_hints"):
        assert absent not in md, absent  # their experiments did not run: no table, never invented numbers
    assert re.search(r"not run: .*ground_truth_step.*benchmarks", md)
    tex = (out / "paper.tex").read_text()
    assert tex.count("\\begin{tabular}") == md.count("(paper label `")
    assert (out / "index.html") == paths[-1]


def _shows(cells: list[str], value: float, power: int = 0) -> bool:
    """One of ``cells`` (table text: a value, maybe with its marks and failed count) is ``value`` divided by
    10^power, as rounded there."""
    for c in cells:
        text = re.sub(r"\s*\(\d+(\.\d+)? failed\)|\u2020", "", c).strip()
        try:
            shown = float(text)
        except ValueError:
            continue
        v = value / 10.0 ** power
        tol = abs(v) * 5e-3 if "e" in text else 0.5 * 10.0 ** -len(text.partition(".")[2])
        if abs(shown - v) <= tol + 1e-12:
            return True
    return False


def test_the_numbers_shown_are_the_logged_ones(store):
    wd, out, _, result = store
    algorithms = result["tables"][0]["suite_run_id"]
    csv = pd.read_csv(out / "paper.csv", dtype=str).fillna("")
    good = csv[csv["table"] == "tab:y_good"]
    p2p = good[good.iloc[:, 1].str.contains("P2P-ICP")]
    assert len(p2p) == 1
    values = p2p.iloc[0].tolist()
    for key in ("gt/rte_m_bounded", "gt/rre_deg_bounded"):  # the means over the pairs within the failure bound
        assert _shows(values, _metric(wd, algorithms, "p2p_icp", key)), (key, values)
    # MSE^T is shown x10^-2 as the paper's (or the power its column's range needs, named in its title)
    mse = csv[csv["table"] == "tab:mse_pred"].dropna(axis=1, how="all")
    name = next(c for c in mse.columns if "MSE_x" in c and mse[c].iloc[0])
    power = int(re.search(r"\u00d710\^(-?\d+)", name).group(1))
    assert _shows([mse[name].iloc[0]], _metric(wd, algorithms, "naricp_p2pv2", "teacher/mse_x_bounded"), power)


def test_figures_come_from_the_runs(store):
    _, out, paths, _ = store
    names = {p.name for p in paths}
    assert "paper_step_mse.png" in names
    assert "paper_steps_synthetic.png" in names  # the teacher beside its NAR model, step by step
    assert any(n.startswith("paper_ablation_processors") for n in names)
    assert any(n.startswith("paper_ablation_teacher_forcing") for n in names)
    for n in names:
        if n.endswith(".png"):
            assert (out / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_nar_cell_logs_its_mse_curve_against_the_teacher_step_by_step(store):
    wd = store[0]
    client = mlflow.MlflowClient(default_uri(wd))
    exp = client.get_experiment_by_name("bench")
    run = client.search_runs([exp.experiment_id], filter_string="tags.`bench.method` = 'naricp_p2pv2'")[0]
    with tempfile.TemporaryDirectory() as d:
        curve = pd.read_csv(client.download_artifacts(run.info.run_id, "step_mse_curve.csv", d))
        values = np.loadtxt(client.download_artifacts(run.info.run_id, "step_mse.txt", d))
    assert list(curve.columns) == ["step", "mean", "median", "pairs", "corr_acc"] and curve["step"].tolist()[0] == 1
    assert curve["corr_acc"].between(0, 1).all()  # the correspondences against the teacher's, step by step
    assert 0 <= run.data.metrics["step/corr_acc_mean"] <= 1
    assert curve["pairs"].iloc[0] == 6 and curve["pairs"].is_monotonic_decreasing  # every test pair reaches step 1
    assert (curve["mean"].dropna() >= 0).all()
    assert curve["pairs"].sum() == values.size  # the curve and the box statistics hold the same values
    assert run.data.metrics["step/mse_median"] == pytest.approx(float(np.median(values)))


class _Count(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tables = self.images = self.protocols = 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tables += tag == "table"
        self.images += tag == "img" and a.get("src", "").startswith("data:image/png;base64,")
        self.protocols += tag == "dl" and a.get("class") == "protocol"


def test_the_page_holds_every_table_and_figure_with_its_protocol(store):
    _, out, paths, _ = store
    c = _Count()
    c.feed((out / "index.html").read_text())
    md = (out / "paper.md").read_text()
    n_tables = md.count("(paper label `")
    n_figs = sum(p.suffix == ".png" for p in paths)
    assert c.tables == n_tables and c.images == n_figs and c.protocols == n_tables + n_figs


BROWSER = find_browser()


@pytest.mark.skipif(BROWSER is None, reason="no Chromium here (apt-get install -y chromium)")
def test_the_page_renders_in_headless_chromium(store, tmp_path):
    _, out, _, _ = store
    page = out / "index.html"
    text = page.read_text()
    b = Page(BROWSER)
    try:
        b.open(page)
        assert b.evaluate("document.querySelectorAll('table').length") == text.count("<table>")
        imgs = b.evaluate("Array.from(document.images).map(i => [i.complete, i.naturalWidth, i.naturalHeight])")
        assert len(imgs) == text.count("<img ") and all(c and w > 100 and h > 100 for c, w, h in imgs)
        assert b.evaluate("document.querySelectorAll('td.best').length") > 0
        assert b.console_errors() == []
        shot = b.screenshot(out / "index_screenshot.png")
        assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20_000
    finally:
        b.close()


def test_the_reports_index_names_each_render_with_its_commit_and_preset(store, tmp_path):
    import json
    import shutil

    from bench.report.index import END, START, update_readme

    _, out, _, _ = store
    manifest = json.loads((out / "report.json").read_text())
    assert manifest["presets"] == ["quick"] and manifest["commits"] and "index.html" in manifest["files"]
    root = tmp_path / "reports"
    shutil.copytree(out, root / "paper")
    (root / "README.md").write_text("# reports/\n\nHand-written notes stay.\n")
    text = update_readme(root).read_text()
    assert "Hand-written notes stay." in text and START in text and END in text
    assert f"| `paper/` | {manifest['title']} | quick | {manifest['commits'][0]}" in text
    assert update_readme(root).read_text() == text  # rebuilt in place, never appended twice


CONTRASTIVE = ["naricp_p2pv2", "naricp_p2pv2_contrastive", "naricp_p2pv2_plus", "naricp_p2pv2_plus_contrastive"]
#: a contrastive model's encoder at a size that trains in seconds
FAST_ENC = ("{steps: 2, val_every: 2, checkpoint_every: 2, hidden: 8, contrastive_steps: 3, contrastive_dim: 8, "
            "contrastive_channels: [8, 8], contrastive_batch_size: 16}")


def test_the_contrastive_tables_are_rendered_from_a_logged_run(tmp_path):
    """Tables XV and XVI from a tables run of experiment=contrastive (the tiny synthetic set, object points on,
    two training steps): the contrastive models under their coordinate twins, every number the logged one."""
    args = [f"workdir={tmp_path}", f"tables=[{{experiment: contrastive, overrides: ['methods=[{','.join(CONTRASTIVE)}]', "
                                   "'datasets=[synthetic]']}]",
            "+data_overrides.synthetic.sizes={train: 8, val: 4, test: 4}", "+data_overrides.synthetic.num_points=10",
            "++data_overrides.synthetic.object_points=12", "progress=false", "share_models=always",
            *[f"+method_overrides.{m}={FAST_ENC if m.endswith('_contrastive') else FAST}" for m in CONTRASTIVE]]
    result = run_tables(validate(compose(args)), args)
    assert [t["status"] for t in result["tables"]] == ["ran"], result
    suite = result["tables"][0]["suite_run_id"]
    out = tmp_path / "reports"
    render(uri=default_uri(tmp_path), out_dir=out, name="paper")
    md = (out / "paper.md").read_text()
    assert "Table XV (tab:contrastive_rte_rre)" in md and "Table XVI (tab:contrastive_mse_f1)" in md
    assert "tab:y_good" not in md and re.search(r"not run: algorithms, .*contrastive_semantic", md)
    csv = pd.read_csv(out / "paper.csv", dtype=str).fillna("")
    xv, xvi = csv[csv["table"] == "tab:contrastive_rte_rre"], csv[csv["table"] == "tab:contrastive_mse_f1"]
    assert xv["Method"].tolist() == ["NAR-P2Pv2", "NAR-P2Pv2 (contrastive)"]
    assert xvi["Method"].tolist() == ["NAR-P2Pv2+", "NAR-P2Pv2+ (contrastive)"]
    cell = {(t, m): r for t, df in (("xv", xv), ("xvi", xvi)) for m, r in zip(df["Method"], df.to_dict("records"))}
    for (t, label), method in ((("xv", "NAR-P2Pv2 (contrastive)"), "naricp_p2pv2_contrastive"),
                               (("xv", "NAR-P2Pv2"), "naricp_p2pv2")):
        for col, key in (("RTE^T", "teacher/rte_m"), ("RRE^T", "teacher/rre_deg"), ("RTE^GT", "gt/rte_m")):
            assert _shows([cell[(t, label)][f"synthetic {col}"]], _metric(tmp_path, suite, method, f"{key}_bounded"))
    for label, method in (("NAR-P2Pv2+ (contrastive)", "naricp_p2pv2_plus_contrastive"), ("NAR-P2Pv2+", "naricp_p2pv2_plus")):
        for col, key in (("RRE", "gt/rre_deg"), ("F1", "gt/f1"), ("A", "gt/balanced_acc")):
            assert _shows([cell[("xvi", label)][f"synthetic {col}"]], _metric(tmp_path, suite, method, f"{key}_bounded"))
        mse = np.mean([_metric(tmp_path, suite, method, f"gt/mse_{a}_bounded") for a in "xyz"])
        assert _shows([cell[("xvi", label)]["synthetic MSE"]], mse)  # the mean over the axes, not x100
    # the contrastive cells trained their encoder first and logged it
    assert _metric(tmp_path, suite, "naricp_p2pv2_contrastive", "fit/contrastive_objects") > 0
