"""Tables and figures rendered from logged runs only (never typed by hand).

``render()`` reads one suite back from MLflow (its finished child runs; cells that
were superseded by a resume are left out) and writes, under ``out_dir``:
``suite.md`` (one table per dataset), ``suite.csv`` (every metric of every cell),
``suite.tex`` (the main table), ``rte_rre.png`` and, where models logged per-step
errors, ``step_mse.png``.
"""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Any

from ..api import BenchError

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
    return fmt.format(v)


def load_suite(uri: str | None = None, suite: str = "last", experiment: str = "bench"):
    """The suite run and a list of cell rows ``{method, dataset, kind, status, metrics...}``."""
    from ..tracking import Tracker, resolve_uri

    uri = resolve_uri(uri)
    require_store(uri)
    tracker = Tracker(uri, experiment, fallback=False)
    suite_id = tracker.last_suite("bench report") if suite == "last" else suite
    run = tracker.get_suite(suite_id, "bench report --suite ")
    return tracker, run, _rows(tracker, suite_id)


def load_suites(uri: str | None = None, suites: str = "last", experiment: str = "bench"):
    """Several suites as one table: ``suites`` is ``last``, a suite id, ids joined by commas,
    or ``sweep:<id>`` (every suite of a ``bench run -m`` sweep). Each dataset must come from
    one suite only (the suites of a dataset split, e.g. one per dataset run side by side)."""
    from ..tracking import SUITE_TAG, Tracker, resolve_uri

    uri = resolve_uri(uri)
    require_store(uri)
    tracker = Tracker(uri, experiment, fallback=False)
    if suites.startswith("sweep:"):
        sweep = suites.split(":", 1)[1]
        found = tracker.client.search_runs([tracker.experiment_id],
                                           filter_string=f"tags.`{SUITE_TAG}` = 'suite' and tags.`bench.sweep` = '{sweep}'",
                                           order_by=["attributes.start_time ASC"])
        if not found:
            raise BenchError(f"bench report --suite {suites}: no suite of that sweep in the store {uri}")
        ids = [r.info.run_id for r in found]
    else:
        ids = list(dict.fromkeys(tracker.last_suite("bench report") if s == "last" else s.strip()
                                 for s in suites.split(",") if s.strip()))
    runs, rows, owner = [], [], {}
    for sid in ids:
        run = tracker.get_suite(sid, "bench report --suite ")
        runs.append(run)
        for r in _rows(tracker, sid):
            if r["dataset"] in owner and owner[r["dataset"]] != sid:
                raise BenchError(f"bench report --suite {suites}: dataset {r['dataset']} is in suites {owner[r['dataset']]} "
                                 f"and {sid}; report them one at a time (means over seeds are not rendered yet)")
            owner[r["dataset"]] = sid
            rows.append({**r, "suite": sid})
    return tracker, runs, rows


def _rows(tracker, suite_id: str) -> list[dict[str, Any]]:
    rows = []
    for key, cells in tracker.cells(suite_id).items():
        runs = [tracker.client.get_run(c.run_id) for c in cells]
        finished = [r for r in runs if r.info.status == "FINISHED" and r.data.tags.get("bench.superseded") != "true"]
        chosen = finished[0] if finished else runs[0]
        tags = chosen.data.tags
        rows.append({
            "method": tags.get("bench.method", key.split("|")[0]),
            "dataset": tags.get("bench.dataset", key.split("|")[-1]),
            "kind": tags.get("bench.method_kind", ""),
            "simulated": tags.get("bench.simulated") == "true",
            "status": chosen.info.status,
            "error": tags.get("bench.error", ""),
            "run_id": chosen.info.run_id,
            "teacher": tags.get("bench.teacher", ""),
            "train_dataset": tags.get("bench.train_dataset", ""),
            **dict(chosen.data.metrics),
        })
    return rows


def require_store(uri: str) -> None:
    """Reading never creates a store: a local SQLite store that does not exist is an error."""
    if uri.startswith("sqlite:///"):
        path = Path(uri[len("sqlite:///"):])
        if not path.exists():
            raise BenchError(f"no tracking store at {path}: run `bench run` there first, or pass --workdir "
                             "(or --tracking-uri / MLFLOW_TRACKING_URI) to the store that holds the suite")


def _order(rows: list[dict[str, Any]], methods: list[str]) -> list[dict[str, Any]]:
    rank = {m: i for i, m in enumerate(methods)}
    return sorted(rows, key=lambda r: (rank.get(r["method"], 10**6), r["method"]))


