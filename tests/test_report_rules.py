"""Issue 29's rules of a report that cannot mislead, checked in the page, the Markdown and the LaTeX of a suite
rendered from a small synthetic MLflow store (no training: each cell's pairs are made up, and its metrics are
what the runner computes from them, :func:`bench.metrics.summarize`):

* ``o3d_p2l`` diverges on three street pairs (RTE 1e10 m): the tables show its mean over the other pairs with
  "(3 failed)", the raw mean stays in suite.csv, and the figures are per-pair boxes and recall curves;
* on the street band every method's RR is 0 (a tie: nothing bold), and the constant-motion floor has the lowest
  RTE (a floor that wins: nothing bold); ``kiss_icp`` does not beat the identity there (marked, with a legend);
* ``difficp`` ran with ``+method_overrides.difficp.steps=300``: every protocol line that shows it says so;
* the run ids are a footnote, a collapsed block and ``runs.csv``, never a list in the protocol line;
* ``suite.tex`` compiles with a real LaTeX engine (skipped, saying why, where none is installed).
"""
from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench import metrics as M
from bench.report import render
from bench.tracking import Tracker, default_uri, provenance

N = 8
STREET, SYNTH = "street_sim@11.3", "synthetic"
KINDS = {"identity": "floor", "constant_motion": "floor", "p2p_icp": "algorithm", "o3d_p2l": "algorithm",
         "kiss_icp": "algorithm", "difficp": "learned"}
#: the methods in the order the suite lists them (not the page's: that is by group)
LISTED = ["difficp", "kiss_icp", "o3d_p2l", "p2p_icp", "constant_motion", "identity"]
OVERRIDE = "+method_overrides.difficp.steps=300"


def _errors(method: str, dataset: str) -> tuple[np.ndarray, np.ndarray]:
    """RTE (m) and RRE (deg) of each of the N pairs."""
    k = np.arange(N, dtype=float)
    if dataset == SYNTH:  # everyone registers but the floors; p2p_icp best
        rte = {"identity": 7.5, "constant_motion": 7.4, "p2p_icp": 1.2e-6, "o3d_p2l": 0.08, "kiss_icp": 7.3,
               "difficp": 0.04}[method] * (1 + 0.01 * k)
        rre = {"identity": 23.5, "constant_motion": 23.6, "p2p_icp": 2e-6, "o3d_p2l": 1.4, "kiss_icp": 23.0,
               "difficp": 0.11}[method] * (1 + 0.01 * k)
        return rte, rre
    rte = {"identity": 11.3, "constant_motion": 0.39, "p2p_icp": 11.2, "o3d_p2l": 9.0, "kiss_icp": 12.0,
           "difficp": 1.7}[method] * (1 + 0.01 * k)
    rre = {"identity": 2.7, "constant_motion": 2.7, "p2p_icp": 5.6, "o3d_p2l": 88.0, "kiss_icp": 13.4,
           "difficp": 1.6}[method] * (1 + 0.01 * k)
    if method == "o3d_p2l":
        rte[:3] = 1.1e10  # diverged
    return rte, rre


def _pairs(method: str, dataset: str) -> dict[str, np.ndarray]:
    rte, rre = _errors(method, dataset)
    cols = {"id": np.array([f"{dataset}/{i}" for i in range(N)]), "ok": np.ones(N, dtype=bool),
            "gt/rte_m": rte, "gt/rre_deg": rre}
    for ax in "xyz":
        cols[f"gt/mse_{ax}"] = rte ** 2 / 3
    for k, v in (("precision", 0.5), ("recall", 0.5), ("f1", 0.5), ("balanced_acc", 0.7)):
        cols[f"gt/{k}"] = np.full(N, v)
    return cols


