"""``experiment=paper``: every table experiment of the paper, one suite each, in one command.

The experiment file lists the tables (``tables:``); each entry is an experiment name, or
``{experiment: NAME, preset: quick|paper, overrides: [...], sweep: {key: [values, ...]}}`` (only at
that preset; extra hydra overrides; one suite per combination of the swept values).
``table_overrides.<preset>`` is applied to every table, so that the tables share their data and a
model trained for one serves every other that evaluates it (:mod:`bench.runner.models`). The
command's own overrides (``seed=1``, ``preset=paper``, ``workdir=...``) reach every table.

Running it again continues it: a table whose suite already finished with the same config at the
same (clean) commit is kept, a killed one is resumed, the rest run. ``jobs=N`` runs N tables at
once in separate processes (each with cpu_count / N torch threads); a model two of them need is
trained once, the second waits for it. Every suite is tagged ``bench.group=<id>`` and
``bench report --experiment paper`` renders them all.
"""
from __future__ import annotations

import itertools
import os
import shlex
import uuid
from typing import Any, Mapping, Sequence

from ..api import BenchError
from ..config import compose
from ..schema import validate
from ..tracking import SUITE_TAG, Tracker, flatten, identity, provenance, resolve_uri
from .log import log
from .suite import run

#: overrides of the command that belong to the tables run itself, not to its tables
OWN_KEYS = ("experiment", "tables", "table_overrides", "jobs", "group_id", "resume")


def table_jobs(cfg: Mapping[str, Any], overrides: Sequence[str]) -> list[dict[str, Any]]:
    """``[{"table": name, "label": ..., "overrides": [...]}, ...]``: what each table suite is composed from."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    preset = cfg["preset"]["name"]
    tables = cfg.get("tables") or []
    keep = []
    for text, o in zip(overrides, OverridesParser.create().parse_overrides(list(overrides))):
        if o.get_key_element().lstrip("+~").split(".")[0] not in OWN_KEYS:
            keep.append(text)
    common = list((cfg.get("table_overrides") or {}).get(preset) or [])
    if not all(isinstance(o, str) for o in common):
        raise BenchError(f"table_overrides.{preset}: expected a list of hydra override strings, got {common!r}")
    out = []
    for i, entry in enumerate(tables):
        if isinstance(entry, str):
            entry = {"experiment": entry}
        if not isinstance(entry, Mapping) or not isinstance(entry.get("experiment"), str):
            raise BenchError(f"tables[{i}]: expected an experiment name or {{experiment: NAME, ...}}, got {entry!r}")
        unknown = set(entry) - {"experiment", "preset", "overrides", "sweep"}
        if unknown:
            raise BenchError(f"tables[{i}] ({entry['experiment']}): unknown key(s) {', '.join(sorted(unknown))}; "
                             "known: experiment, preset, overrides, sweep")
        if entry.get("preset") not in (None, preset):
            continue
        extra = list(entry.get("overrides") or [])
        sweep = dict(entry.get("sweep") or {})
        if not all(isinstance(v, (list, tuple)) and v for v in sweep.values()):
            raise BenchError(f"tables[{i}] ({entry['experiment']}).sweep: each key needs a non-empty list of values")
        combos = [dict(zip(sweep, values)) for values in itertools.product(*sweep.values())] or [{}]
        for combo in combos:
            swept = [f"++{k}={v}" for k, v in combo.items()]
            label = entry["experiment"] + ("".join(f" [{k.rsplit('.', 1)[-1]}={v}]" for k, v in combo.items()))
            out.append({"table": entry["experiment"], "label": label,
                        "overrides": [*keep, f"experiment={entry['experiment']}", *common, *extra, *swept]})
    if not out:
        raise BenchError(f"tables: no table to run at preset {preset}")
    return out


def _finished_match(tracker, cfg: Mapping[str, Any], tags: Mapping[str, str]) -> tuple[str, str] | None:
    """The newest suite of this exact config and seed at this clean commit: ``(run_id, status)``. The seed is
    compared apart: a suite's identity leaves it out (the report averages seeds of one identity)."""
    commit = tags.get("bench.git_commit", "")
    if not commit or tags.get("bench.git_dirty") != "false":
        return None
    name = str(cfg.get("name") or "")
    if not name or any(c in name for c in "'\"`"):
        return None
    want = identity(flatten(cfg))
    found = tracker.client.search_runs([tracker.experiment_id], order_by=["attributes.start_time DESC"],
                                       filter_string=f"tags.`{SUITE_TAG}` = 'suite' and params.name = '{name}' and "
                                                     f"tags.`bench.git_commit` = '{commit}'", max_results=500)
    seed = str(cfg.get("seed", 0))
    for r in found:
        if (r.data.tags.get("bench.git_dirty") == "false" and identity(r.data.params) == want
                and r.data.params.get("seed") == seed):
            return r.info.run_id, r.info.status
    return None


