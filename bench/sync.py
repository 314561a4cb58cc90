"""``bench sync``: copy the runs a suite logged to the local fallback store (while
its tracking server was down) to the server, once it is back.

Each fallback run is copied whole (params, full metric histories, tags, artifacts,
status and times) and tagged on both sides (``bench.synced_from`` on the copy,
``bench.synced_to`` on the original), so running ``bench sync`` again copies
nothing twice, and a sync killed midway is finished by the next one (a copy not
marked complete is deleted and made again). A suite that was started on the server
before it died keeps its run id: its cells join it, and a cell the server only
saw half of is marked superseded there.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path
from typing import Callable

from .errors import BenchError
from .tracking.stores import (ORIGIN_RUN_TAG, ORIGIN_URI_TAG, SYNCED_FROM_TAG, SYNCED_TO_TAG, _quiet_mlflow,
                              fallback_dir, fallback_uri, is_remote, server_alive)

COMPLETE_TAG = "bench.sync_complete"


def add_parser(sub) -> None:
    p = sub.add_parser("sync", help="copy runs from the local fallback store to the tracking server once it is back")
    p.add_argument("--tracking-uri", default=None,
                   help="server to copy to (default: $MLFLOW_TRACKING_URI, else the server each run was meant for)")
    p.add_argument("--workdir", default=".", help="the folder of the suite (holds .bench/fallback)")


def run(args: argparse.Namespace) -> int:
    counts = sync(args.workdir, args.tracking_uri, log=lambda m: print(f"bench: {m}", file=sys.stderr, flush=True))
    print(f"synced {counts['runs']} run(s) ({counts['suites']} suite(s)) to {counts['target'] or '-'}")
    return 0


def _all_runs(client) -> list:
    from mlflow.entities import ViewType

    out = []
    for exp in client.search_experiments(view_type=ViewType.ACTIVE_ONLY):
        token = None
        while True:
            page = client.search_runs([exp.experiment_id], max_results=1000, page_token=token)
            out += list(page)
            token = page.token
            if not token:
                break
    return out


def sync(workdir: str | os.PathLike = ".", target: str | None = None,
         log: Callable[[str], None] = print) -> dict:
    """Copy every not-yet-synced run of ``workdir``'s fallback store to ``target``.
    Returns ``{"runs": n, "suites": k, "target": uri}``."""
    _quiet_mlflow()
    from mlflow.tracking import MlflowClient

    db = fallback_dir(workdir) / "mlflow.db"
    if not db.exists():
        raise BenchError(f"no fallback store at {db}: nothing to sync")
    src = MlflowClient(fallback_uri(workdir))
    pending = [r for r in _all_runs(src) if SYNCED_TO_TAG not in r.data.tags]
    if not pending:
        log(f"nothing to sync: every run in {db} is already on its server")
        return {"runs": 0, "suites": 0, "target": target}
    target = target or os.environ.get("MLFLOW_TRACKING_URI") or pending[0].data.tags.get(ORIGIN_URI_TAG)
    if not target:
        raise BenchError("bench sync: no server to copy to (give --tracking-uri or set MLFLOW_TRACKING_URI)")
    if target.rstrip("/") == fallback_uri(workdir):
        raise BenchError("bench sync: the target is the fallback store itself")
    if is_remote(target) and not server_alive(target):
        raise BenchError(f"the tracking server {target} is still unreachable; the {len(pending)} run(s) stay in {db}")
    dst = MlflowClient(target)
    exp_ids: dict[str, str] = {}

    def dst_experiment(src_exp_id: str) -> str:
        if src_exp_id not in exp_ids:
            name = src.get_experiment(src_exp_id).name
            exp = dst.get_experiment_by_name(name)
            exp_ids[src_exp_id] = exp.experiment_id if exp is not None else dst.create_experiment(name)
        return exp_ids[src_exp_id]

    mapped: dict[str, str] = {}  # fallback run id -> server run id
    for r in _all_runs(src):
        if SYNCED_TO_TAG in r.data.tags:
            mapped[r.info.run_id] = r.data.tags[SYNCED_TO_TAG]
    suites = [r for r in pending if "mlflow.parentRunId" not in r.data.tags]
    children = [r for r in pending if "mlflow.parentRunId" in r.data.tags]
    n = 0
    for r in suites:
        exp = dst_experiment(r.info.experiment_id)
        origin = r.data.tags.get(ORIGIN_RUN_TAG)
        if origin and _exists(dst, origin):  # started on the server before it died: finish that run
            for k, v in r.data.tags.items():
                if not k.startswith("mlflow.") and k not in (ORIGIN_RUN_TAG,):
                    dst.set_tag(origin, k, v)
            dst.set_terminated(origin, r.info.status, end_time=r.info.end_time)
            mapped[r.info.run_id] = origin
            log(f"suite {origin}: finished on the server from the fallback copy {r.info.run_id}")
        else:
            mapped[r.info.run_id] = _copy(src, dst, r, exp, None)
            log(f"suite {r.info.run_id} copied to {target} as {mapped[r.info.run_id]}")
        src.set_tag(r.info.run_id, SYNCED_TO_TAG, mapped[r.info.run_id])
        n += 1
    for r in children:
        parent_fb = r.data.tags["mlflow.parentRunId"]
        parent = mapped.get(parent_fb)
        if parent is None:
            log(f"run {r.info.run_id}: its suite {parent_fb} is not in the fallback store; copied without parent")
        origin = r.data.tags.get(ORIGIN_RUN_TAG)
        if origin and _exists(dst, origin):  # the server saw this cell start, not finish
            dst.set_tag(origin, "bench.superseded", "true")
            if dst.get_run(origin).info.status == "RUNNING":
                dst.set_terminated(origin, "KILLED")
        new = _copy(src, dst, r, dst_experiment(r.info.experiment_id), parent)
        src.set_tag(r.info.run_id, SYNCED_TO_TAG, new)
        n += 1
    log(f"synced {n} run(s) from {db} to {target}")
    return {"runs": n, "suites": len(suites), "target": target}


def _exists(client, run_id: str) -> bool:
    try:
        client.get_run(run_id)
        return True
    except Exception:  # noqa: BLE001 - RESOURCE_DOES_NOT_EXIST
        return False


def _copy(src, dst, run, exp_id: str, parent: str | None) -> str:
    """Copy one run (params, metric histories, tags, artifacts, status) into ``exp_id``."""
    from mlflow.entities import Metric, Param, RunTag

    fb_id = run.info.run_id
    for old in dst.search_runs([exp_id], filter_string=f"tags.`{SYNCED_FROM_TAG}` = '{fb_id}'"):
        if old.data.tags.get(COMPLETE_TAG) == "true":
            return old.info.run_id  # copied by an earlier sync that died before tagging the original
        dst.delete_run(old.info.run_id)  # half a copy
    tags = {k: v for k, v in run.data.tags.items()
            if k not in ("mlflow.parentRunId", "mlflow.runName", SYNCED_TO_TAG)}
    tags[SYNCED_FROM_TAG] = fb_id
    if parent is not None:
        tags["mlflow.parentRunId"] = parent
    new = dst.create_run(exp_id, start_time=run.info.start_time, tags=tags, run_name=run.info.run_name).info.run_id
    params = [Param(k, v) for k, v in run.data.params.items()]
    for i in range(0, len(params), 100):
        dst.log_batch(new, params=params[i : i + 100])
    metrics = []
    for key in run.data.metrics:
        metrics += [Metric(m.key, m.value, m.timestamp, m.step) for m in src.get_metric_history(fb_id, key)]
    for i in range(0, len(metrics), 500):
        dst.log_batch(new, metrics=metrics[i : i + 500])
    if src.list_artifacts(fb_id):
        with tempfile.TemporaryDirectory() as d:
            local = src.download_artifacts(fb_id, "", d)
            for entry in sorted(Path(local).iterdir()):
                if entry.is_dir():
                    dst.log_artifacts(new, str(entry), entry.name)
                else:
                    dst.log_artifact(new, str(entry))
    dst.set_terminated(new, run.info.status, end_time=run.info.end_time)
    dst.log_batch(new, tags=[RunTag(COMPLETE_TAG, "true")])
    return new