def _store(wd: Path, name: str, logged_bound: bool = True, commit: tuple[str, str] | None = None,
           datasets: tuple[str, ...] = (SYNTH, STREET)) -> str:
    """One suite of the six methods on ``datasets``; ``logged_bound=False``: its cells logged no ``*_bounded``
    metrics (a run from before them), which the report computes from their pairs.csv; ``commit``: the (commit,
    dirty) it says it ran at (else this checkout's)."""
    tr = Tracker(default_uri(wd), "bench", wd, fallback=False)
    tags = provenance(0)
    if commit is not None:
        tags.update({"bench.git_commit": commit[0], "bench.git_dirty": commit[1]})
    cfg = {"name": name, "methods": LISTED, "datasets": ["synthetic", "street_sim"], "seed": 0, "rr_protocol": "paper",
           "preset": {"name": "quick"}, "method_overrides": {"difficp": {"steps": 300}}, "method_variants": {},
           "data_overrides": {}}
    suite = tr.start_suite(f"{name}: 6 methods", tags, cfg)
    for m in LISTED:
        for ds in datasets:
            cols = _pairs(m, ds)
            metrics = M.summarize(cols, "gt/", M.RRThresholds())
            metrics.update({"time/s_per_pair": 1e-3 if KINDS[m] != "floor" else 1e-6, "model/params": 0.0})
            if not logged_bound:
                metrics = {k: v for k, v in metrics.items() if "bounded" not in k}
            cell_tags = {**tags, "bench.method": m, "bench.method_base": m, "bench.dataset": ds,
                         "bench.method_kind": KINDS[m], "bench.train_dataset": ds if m == "difficp" else "",
                         "bench.simulated": "true", "bench.teacher": "", "bench.rr_protocol": "paper"}
            if logged_bound:
                cell_tags["bench.fail_rte_m"] = f"{M.FAIL_RTE_M:g}"
            rid = tr.start_cell(suite, f"{m}|{ds}", f"{m} on {ds}", cell_tags,
                                {"method": m, "dataset": ds, "method_cfg": {"steps": 300} if m == "difficp" else {},
                                 "data_cfg": {"sizes": {"test": N}}, "seed": 0, "preset": "quick"})
            tr.log_metrics(rid, {k: v for k, v in metrics.items() if np.isfinite(v)})
            tr.log_table(rid, pd.DataFrame(cols), "pairs.csv")
            tr.end(rid, "FINISHED")
    tr.end(suite, "FINISHED")
    return suite


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    wd = tmp_path_factory.mktemp("rules_store")
    suite = _store(wd, "rules_t")
    out = wd / "rep"
    render(default_uri(wd), suite, out)
    return wd, suite, out


def _md_table(md: str, title_start: str) -> tuple[list[str], list[list[str]]]:
    """The header and body cells of the first Markdown table under a heading that starts with ``title_start``."""
    block = md.split(f"### {title_start}", 1)[1].split("\n|", 1)[1]
    rows = ("|" + block).split("\n\n", 1)[0].splitlines()
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in rows]
    return cells[0], cells[2:]


def _column(md: str, title: str, column: str) -> dict[str, str]:
    head, body = _md_table(md, title)
    j = head.index(column)
    return {row[0]: row[j] for row in body}


def test_a_diverged_method_shows_its_bounded_mean_and_failed_count(page):
    wd, suite, out = page
    md = (out / "suite.md").read_text()
    rte = _column(md, "Registration against the ground truth", f"{STREET} RTE")
    rte_p2l, _ = _errors("o3d_p2l", STREET)
    assert rte["o3d_p2l"].rstrip("\u2020") == f"{np.mean(rte_p2l[3:]):.2f} (3 failed)"
    assert "e+" not in md.split("## Figures")[0]  # no 1e10 anywhere in the tables
    csv = pd.read_csv(out / "suite.csv")
    raw = csv[(csv.method == "o3d_p2l") & (csv.dataset == STREET)].iloc[0]
    assert raw["gt/rte_m"] == pytest.approx(np.mean(rte_p2l)) and raw["gt/rte_m"] > 1e9  # the raw mean stays
    assert raw["gt/rte_m_bounded"] == pytest.approx(np.mean(rte_p2l[3:])) and raw["gt/failed_bounded"] == 3
    assert "beyond 100 m" in md and "the means over all pairs are suite.csv's" in md
    names = {p.name for p in out.iterdir()}
    assert {"rte_rre_boxes.png", "recall_curves.png"} <= names and "rte_rre.png" not in names


