"""``bench report --experiment paper``: every table and figure of the paper, from the suites of a
tables run (``bench run experiment=paper``, :mod:`bench.runner.tables`), on one page.

Which suites: those of the newest tables run (tag ``bench.group``) that ran each table experiment;
a table experiment that run lacks is taken from the newest suites that ran it alone
(``bench run experiment=algorithms``). Several seeds of one cell are averaged. What is written
under ``out``: ``paper.md`` (every table with its caption and protocol), ``paper.tex`` (the LaTeX
tables), ``paper.csv`` (every shown cell), the figures (PNG) and ``index.html``, the page.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from ...api import BenchError
from ...config import experiment_tables
from ...tracking import SUITE_TAG, Tracker
from .. import robustness
from ..figures import plot_box_groups, plot_step_mse, step_values
from ..grid import MISSING, WORSE_SIGN
from ..page import Page, Section, output_folder, write
from ..rows import is_plus, setting
from ..runs import cell_rows, require_store, store_label
from ..select import label_datasets, merge_seeds, suites_of_experiment
from ..text import csv_rows, latex_table, legend
from ..text import tex as tex_escape
from ..trajectory import plot_trajectory, trajectory_caption
from . import paper_tables
from .ablations import HINT_ORDER, PROCESSORS

#: a figure's caption for the per-step box plots (the paper's Fig. "intermediate box plots")
STEP_CAPTION = ("Per-step MSE^t (m^2) of each NAR model's predicted moved source against its teacher's, over every "
                "step of every test pair, per model and dataset (the paper's box plots of intermediate steps): box = "
                "IQR, line = median, whiskers = 1.5 IQR; outliers above the axis are drawn at its top as triangles with "
                "their count.")


def group_suites(tracker, name: str, tables: list[str]) -> tuple[dict[str, list], str | None]:
    """``{table: [suite runs]}`` and the tables run's group id they come from (None: none)."""
    found = tracker.client.search_runs([tracker.experiment_id], order_by=["attributes.start_time DESC"],
                                       filter_string=f"tags.`{SUITE_TAG}` = 'suite' and tags.`bench.group` != ''",
                                       max_results=10000)
    groups = [r.data.tags.get("bench.group") for r in found if r.data.params.get("name") in tables]
    group = groups[0] if groups else None
    out: dict[str, list] = {}
    for t in tables:
        runs = [r for r in found if r.data.tags.get("bench.group") == group and r.data.params.get("name") == t
                and r.info.status == "FINISHED"]
        if not runs:
            try:
                runs = suites_of_experiment(tracker, t)
            except BenchError:
                runs = []
        if runs:
            out[t] = sorted(runs, key=lambda r: r.info.start_time)
    return out, group


def table_rows(tracker, runs: list) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for r_ in runs:
        rows += [{**row, "suite": r_.info.run_id} for row in cell_rows(tracker, r_.info.run_id)]
    label_datasets(runs, rows)
    return merge_seeds(rows, explicit=False)


def _load_json(tracker, run_id: str, path: str) -> dict[str, Any] | None:
    text = tracker.load_text(run_id, path)
    if not text:
        return None
    try:
        return json.loads(text)
    except ValueError:
        return None


def figures(tracker, by_table: dict[str, list[dict[str, Any]]], out: Path) -> list[dict[str, Any]]:
    """Every figure the logged runs support: ``[{"path", "title", "caption", "rows", "stat"}]``."""
    made: list[dict[str, Any]] = []
    algo = [r for r in by_table.get("algorithms", []) if r["status"] == "FINISHED"]
    nar = [r for r in algo if r.get("teacher")]
    if nar:
        p, drawn = plot_step_mse(tracker, nar, out / "paper_step_mse.png")
        if p is not None:
            made.append({"path": p, "title": "Fig. intermediate_box_plots: per-step MSE^t of every NAR model",
                         "caption": STEP_CAPTION, "rows": drawn, "stat": "every model step of every test pair"})
    # the qualitative figure: the teacher beside its NAR model, step by step, on one pair per dataset
    for ds in dict.fromkeys(r["dataset"] for r in nar):
        row = next((r for r in nar if r["dataset"] == ds and r["method"] == "naricp_p2pv2"),
                   next((r for r in nar if r["dataset"] == ds), None))
        traj = _load_json(tracker, row["run_id"], "trajectory.json") if row else None
        if traj is None:
            continue
        slug = ds.replace("@", "_at_").replace(".", "_")
        try:
            p = plot_trajectory(traj, out / f"paper_steps_{slug}.png")
        except ValueError as e:
            print(f"bench: warning: trajectory of {row['method']} on {ds} not drawn: {e}", file=sys.stderr)
            continue
        made.append({"path": p, "title": f"Fig. intermediate: {row['teacher']} and {row['method']} step by step on {ds}",
                     "caption": trajectory_caption(traj), "rows": [row], "stat": "one test pair"})
    # ablation box plots (the paper's processor and teacher-forcing figures; hints too)
    for table, key, title in (("ablation_processors", "processor", "Fig. ablation_model: MSE^t per processor"),
                              ("ablation_teacher_forcing", "teacher_forcing",
                               "Fig. ablation_teacher: MSE^t per teacher-forcing probability"),
                              ("ablation_hints", "hints", "MSE^t per hint configuration")):
        rows = [r for r in by_table.get(table, []) if r["status"] == "FINISHED" and r.get("teacher")
                and not is_plus(r)]
        order = {"processor": list(PROCESSORS), "hints": list(HINT_ORDER)}.get(key)

        def rank(r: dict[str, Any]) -> tuple:
            value = setting(r, key)
            if order is not None:
                return (order.index(value) if value in order else len(order), value)
            try:
                return (float(value), value)
            except ValueError:
                return (float("inf"), value)

        for ds in dict.fromkeys(r["dataset"] for r in rows):
            series, drawn = [], []
            for r in sorted(rows, key=rank):
                if r["dataset"] != ds:
                    continue
                vals = step_values(tracker, r)
                if vals.size:
                    value = setting(r, key)
                    name = {"processor": PROCESSORS.get(value, value), "teacher_forcing": f"P_T = {value}",
                            "hints": value}[key]
                    series.append((name, vals))
                    drawn.append(r)
            if not series:
                continue
            p = plot_box_groups(series, out / f"paper_{table}_{ds.replace('@', '_at_').replace('.', '_')}.png",
                                f"{title} ({ds}; the models without the ground-truth step)")
            made.append({"path": p, "title": f"{title} ({ds})", "rows": drawn,
                         "stat": "every model step of every test pair",
                         "caption": "Per-step MSE^t (m^2) against the teacher of each model's steps on every test pair; "
                                    "median and IQR under each box; outliers above the axis as triangles with their "
                                    "count."})
    rob = by_table.get("robustness", [])
    if rob:
        made += robustness.figures(tracker, rob, out, None)
    return made


