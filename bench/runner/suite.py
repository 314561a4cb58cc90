"""The suite: plan -> one parent run -> every (method, dataset) cell -> the closing line."""
from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any, Mapping

from .. import metrics as M
from ..api import BenchError
from ..schema import validate
from ..tracking import Tracker, finite, is_remote, provenance, resolve_uri, ui_url
from .cell import Suite, run_cell
from .log import killed_reason, log, seed_everything
from .plan import as_dict, plan
from .resume import ResumeState, open_resumed


def _install_sigterm() -> Any:
    """SIGTERM (cluster pre-emption, `kill`) ends the suite like Ctrl-C: the running
    cell and the suite are marked KILLED, so a resume redoes only that cell."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):  # noqa: ARG001
        raise KeyboardInterrupt(f"signal {signum}")

    try:
        return signal.signal(signal.SIGTERM, handler)
    except (ValueError, OSError):  # pragma: no cover
        return None


def resume_command(suite_id: str, workdir: Path, cfg: Mapping[str, Any]) -> str:
    """The exact command that continues a killed suite: ``bench run resume=<id>`` with the store it is in (its
    ``workdir`` where that is not the current folder, its ``tracking_uri`` where the config named one)."""
    parts = ["bench run", f"resume={suite_id}"]
    if Path(workdir).resolve() != Path.cwd().resolve():
        parts.append(f"workdir={workdir}")
    if cfg.get("tracking_uri"):
        parts.append(f"tracking_uri={cfg['tracking_uri']}")
    return " ".join(parts)


def rr_thresholds(cfg: Mapping[str, Any]) -> M.RRThresholds:
    name = cfg.get("rr_protocol", "paper")
    if name not in M.RR_PROTOCOLS:
        raise BenchError(f"rr_protocol={name!r}: use one of {sorted(M.RR_PROTOCOLS)}")
    return M.RRThresholds(*M.RR_PROTOCOLS[name], name=name)


def run(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """Run a suite. Returns ``{"suite_run_id": ..., "results": {method: {dataset: {metric: v}}}}``,
    plus ``"failed_cells": ["method|dataset", ...]`` when some cell failed (its row is ``{"error": ...}``).

    ``resume=<suite_run_id>`` or ``resume=last`` finishes a killed suite with its own
    config: finished cells are kept (not recomputed, not logged again), the cell that
    was running is redone (training continues from its last checkpoint, which lives
    under the suite's id), and the results equal an uninterrupted run's."""
    import signal

    cfg = validate(as_dict(cfg))
    if cfg.get("tables"):
        raise BenchError("this config lists tables (experiment=paper): run it with bench.runner.tables.run_tables "
                         "(what `bench run experiment=paper` does), one suite per table")
    workdir = Path(cfg["workdir"])
    uri = resolve_uri(cfg.get("tracking_uri"), workdir)
    tracker = suite_id = None
    if cfg.get("resume"):
        tracker = Tracker(uri, cfg.get("experiment_name", "bench"), workdir)
        suite_id, cfg = open_resumed(tracker, cfg)
        cfg = validate(cfg)
    seed = int(cfg["seed"])
    seed_everything(seed)
    the_plan = plan(cfg)
    thresholds = rr_thresholds(cfg)

    if tracker is None:
        tracker = Tracker(uri, cfg.get("experiment_name", "bench"), workdir)
    tags = provenance(seed)
    if cfg.get("sweep_id"):
        tags["bench.sweep"] = str(cfg["sweep_id"])
    if cfg.get("group_id"):
        tags["bench.group"] = str(cfg["group_id"])
    state = ResumeState()
    if suite_id is not None:
        state = ResumeState.of(tracker, suite_id)
    else:
        suite_id = tracker.start_suite(suite_name(cfg, [m.name for m in the_plan.methods], list(the_plan.variants)),
                                       tags, cfg)
        tracker.log_text(suite_id, json.dumps(cfg, sort_keys=True, default=str), "suite_config.json")
    log(f"tracking store: {tracker.uri} (suite {suite_id})")

    suite = Suite(tracker, suite_id, cfg, tags, thresholds, bool(cfg.get("progress", True)))
    results: dict[str, dict[str, dict[str, Any]]] = {}
    failed_keys: list[str] = []
    status = "FINISHED"
    old_sigterm = _install_sigterm()
    try:
        for spec in the_plan.methods:
            for vname, splits in the_plan.variants.items():
                key = f"{spec.name}|{vname}"
                if key in state.done:
                    results.setdefault(spec.name, {})[vname] = state.done[key]
                    continue
                state.supersede(tracker, key)
                _, row = run_cell(suite, spec, vname, splits, the_plan.training_for(vname, spec))
                results.setdefault(spec.name, {})[vname] = row
    except KeyboardInterrupt as e:
        status = "KILLED"
        tracker.set_tags(suite_id, {"bench.error": killed_reason(e)})
        raise
    except BaseException:
        status = "FAILED"
        raise
    finally:
        if old_sigterm is not None:
            signal.signal(signal.SIGTERM, old_sigterm)
        failed_keys = [f"{m}|{d}" for m, per in results.items() for d, row in per.items() if "error" in row]
        tracker.set_tags(suite_id, {"bench.failed_cells": str(len(failed_keys))})
        if results:
            _log_summary(tracker, suite_id, results)
        tracker.end(suite_id, status)
        if status == "KILLED" and not cfg.get("group_id"):  # a tables run says its own line (runner.tables)
            log(f"suite {suite_id} KILLED; continue it with: {resume_command(suite_id, workdir, cfg)}")
        if status == "FINISHED" and results and cfg.get("attach_report", True):
            _attach_report(tracker, suite_id, cfg)
        if tracker.notice():
            log(tracker.notice())
    hint = "bench report" if workdir.resolve() == Path.cwd().resolve() else f"bench report --workdir {workdir}"
    total = sum(len(per) for per in results.values())
    log(f"suite {suite_id} finished; store: {tracker.uri}; `{hint}` renders its tables into {workdir / 'reports'}")
    serve = "" if is_remote(tracker.uri) else f"`mlflow ui --backend-store-uri {tracker.uri}`, then "
    log(f"MLflow: {serve}{ui_url(tracker.uri, tracker.experiment_id, suite_id)} (the suite's run, its cells nested "
        "under it in the runs table)")
    if failed_keys:
        log(f"suite {suite_id}: {len(failed_keys)} of {total} cell(s) FAILED: {', '.join(failed_keys)} "
            f"(errors in each cell's error.txt and in the JSON below)")
    else:
        log(f"suite {suite_id}: all {total} cell(s) finished")
    out: dict[str, Any] = {"suite_run_id": suite_id, "results": results}
    if failed_keys:
        out["failed_cells"] = failed_keys
    return out


#: the metrics of the parent run's summary table (``summary.json``, an MLflow table)
SUMMARY = ("gt/rte_m", "gt/rre_deg", "gt/rr", "teacher/rte_m", "teacher/rre_deg", "time/s_per_pair", "model/params")


def suite_name(cfg: Mapping[str, Any], methods: list[str], datasets: list[str]) -> str:
    """The parent run's name: what it is (the experiment), which methods on which data, the seed."""
    def few(names: list[str], what: str) -> str:
        return ",".join(names) if len(names) <= 3 else f"{len(names)} {what}"

    return f"{cfg.get('name') or 'suite'}: {few(methods, 'methods')} on {few(datasets, 'datasets')}, seed {cfg['seed']}"


def summary_metric(metric: str, method: str, dataset: str) -> str:
    """The parent run's name for one cell's summary metric: ``<metric>/<method>/<dataset>``
    (``gt/rte_m/o3d_p2p/street_sim_at_11.3``: MLflow's names take no ``@``, and nothing else outside
    letters, digits, ``_ - . / :`` and spaces)."""
    return re.sub(r"[^\w\-./: ]", "_", f"{metric}/{method}/{dataset}".replace("@", "_at_"))


def _log_summary(tracker, suite_id: str, results: Mapping[str, Mapping[str, Mapping[str, Any]]]) -> None:
    """The suite's results on its parent run: the table ``summary.json`` and one metric per summary column,
    method and dataset (:func:`summary_metric`), so MLflow's runs table and charts compare suites."""
    import pandas as pd

    rows = [{"method": m, "dataset": d, "status": "FAILED" if "error" in row else "FINISHED",
             **{k: row.get(k) for k in SUMMARY}} for m, per in results.items() for d, row in per.items()]
    metrics = {summary_metric(k, m, d): row[k] for m, per in results.items() for d, row in per.items()
               for k in SUMMARY if "error" not in row and isinstance(row.get(k), (int, float))}
    try:
        tracker.log_mlflow_table(suite_id, pd.DataFrame(rows), "summary.json")
        tracker.log_metrics(suite_id, finite(metrics))
    except Exception as e:  # noqa: BLE001 - a summary is a convenience, never a reason to lose the suite
        log(f"warning: could not log the suite summary ({type(e).__name__}: {e})")


def _attach_report(tracker, suite_id: str, cfg: Mapping[str, Any]) -> None:
    """The suite's rendered report (bench.report's page, rendered into a temporary folder) attached to its
    parent run as ``report/`` (``attach_report: false`` skips it: a few seconds). A failure is a warning:
    the suite's results are logged whatever happens here."""
    import tempfile
    import time

    if tracker.fell_back:
        log("the suite went to the fallback store: `bench report` attaches its report once `bench sync` copied it")
        return
    t0 = time.perf_counter()
    try:
        from ..report import render

        with tempfile.TemporaryDirectory(prefix="bench-report-") as out:
            render(uri=tracker.uri, suite=suite_id, out_dir=out, experiment=tracker.experiment_name)
        log(f"suite {suite_id}: its report is attached to its run (report/index.html; "
            f"{time.perf_counter() - t0:.1f} s)")
    except Exception as e:  # noqa: BLE001 - the report is a convenience, never a reason to lose the suite
        log(f"warning: could not render the suite's report for its run ({type(e).__name__}: {str(e)[:300]}); "
            f"`bench report --suite {suite_id}` renders it")