def test_nothing_is_bold_where_all_tie_or_a_floor_wins_and_the_identity_bar_is_marked(page):
    wd, suite, out = page
    md = (out / "suite.md").read_text()
    rr = _column(md, "Registration recall RR^GT", f"{STREET} RR")
    assert set(rr.values()) == {"0", "0\u2020"}  # all zero: a tie, nothing bold (and none beats the identity)
    rte = _column(md, "Registration against the ground truth", f"{STREET} RTE")
    assert not any("**" in v for v in rte.values())  # constant_motion (a floor) is lowest
    assert rte["kiss_icp"].endswith("\u2020")  # no better than the identity
    assert not any(rte[m].endswith("\u2020") for m in ("difficp", "p2p_icp", "identity", "constant_motion"))
    synth = _column(md, "Registration against the ground truth", f"{SYNTH} RTE")
    assert synth["p2p_icp"].startswith("**")  # beats every floor: bold
    assert "\u2020: no better than the identity floor" in md
    html = (out / "index.html").read_text()
    assert 'class="worse"' in html and "\u2020: no better than the identity floor" in html
    tex = (out / "suite.tex").read_text()
    assert "$^\\dagger$" in tex and "no better than the identity floor" in tex


def test_one_number_format_per_column(page):
    wd, suite, out = page
    md = (out / "suite.md").read_text()
    synth = _column(md, "Registration against the ground truth", f"{SYNTH} RTE")
    texts = [re.sub(r"[*\u2020]|\s*\(\d+ failed\)", "", v) for v in synth.values()]
    assert all(re.fullmatch(r"\d+\.\d{3}", t) for t in texts), texts  # 1.2e-6 beside 7.76: both 3 decimals
    assert synth["p2p_icp"] == "**0.000**"
    assert not any("e-0" in t for t in texts)


def test_rows_are_grouped_the_same_in_markdown_html_and_latex(page):
    wd, suite, out = page
    md = (out / "suite.md").read_text()
    head, body = _md_table(md, "Registration against the ground truth")
    order = [row[0] for row in body]
    # floors, peers, teachers, learned: whatever the suite listed
    assert order == ["identity", "constant_motion", "o3d_p2l", "kiss_icp", "p2p_icp", "difficp"]
    tex = (out / "suite.tex").read_text()
    body = tex.split("\\hline\n", 1)[1].split("\\end{tabular}")[0].strip().splitlines()
    tex_cells = [[c.strip() for c in line.rstrip(" \\").split(" & ")] for line in body if "&" in line]
    assert [c[0].replace("\\_", "_") for c in tex_cells] == order  # names as logged, underscores escaped
    rte = _column(md, "Registration against the ground truth", f"{STREET} RTE")
    as_md = {c[0].replace("\\_", "_"): c[1].replace("$^\\dagger$", "\u2020").replace("\\textbf{", "**").replace("}", "**")
             for c in tex_cells}
    assert as_md == rte  # the same numbers and marks as the Markdown


def test_protocol_line_is_short_and_names_the_overrides(page):
    wd, suite, out = page
    md = (out / "suite.md").read_text()
    protocols = re.findall(r"^Protocol: .*$", md, flags=re.M)
    assert protocols
    hexid = re.compile(r"\b[0-9a-f]{32}\b")
    for p in protocols:
        assert len(hexid.findall(p)) == 1 and suite in p  # the suite id, no run ids
        assert re.search(r"runs: \d+ MLflow runs \(each listed in runs.csv\)\[\^runs-\d+\]", p)
        assert OVERRIDE in p  # every table here shows difficp
    notes = re.findall(r"^\[\^runs-\d+\]: MLflow runs behind .*$", md, flags=re.M)
    assert len(notes) == len(protocols) and all(len(hexid.findall(n)) >= 6 for n in notes)
    assert OVERRIDE in md.split("##", 1)[0]  # the suite's own line says it too, beside the preset
    html = (out / "index.html").read_text()
    assert html.count("<details>") == html.count('<dl class="protocol">') > 0
    runs = pd.read_csv(out / "runs.csv")
    tr = Tracker(default_uri(wd), "bench", fallback=False)
    cells = {c.run_id for cs in tr.cells(suite).values() for c in cs}
    assert set(runs.run_id) == cells and set(runs.suite) == {suite}
    assert {"item", "method", "dataset"} <= set(runs.columns)


