"""The suite page: one suite (or several, or every suite of an experiment) read back from MLflow
(finished child runs; cells superseded by a resume are left out; several seeds of one cell averaged,
:mod:`bench.report.select`), its tables (:mod:`bench.report.suite_tables`) and figures, as a
:class:`~bench.report.page.Page`: ``suite.md``, ``suite.csv`` (every metric of every cell),
``suite.tex`` (the main table), the figures and ``index.html``."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from ..api import BenchError
from ..tracking import SUITE_TAG, Tracker, resolve_uri
from .. import metrics as M
from . import robustness
from .distributions import BOX_CAPTION, RECALL_CAPTION, plot_pair_boxes, plot_recall_curves
from .figures import STEP_CURVE_CAPTION, STEP_MSE_CAPTION, plot_step_curves, plot_step_mse
from .grid import MISSING, WORSE_SIGN
from .page import Page, Section, output_folder, write
from .protocol import overrides
from .rows import grouped
from .runs import cell_rows, require_store, store_label
from .select import label_datasets, merge_seeds, suites_of_experiment
from .suite_tables import dataset_tables, latex, suite_tables

#: what the paper-style tables' marks and dashes mean
TABLES_NOTE = ("Rows by group: floors, peers, teachers, NAR models, learned baselines, references. Best value of each "
               "column in bold: never a floor's (the references every method must beat), nowhere every value ties, "
               "nowhere a floor is as good or better (in the accuracy columns), and among the cells with the fewest "
               f"failed pairs; {WORSE_SIGN}: no better than the identity floor. \"(N failed)\": N pairs failed (not "
               "returned, or diverged beyond the failure bound) and are left out of that mean. "
               f"{MISSING}: no run of that method on that dataset; n/a: the run did not log that metric. "
               "Datasets marked simulated in the per-dataset tables below are not real scans.")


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


def title_of(runs) -> str:
    return f"Suite {runs[0].info.run_id}" if len(runs) == 1 else f"Suites {', '.join(r_.info.run_id for r_ in runs)}"


def suite_lines(runs, rows: list[dict[str, Any]], uri: str) -> list[str]:
    """One line per suite (what, where, status, seed, preset, overrides, commit), a warning where the cells ran
    at several commits or from a dirty tree, then what the columns mean."""
    params = runs[0].data.params
    protocol = params.get("rr_protocol", "paper")
    thr = {"paper": "RTE < 2 m and RRE < 0.6 deg", "geotransformer": "RTE < 2 m and RRE < 5 deg"}.get(protocol, protocol)
    lines = []
    for r_ in runs:
        tags, ps = r_.data.tags, r_.data.params
        mine = [row for row in rows if r_.info.run_id in (row.get("suites") or [row.get("suite", r_.info.run_id)])]
        datasets = sorted({row["dataset"] for row in mine})
        changed = overrides(mine)
        lines.append(f"{'suite ' + r_.info.run_id + ' (' + ', '.join(datasets) + '): ' if len(runs) > 1 else ''}"
                     f"{r_.info.run_name or ''}; store: {store_label(uri)}; status {r_.info.status}; "
                     f"seed {tags.get('bench.seed', '?')}; preset {ps.get('preset.name', '?')}"
                     f"{'; overrides: ' + ' '.join(changed) if changed else ''}; "
                     f"commit {tags.get('bench.git_commit', '?')[:12]}")
    commits = sorted({f"{r.get('commit', '')[:12]}{' (dirty)' if r.get('dirty') == 'true' else ''}"
                      for r in rows if r.get("commit")})
    if len(commits) > 1 or any(c.endswith("(dirty)") for c in commits):
        lines.append(f"**Warning:** these cells ran at {'commits ' if len(commits) > 1 else 'commit '}"
                     f"{', '.join(commits)}: " + ("numbers from different code, " if len(commits) > 1 else "")
                     + ("a dirty tree ran uncommitted code; " if any(c.endswith("(dirty)") for c in commits) else "")
                     + "compare with care.")
    bound = sorted({str(r.get("fail_rte_m")) for r in rows if r.get("fail_rte_m")}) or [f"{M.FAIL_RTE_M:g}"]
    return lines + [
        f"RR^GT: percentage of test pairs with {thr} ({protocol} protocol).",
        f"A pair **fails** where the method returned no transform or its RTE^GT is beyond {', '.join(bound)} m (it "
        "diverged): the tables' means are over the other pairs, with the failed count beside the value; the means "
        "over **all** pairs are the `gt/rte_m` etc. columns of `suite.csv`, the medians the `*_median` columns.",
        "^GT: against the dataset's ground truth; ^T: against the teacher (the algorithm a NAR model was trained on, "
        "on the same pairs); MSE^t: per-step error of a model's trajectory against the teacher's.",
    ]


def figures(tracker, runs, rows: list[dict[str, Any]], out: Path) -> list[dict[str, Any]]:
    """The suite's figures, drawn into ``out``: ``[{"path", "title", "caption", "rows", "stat"}]``."""
    made: list[dict[str, Any]] = []
    order = {m["method"]: i for i, m in enumerate(grouped(rows))}
    rows = sorted(rows, key=lambda r: order.get(r["method"], len(order)))
    pairs = robustness.PairCache(tracker)
    p, drawn = plot_pair_boxes(pairs, rows, out / "rte_rre_boxes.png")
    if p is not None:
        made.append({"path": p, "title": "RTE and RRE of every test pair, per method and dataset", "rows": drawn,
                     "stat": "every test pair of each cell (seeds pooled); failed pairs counted, not drawn",
                     "caption": BOX_CAPTION})
    p, drawn = plot_recall_curves(pairs, rows, out / "recall_curves.png")
    if p is not None:
        made.append({"path": p, "title": "Registration recall against the RTE and RRE thresholds", "rows": drawn,
                     "stat": "percentage of all test pairs of each cell (seeds pooled)", "caption": RECALL_CAPTION})
    p, step_rows = plot_step_mse(tracker, rows, out / "step_mse.png")
    if p is not None:
        made.append({"path": p, "title": "Per-step error against the teacher, MSE^t", "rows": step_rows,
                     "stat": "every model step of every test pair", "caption": STEP_MSE_CAPTION})
    p, curve_rows = plot_step_curves(tracker, rows, out / "step_curves.png")
    if p is not None:
        made.append({"path": p, "title": "The MSE^t curve and the correspondences, step by step", "rows": curve_rows,
                     "stat": "mean over the test pairs reaching each step; band: range over seeds",
                     "caption": STEP_CURVE_CAPTION})
    return made + robustness.figures(tracker, rows, out, list(order))


def render_suite(uri: str | None = None, suite: str = "last", out_dir: str | Path = "reports",
                 experiment: str = "bench", name: str | None = None) -> list[Path]:
    """Render the suites ``suite`` (or those that ran ``experiment=<name>``) into ``out_dir``; returns the
    paths written (``index.html`` last)."""
    uri = resolve_uri(uri)
    tracker, runs, rows = load_suites(uri, suite, experiment, name)
    if not rows:
        raise BenchError(f"suite {runs[0].info.run_id} has no cells to report")
    out = output_folder(out_dir)
    title = title_of(runs)
    page = Page("suite", title, f"bench report: {title}" if len(runs) <= 3 else f"bench report: {len(runs)} suites",
                suite_lines(runs, rows, uri),
                [Section("Paper-style tables", suite_tables(rows), TABLES_NOTE),
                 Section("Per dataset", dataset_tables(rows))],
                title, "bench report " + (f"--experiment {name}" if name else
                                          f"--runs {','.join(r.info.run_id for r in runs)}"),
                tex=latex(rows, title),
                csv=[{k: v for k, v in r.items() if k not in ("data_setting", "method_cfg")} for r in rows],
                figures=figures(tracker, runs, rows, out))
    return write(out, page, tracker, runs)