def markdown(runs, rows: list[dict[str, Any]], uri: str) -> str:
    import json

    runs = runs if isinstance(runs, (list, tuple)) else [runs]
    run = runs[0]
    params = run.data.params
    methods: list[str] = []
    for r_ in runs:
        try:
            methods += [m for m in json.loads(r_.data.params.get("methods", "[]")) if m not in methods]
        except ValueError:
            pass
    protocol = params.get("rr_protocol", "paper")
    thr = {"paper": "RTE < 2 m and RRE < 0.6 deg", "geotransformer": "RTE < 2 m and RRE < 5 deg"}.get(protocol, protocol)
    title = f"# Suite {run.info.run_id}" if len(runs) == 1 else f"# Suites {', '.join(r_.info.run_id for r_ in runs)}"
    lines = [title, ""]
    for r_ in runs:
        tags, ps = r_.data.tags, r_.data.params
        datasets = sorted({row["dataset"] for row in rows if row.get("suite", r_.info.run_id) == r_.info.run_id})
        lines.append(f"- {'suite ' + r_.info.run_id + ' (' + ', '.join(datasets) + '): ' if len(runs) > 1 else ''}"
                     f"{r_.info.run_name or ''}; store: `{uri}`; status {r_.info.status}; seed {tags.get('bench.seed', '?')}; "
                     f"preset {ps.get('preset.name', '?')}; commit {tags.get('bench.git_commit', '?')[:12]}")
    lines += [
        f"- RR^GT: percentage of test pairs with {thr} ({protocol} protocol).",
        "- Means are over **all** test pairs (a pair a method could not register keeps its error); "
        "means over registered pairs only are the `*_registered` columns of `suite.csv`.",
        "- ^GT: against the dataset's ground truth; ^T: against the teacher (the algorithm a NAR model was trained on, "
        "on the same pairs); MSE^t: per-step error of a model's trajectory against the teacher's.",
        "",
    ]
    from .tables import paper_sections

    lines += ["## Paper-style tables", "", "Best value of each column in bold (floor rows, the references every "
              "method must beat, are never marked). Datasets marked simulated in the per-dataset tables below are "
              "not real scans.", ""] + paper_sections(rows, methods)
    lines += ["## Per dataset", ""]
    by_ds: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        by_ds.setdefault(r["dataset"], []).append(r)
    for ds, drows in by_ds.items():
        sim = " (simulated)" if any(r["simulated"] for r in drows) else ""
        lines += [f"### {ds}{sim}", "", "| method | kind | " + " | ".join(c[0] for c in MAIN_COLUMNS) + " |",
                  "|---|---|" + "---|" * len(MAIN_COLUMNS)]
        for r in _order(drows, methods):
            if r["status"] != "FINISHED":
                lines.append(f"| {r['method']} | {r['kind']} | {r['status']}: {r['error'][:80]} |" + " |" * (len(MAIN_COLUMNS) - 1))
                continue
            lines.append(f"| {r['method']} | {r['kind']} | " + " | ".join(_fmt(r, k, f) for _, k, f in MAIN_COLUMNS) + " |")
        elsewhere = [f"{r['method']} on {r['train_dataset']}" for r in drows
                     if r.get("train_dataset") and r["train_dataset"] != ds]
        lines.append("")
        if elsewhere:
            lines += [f"Trained on another dataset, tested here: {', '.join(elsewhere)}.", ""]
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
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_step_mse(tracker, rows: list[dict[str, Any]], path: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    series = []
    for r in rows:
        if r["status"] != "FINISHED" or "step/mse_median" not in r:
            continue
        try:
            text = tracker.client.download_artifacts(r["run_id"], "step_mse.txt", dst_path=None)
            vals = np.loadtxt(text, ndmin=1)
        except Exception:  # noqa: BLE001 - a missing artifact is skipped, not fatal
            continue
        series.append((f"{r['method']}\n{r['dataset']}", vals))
    if not series:
        return None
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(series)), 4))
    ax.boxplot([np.clip(v, 1e-12, None) for _, v in series], whis=1.5)
    ax.set_xticks(range(1, len(series) + 1))
    ax.set_xticklabels([s for s, _ in series], rotation=45, ha="right", fontsize=7)
    ax.set_yscale("log")
    ax.set_ylabel("MSE$^t$ per step (m$^2$)")
    ax.set_title("Per-step error against the teacher (box: IQR, whiskers: 1.5 IQR)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def render(uri: str | None = None, suite: str = "last", out_dir: str | os.PathLike = "reports",
           experiment: str = "bench") -> list[Path]:
    """Render the suite's report; returns the paths written."""
    import pandas as pd

    from ..cache import atomic_write_text
    from ..tracking import resolve_uri

    uri = resolve_uri(uri)
    tracker, runs, rows = load_suites(uri, suite, experiment)
    run = runs[0]
    if not rows:
        raise BenchError(f"suite {run.info.run_id} has no cells to report")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [atomic_write_text(out / "suite.md", markdown(runs, rows, uri))]
    csv = pd.DataFrame(rows).to_csv(index=False)
    paths.append(atomic_write_text(out / "suite.csv", csv))
    paths.append(atomic_write_text(out / "suite.tex", latex(rows)))
    for p in (plot_rte_rre(rows, out / "rte_rre.png"), plot_step_mse(tracker, rows, out / "step_mse.png")):
        if p is not None:
            paths.append(p)
    try:  # the rendered report beside the suite's runs, as the parent runs' artifacts (report/)
        for r_ in runs:
            for p in paths:
                tracker.log_file(r_.info.run_id, p, "report")
    except Exception as e:  # noqa: BLE001 - a read-only store still gets its files on disk
        print(f"bench: warning: could not attach the report to suite {run.info.run_id}: {e}", file=sys.stderr)
    return paths