def test_the_store_is_named_not_given_as_a_temporary_path(page):
    wd, suite, out = page
    for name in ("suite.md", "index.html"):
        text = (out / name).read_text()
        assert str(wd) not in text and "sqlite://" not in text
        assert "store: local store mlflow.db" in text


def test_cells_from_several_commits_or_a_dirty_tree_are_a_warning(tmp_path):
    clean = _store(tmp_path, "a_t", commit=("a" * 40, "false"), datasets=(SYNTH,))
    dirty = _store(tmp_path, "b_t", commit=("b" * 40, "true"), datasets=(STREET,))
    render(default_uri(tmp_path), clean, tmp_path / "one")
    assert "Warning" not in (tmp_path / "one" / "suite.md").read_text()
    render(default_uri(tmp_path), f"{clean},{dirty}", tmp_path / "two")
    md = (tmp_path / "two" / "suite.md").read_text()
    warning = next(line for line in md.splitlines() if "Warning" in line)
    assert "a" * 12 in warning and "b" * 12 + " (dirty)" in warning and "uncommitted" in warning


def test_a_cell_from_before_the_bound_gets_it_from_its_pairs(tmp_path):
    old = _store(tmp_path, "old_t", logged_bound=False)
    render(default_uri(tmp_path), old, tmp_path / "rep")
    md = (tmp_path / "rep" / "suite.md").read_text()
    rte = _column(md, "Registration against the ground truth", f"{STREET} RTE")
    rte_p2l, _ = _errors("o3d_p2l", STREET)
    assert rte["o3d_p2l"].rstrip("\u2020") == f"{np.mean(rte_p2l[3:]):.2f} (3 failed)"


LATEX = shutil.which("pdflatex")
NO_LATEX = ("no LaTeX engine here (Debian: apt-get install -y --no-install-recommends texlive-latex-base; make test "
            "installs it as root, .ci/run through it): the rendered .tex is not compiled")


def compile_tex(folder: Path, fragment: str) -> Path:
    """``fragment`` (a rendered .tex) \\input into a bare article and compiled by pdflatex; the PDF."""
    (folder / "fragment.tex").write_text(fragment)
    (folder / "doc.tex").write_text("\\documentclass{article}\n\\begin{document}\n\\input{fragment.tex}\n"
                                    "\\end{document}\n")
    r = subprocess.run([LATEX, "-interaction=nonstopmode", "-halt-on-error", "doc.tex"], cwd=folder,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:]
    pdf = folder / "doc.pdf"
    assert pdf.stat().st_size > 1000
    return pdf


@pytest.mark.skipif(LATEX is None, reason=NO_LATEX)
def test_suite_tex_compiles(page, tmp_path):
    wd, suite, out = page
    tex = (out / "suite.tex").read_text()
    assert "RTE$^{GT}$ (m)" in tex and "o3d\\_p2l" in tex and "o3d-p2l" not in tex
    compile_tex(tmp_path, tex)


@pytest.mark.skipif(LATEX is None, reason=NO_LATEX)
def test_paper_tex_of_every_paper_table_compiles(tmp_path):
    """Every table the paper page can hold, from the hand-built rows of the paper-table tests."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from test_report_paper import (ablation_rows, algorithms, benchmark_rows, gt_step_rows,  # noqa: E402
                                   termination_rows)

    from bench.report.paper import paper_tables
    from bench.report.paper.page import paper_tex

    tables = paper_tables({"algorithms": algorithms(), "ground_truth_step": gt_step_rows(),
                           "termination": termination_rows(), "benchmarks": benchmark_rows(),
                           "ablation_processors": ablation_rows("processor", ["mpnn", "pgn"]),
                           "ablation_hints": ablation_rows("hints", ["P2", "P12"]),
                           "ablation_teacher_forcing": ablation_rows("teacher_forcing", ["0.1", "0.5"])})
    tex = paper_tex(tables, "every table")
    assert tex.count("\\begin{tabular}") == len(tables) == 14 and "\\textsuperscript" not in tex
    compile_tex(tmp_path, tex)
