"""Tables and figures rendered from logged runs only (never typed by hand).

``render()`` reads one suite back from MLflow (its finished child runs; cells that
were superseded by a resume are left out) and writes, under ``out_dir``:
``suite.md`` (one table per dataset), ``suite.csv`` (every metric of every cell),
``suite.tex`` (the main table), ``rte_rre.png``, where models logged per-step
errors, ``step_mse.png``, where the datasets form a sweep the robustness figures
(``rr_vs_rotation*.png``, ``rr_vs_noise_*.png``, :mod:`bench.report.robustness`), and
``index.html``: all of them on one self-contained page (:mod:`bench.report.html`).
Suites are picked by id (``--suite``/``--runs``) or by the experiment they ran
(``--experiment``); several seeds of one cell are averaged (:mod:`bench.report.select`).
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from ..api import BenchError
from ..cache import atomic_write_bytes, atomic_write_text
from ..config import experiment_tables
from ..tracking import SUITE_TAG, Tracker, resolve_uri
from . import calibration, robustness
from .figures import STEP_MSE_CAPTION, plot_step_mse
from .html import MISSING, Block, page
from .index import manifest
from .protocol import line, statistic
from .runs import attach, cell_rows, require_store
from .select import label_datasets, merge_seeds, suites_of_experiment
from .tables import SECTIONS, markdown_table, paper_tables

#: (column title, metric key, format) of the main table
MAIN_COLUMNS: list[tuple[str, str, str]] = [
    ("RTE^GT (m)", "gt/rte_m", "{:.3f}"),
    ("RRE^GT (deg)", "gt/rre_deg", "{:.3f}"),
    ("RR^GT (%)", "gt/rr", "{:.1f}"),
    ("RTE^T (m)", "teacher/rte_m", "{:.3f}"),
    ("RRE^T (deg)", "teacher/rre_deg", "{:.3f}"),
    ("MSE^GT x/y/z (m^2)", "gt/mse", "{:.3g}"),
    ("F1^GT", "gt/f1", "{:.2f}"),
    ("MSE^t median", "step/mse_median", "{:.3g}"),
    ("steps", "steps/mean", "{:.1f}"),
    ("s / pair", "time/s_per_pair", "{:.4f}"),
    ("params", "model/params", "{:,.0f}"),
]


def _fmt(row: dict[str, Any], key: str, fmt: str) -> str:
    if key == "gt/mse":
        vals = [row.get(f"gt/mse_{a}") for a in "xyz"]
        if any(v is None or (isinstance(v, float) and math.isnan(v)) for v in vals):
            return "n/a"
        return "/".join(fmt.format(v) for v in vals)
    v = row.get(key)
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    std = row.get(f"{key}#std")
    if std is not None and not (isinstance(std, float) and math.isnan(std)):
        return f"{fmt.format(v)} ± {fmt.format(std)}"
    return fmt.format(v)


def load_suites(uri: str | None = None, suites: str = "last", experiment: str = "bench", name: str | None = None):
    """Several suites as one report: ``suites`` is ``last``, a suite id or ``sweep:<id>`` (every
    suite of a ``bench run -m`` sweep), or several of them joined by commas; or, with ``name``, the suites
    that ran ``experiment=<name>`` (the latest of each config and seed). One dataset built with
    different settings in different suites gets one label per setting; the same cell from
    several seeds is their mean and std (:mod:`bench.report.select`)."""
    uri = resolve_uri(uri)
    require_store(uri)
    tracker = Tracker(uri, experiment, fallback=False)
    if name is not None:
        runs = suites_of_experiment(tracker, name)
        ids = [r.info.run_id for r in runs]
    else:
        ids = []
        for item in (s.strip() for s in suites.split(",")):
            if not item:
                continue
            if item.startswith("sweep:"):
                sweep = item.split(":", 1)[1]
                found = tracker.client.search_runs(
                    [tracker.experiment_id], order_by=["attributes.start_time ASC"],
                    filter_string=f"tags.`{SUITE_TAG}` = 'suite' and tags.`bench.sweep` = '{sweep}'")
                if not found:
                    raise BenchError(f"bench report --suite {item}: no suite of that sweep in the store {uri}")
                ids += [r.info.run_id for r in found]
            else:
                ids.append(tracker.last_suite("bench report") if item == "last" else item)
        ids = list(dict.fromkeys(ids))
        if not ids:
            raise BenchError(f"bench report --suite {suites!r}: no suite id in it")
    runs, rows = [], []
    for sid in ids:
        run = tracker.get_suite(sid, "bench report --suite ")
        runs.append(run)
        rows += [{**r, "suite": sid} for r in cell_rows(tracker, sid)]
    label_datasets(runs, rows)
    rows = merge_seeds(rows, explicit=name is None)
    return tracker, runs, rows


def _order(rows: list[dict[str, Any]], methods: list[str]) -> list[dict[str, Any]]:
    rank = {m: i for i, m in enumerate(methods)}
    return sorted(rows, key=lambda r: (rank.get(r["method"], 10**6), r["method"]))


def method_order(runs) -> list[str]:
    """The methods in the order the suites list them."""
    import json

    methods: list[str] = []
    for r_ in runs:
        try:
            methods += [m for m in json.loads(r_.data.params.get("methods", "[]")) if m not in methods]
        except ValueError:
            pass
    return methods


def title_of(runs) -> str:
    return f"Suite {runs[0].info.run_id}" if len(runs) == 1 else f"Suites {', '.join(r_.info.run_id for r_ in runs)}"


def suite_lines(runs, rows: list[dict[str, Any]], uri: str) -> list[str]:
    """One line per suite (what, where, status, seed, preset, commit), then what the columns mean."""
    params = runs[0].data.params
    protocol = params.get("rr_protocol", "paper")
    thr = {"paper": "RTE < 2 m and RRE < 0.6 deg", "geotransformer": "RTE < 2 m and RRE < 5 deg"}.get(protocol, protocol)
    lines = []
    for r_ in runs:
        tags, ps = r_.data.tags, r_.data.params
        datasets = sorted({row["dataset"] for row in rows
                           if r_.info.run_id in (row.get("suites") or [row.get("suite", r_.info.run_id)])})
        lines.append(f"{'suite ' + r_.info.run_id + ' (' + ', '.join(datasets) + '): ' if len(runs) > 1 else ''}"
                     f"{r_.info.run_name or ''}; store: `{uri}`; status {r_.info.status}; seed {tags.get('bench.seed', '?')}; "
                     f"preset {ps.get('preset.name', '?')}; commit {tags.get('bench.git_commit', '?')[:12]}")
    return lines + [
        f"RR^GT: percentage of test pairs with {thr} ({protocol} protocol).",
        "Means are over **all** test pairs (a pair a method could not register keeps its error); "
        "means over registered pairs only are the `*_registered` columns of `suite.csv`.",
        "^GT: against the dataset's ground truth; ^T: against the teacher (the algorithm a NAR model was trained on, "
        "on the same pairs); MSE^t: per-step error of a model's trajectory against the teacher's.",
    ]


def dataset_tables(rows: list[dict[str, Any]], methods: list[str], missing: str = "n/a") -> list[dict[str, Any]]:
    """One table per dataset (label): ``{"title", "table", "rows", "note"}``; a cell that did not
    finish shows its status and error."""
    by_ds: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        by_ds.setdefault(r["dataset"], []).append(r)
    out = []
    for ds, drows in by_ds.items():
        sim = " (simulated)" if any(r["simulated"] for r in drows) else ""
        body = []
        for r in _order(drows, methods):
            if r["status"] != "FINISHED":
                body.append([(r["method"], False), (r["kind"], False), (f"{r['status']}: {r['error'][:80]}", False)]
                            + [("", False)] * (len(MAIN_COLUMNS) - 1))
                continue
            body.append([(r["method"], False), (r["kind"], False)]
                        + [(_fmt(r, k, f), False) for _, k, f in MAIN_COLUMNS])
        elsewhere = [f"{r['method']} on {r['train_dataset']}" for r in drows
                     if r.get("train_dataset") and r["train_dataset"] != r.get("dataset_name", ds)]
        out.append({"title": f"{ds}{sim}", "table": {"header": ["method", "kind"] + [c[0] for c in MAIN_COLUMNS],
                                                     "body": body},
                    "rows": [r for r in drows if r["status"] == "FINISHED"],
                    "note": f"Trained on another dataset, tested here: {', '.join(elsewhere)}." if elsewhere else ""})
    return out


def markdown(runs, rows: list[dict[str, Any]], uri: str) -> str:
    runs = runs if isinstance(runs, (list, tuple)) else [runs]
    methods = method_order(runs)
    lines = [f"# {title_of(runs)}", ""] + [f"- {s}" for s in suite_lines(runs, rows, uri)] + [""]
    keys = {t: [k for _, k in cols] for t, cols, _, _ in SECTIONS}
    lines += ["## Paper-style tables", "", "Best value of each column in bold (floor rows, the references every "
              "method must beat, are never marked). Datasets marked simulated in the per-dataset tables below are "
              "not real scans.", ""]
    for title, t in paper_tables(rows, methods):
        lines += [f"### {title}", ""] + markdown_table(t) + ["", line(t["rows"], statistic(keys[title])), ""]
    lines += ["## Per dataset", ""]
    for d in dataset_tables(rows, methods):
        lines += [f"### {d['title']}", ""] + markdown_table(d["table"]) + [""]
        if d["note"]:
            lines += [d["note"], ""]
        lines += [line(d["rows"], statistic([k for _, k, _ in MAIN_COLUMNS])), ""]
    return "\n".join(lines)


def latex(rows: list[dict[str, Any]]) -> str:
    cols = MAIN_COLUMNS[:3]
    out = ["\\begin{tabular}{ll" + "c" * len(cols) + "}", "Dataset & Method & " + " & ".join(c[0] for c in cols) + " \\\\ \\hline"]
    for r in sorted(rows, key=lambda r: (r["dataset"], r["method"])):
        if r["status"] == "FINISHED":
            out.append(f"{r['dataset']} & \\texttt{{{r['method'].replace('_', '-')}}} & "
                       + " & ".join(_fmt(r, k, f) for _, k, f in cols) + " \\\\")
    out.append("\\end{tabular}")
    return "\n".join(out)


def plot_rte_rre(rows: list[dict[str, Any]], path: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ok = [r for r in rows if r["status"] == "FINISHED" and "gt/rte_m" in r]
    if not ok:
        return None
    datasets = sorted({r["dataset"] for r in ok})
    methods = sorted({r["method"] for r in ok})
    width = min(16.0, max(7.0, 1.5 + 0.3 * len(methods) * len(datasets)))
    fig, axes = plt.subplots(2, 1, figsize=(width, 7.5), sharex=True)
    width = 0.8 / max(1, len(datasets))
    for ax, key, title in ((axes[0], "gt/rte_m", "RTE$^{GT}$ (m)"), (axes[1], "gt/rre_deg", "RRE$^{GT}$ (deg)")):
        for d_i, ds in enumerate(datasets):
            vals = [next((r.get(key, np.nan) for r in ok if r["method"] == m and r["dataset"] == ds), np.nan) for m in methods]
            ax.bar(np.arange(len(methods)) + d_i * width, vals, width, label=ds)
        ax.set_xticks(np.arange(len(methods)) + width * (len(datasets) - 1) / 2)
        ax.set_xticklabels(methods, rotation=30, ha="right", fontsize=8)
        ax.set_yscale("log")
        ax.grid(axis="y", alpha=0.3)
        ax.set_title(title + " (mean over all pairs, lower is better)", fontsize=9)
    axes[0].legend(fontsize=7, ncol=min(4, len(datasets)))
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def render(uri: str | None = None, suite: str = "last", out_dir: str | os.PathLike = "reports",
           experiment: str = "bench", name: str | None = None) -> list[Path]:
    """Render the report of the suites ``suite`` (or of the suites that ran ``experiment=<name>``)
    into ``out_dir``; returns the paths written (``index.html`` last). ``experiment`` is the MLflow
    experiment that holds them."""
    import pandas as pd

    uri = resolve_uri(uri)
    if name == calibration.NAME:
        return calibration.render(uri, out_dir, experiment, name)
    if name is not None and experiment_tables(name):
        from .paper_page import render_paper

        return render_paper(uri, out_dir, experiment, name)
    tracker, runs, rows = load_suites(uri, suite, experiment, name)
    run = runs[0]
    if not rows:
        raise BenchError(f"suite {run.info.run_id} has no cells to report")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise BenchError(f"bench report --out {out}: that is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    paths = [atomic_write_text(out / "suite.md", markdown(runs, rows, uri))]
    csv = pd.DataFrame([{k: v for k, v in r.items() if k not in ("data_setting", "method_cfg")} for r in rows]).to_csv(index=False)
    paths.append(atomic_write_text(out / "suite.csv", csv))
    paths.append(atomic_write_text(out / "suite.tex", latex(rows)))
    figures: list[dict[str, Any]] = []
    done = [r for r in rows if r["status"] == "FINISHED"]
    p = plot_rte_rre(rows, out / "rte_rre.png")
    if p is not None:
        figures.append({"path": p, "title": "RTE and RRE per method and dataset", "rows": done,
                        "stat": "means over all test pairs", "caption": "RTE^GT (m, top) and RRE^GT (deg, bottom), "
                        "mean over all test pairs, one bar per dataset; log axis."})
    p, step_rows = plot_step_mse(tracker, rows, out / "step_mse.png")
    if p is not None:
        figures.append({"path": p, "title": "Per-step error against the teacher, MSE^t", "rows": step_rows,
                        "stat": "every model step of every test pair", "caption": STEP_MSE_CAPTION})
    figures += robustness.figures(tracker, rows, out, method_order(runs))
    paths += [f["path"] for f in figures]
    paths.append(atomic_write_text(out / "index.html", html_page(runs, rows, uri, figures)))

    paths.insert(-1, manifest(out, title_of(runs), runs, paths,
                              "bench report " + (f"--experiment {name}" if name else f"--runs {','.join(r.info.run_id for r in runs)}")))
    attach(tracker, runs, paths)
    return paths


def html_page(runs, rows: list[dict[str, Any]], uri: str, figures: list[dict[str, Any]]) -> str:
    """``index.html``: the tables of ``suite.md`` and every figure, each with its protocol."""
    methods = method_order(runs)
    keys = {t: [k for _, k in cols] for t, cols, _, _ in SECTIONS}
    blocks = [Block("heading", "Paper-style tables"),
              Block("note", f"Best value of each column in bold (floor rows are never marked); {MISSING}: no run "
                            "of that method on that dataset; n/a: the run did not log that metric.")]
    blocks += [Block("table", title, t["rows"], statistic(keys[title]), table=t)
               for title, t in paper_tables(rows, methods, missing=MISSING)]
    blocks.append(Block("heading", "Per dataset"))
    for d in dataset_tables(rows, methods, missing=MISSING):
        blocks.append(Block("table", d["title"], d["rows"], statistic([k for _, k, _ in MAIN_COLUMNS]), table=d["table"]))
        if d["note"]:
            blocks.append(Block("note", d["note"]))
    if figures:
        blocks.append(Block("heading", "Figures"))
        blocks += [Block("figure", f["title"], f["rows"], f["stat"], image=f["path"], caption=f["caption"])
                   for f in figures]
    return page(f"bench report: {title_of(runs)}" if len(runs) <= 3 else f"bench report: {len(runs)} suites",
                [t.replace("`", "").replace("**", "") for t in suite_lines(runs, rows, uri)], blocks)