def paper_tex(tables: list[dict[str, Any]], comment: str) -> str:
    """``paper.tex``: each table (page entries, :func:`bench.report.paper.paper_tables`) as a LaTeX ``table`` with
    its caption, its legend and its paper label, under a comment line; plain LaTeX, no package."""
    tex = [f"% {comment}"]
    for t in tables:
        tex += ["", f"% {t['title']}", "\\begin{table}[h]\\centering", f"\\caption{{{tex_escape(t['caption'])}}}",
                latex_table(t["table"]), *[tex_escape(text) + "\\par" for text in legend(t["table"])],
                f"\\label{{{t['id']}}}", "\\end{table}"]
    return "\n".join(tex) + "\n"


def paper_page(tracker, uri: str, name: str, out_dir: str | Path) -> tuple[Path, Page, list]:
    """The output folder, the page of tables experiment ``name`` (its figures drawn into that folder) and
    the suite runs it reads."""
    names = experiment_tables(name)
    if not names:
        raise BenchError(f"experiment {name} lists no tables")
    suites, group = group_suites(tracker, name, names)
    if not suites:
        raise BenchError(f"bench report --experiment {name}: no finished suite of its tables ({', '.join(names)}) in "
                         f"the store {uri} (run `bench run experiment={name}` first)")
    by_table = {t: table_rows(tracker, runs) for t, runs in suites.items()}
    out = output_folder(out_dir)
    tables = paper_tables(by_table, missing=MISSING)
    all_runs = [r for runs in suites.values() for r in runs]
    commits = sorted({r.data.tags.get("bench.git_commit", "?")[:12] for r in all_runs})
    presets = sorted({r.data.params.get("preset.name", "?") for r in all_runs})
    intro = [f"tables experiment `{name}`" + (f", tables run {group}" if group else "") + f"; store: {store_label(uri)}",
             f"preset {', '.join(presets)}; commit {', '.join(commits)}",
             "suites: " + "; ".join(f"{t}: {', '.join(r.info.run_id for r in runs)}" for t, runs in suites.items()),
             "not run: " + (", ".join(t for t in names if t not in suites) or "none of its tables"),
             "Titles number the tables as the paper's source does; every cell is read from a logged run, a cell with no "
             f"run shows {MISSING}, a run that did not log the metric n/a. Best in bold, second underlined where the "
             "paper marks both; never a floor's, nowhere every value ties, nowhere a floor is as good or better, and "
             f"among the cells with the fewest failed pairs; {WORSE_SIGN}: no better than the identity floor. Means are "
             "over the test pairs within the failure bound, \"(N failed)\" beside a value where N pairs failed (not "
             "returned, or diverged); the means over all pairs are the runs' metrics.",
             "Not here: Table I (the probes; README.md renders it from bench/icp/specs.py)."]
    tex = paper_tex(tables, f"bench report --experiment {name}: every table, from the logged runs (commit "
                            f"{', '.join(commits)})")
    page = Page("paper", f"The paper's tables and figures ({name})", f"bench report: the paper's tables ({name})", intro,
                [Section("", tables)], f"the paper's tables and figures (experiment={name})",
                f"bench report --experiment {name}", tex=tex,
                csv=[{"table": t["id"], **r} for t in tables for r in csv_rows(t["table"])],
                figures=figures(tracker, by_table, out))
    return out, page, all_runs


def render_paper(uri: str, out_dir: str | Path, experiment: str = "bench", name: str = "paper") -> list[Path]:
    """Render the tables experiment ``name``; returns the paths written (``index.html`` last)."""
    require_store(uri)
    tracker = Tracker(uri, experiment, fallback=False)
    out, page, runs = paper_page(tracker, uri, name, out_dir)
    return write(out, page, tracker, runs)