def run_one(job: Mapping[str, Any], threads: int | None = None) -> dict[str, Any]:
    """One table suite (also the body of a worker process)."""
    if threads:
        import torch

        torch.set_num_threads(threads)
    cfg = validate(compose(job["overrides"]))
    uri = resolve_uri(cfg.get("tracking_uri"), cfg["workdir"])
    tracker = Tracker(uri, cfg.get("experiment_name", "bench"), cfg["workdir"])
    match = _finished_match(tracker, {k: v for k, v in cfg.items() if k != "group_id"}, provenance())
    if match is not None and match[1] == "FINISHED":
        log(f"table {job['label']}: kept suite {match[0]} (finished with this config at this commit)")
        return {"table": job["label"], "suite_run_id": match[0], "status": "kept"}
    if match is not None and match[1] in ("KILLED", "FAILED", "RUNNING"):
        log(f"table {job['label']}: resuming suite {match[0]} ({match[1]})")
        cfg = validate(compose([*job["overrides"], f"resume={match[0]}"]))
    log(f"table {job['label']}: starting")
    result = run(cfg)
    out = {"table": job["label"], "suite_run_id": result["suite_run_id"], "status": "ran"}
    if result.get("failed_cells"):
        out["failed_cells"] = result["failed_cells"]
    return out


def run_tables(cfg: Mapping[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Run every table of ``cfg["tables"]``; ``{"group_id", "tables": [per-table result]}``."""
    cfg = validate(cfg)  # plain containers (a DictConfig's lists are not lists)
    jobs = table_jobs(cfg, overrides)
    group = str(cfg.get("group_id") or uuid.uuid4().hex[:12])
    for job in jobs:
        job["overrides"].append(f"+group_id='{group}'")  # quoted: an all-digit id stays a string
        validate(compose(job["overrides"]))  # every table's config checked before any runs
    n = max(1, min(int(cfg.get("jobs", 1)), len(jobs)))
    log(f"tables run {group}: {len(jobs)} table suite(s) ({', '.join(j['label'] for j in jobs)}), {n} at once")
    if n == 1:
        try:
            results = [run_one(job) for job in jobs]
        except KeyboardInterrupt:
            again = " ".join(["bench run", *(shlex.quote(o) for o in overrides)])
            log(f"tables run {group} KILLED; continue it with the same command (finished tables are kept, the killed "
                f"one resumed): {again}")
            raise
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        threads = max(1, (os.cpu_count() or 1) // n)
        for job in jobs:
            job["overrides"].append("progress=false")
        with ProcessPoolExecutor(n, mp_context=mp.get_context("spawn")) as pool:
            futures = [pool.submit(run_one, job, threads) for job in jobs]
            results = []
            for job, fut in zip(jobs, futures):
                try:
                    results.append(fut.result())
                except Exception as e:  # noqa: BLE001 - one table's crash never loses the others
                    results.append({"table": job["label"], "status": "error", "error": f"{type(e).__name__}: {e}"})
    log(f"tables run {group}: done; `bench report --experiment {cfg.get('name') or 'paper'}` renders them")
    return {"group_id": group, "tables": results}
