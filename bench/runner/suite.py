"""The suite: plan -> one parent run -> every (method, dataset) cell -> the closing line."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

from .. import metrics as M
from ..api import BenchError
from ..schema import validate
from ..tracking import Tracker, provenance, resolve_uri
from .cell import Suite, run_cell
from .log import log, seed_everything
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
    except KeyboardInterrupt:
        status = "KILLED"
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
        if tracker.notice():
            log(tracker.notice())
    hint = "bench report" if workdir.resolve() == Path.cwd().resolve() else f"bench report --workdir {workdir}"
    total = sum(len(per) for per in results.values())
    log(f"suite {suite_id} finished; store: {tracker.uri}; `{hint}` renders its tables into {workdir / 'reports'}")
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


def _log_summary(tracker, suite_id: str, results: Mapping[str, Mapping[str, Mapping[str, Any]]]) -> None:
    import pandas as pd

    rows = [{"method": m, "dataset": d, "status": "FAILED" if "error" in row else "FINISHED",
             **{k: row.get(k) for k in SUMMARY}} for m, per in results.items() for d, row in per.items()]
    try:
        tracker.log_mlflow_table(suite_id, pd.DataFrame(rows), "summary.json")
    except Exception as e:  # noqa: BLE001 - a summary is a convenience, never a reason to lose the suite
        log(f"warning: could not log the suite summary table ({type(e).__name__}: {e})")
