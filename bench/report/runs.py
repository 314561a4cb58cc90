"""What every report reads from and writes to the store: the store must exist, a suite's cells as
rows, and the rendered files attached to the suites' runs."""
from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

from .. import metrics as M
from ..api import BenchError
from .select import cell_overrides


def require_store(uri: str) -> None:
    """Reading never creates a store: a local SQLite store that does not exist is an error."""
    if uri.startswith("sqlite:///"):
        path = Path(uri[len("sqlite:///"):])
        if not path.exists():
            raise BenchError(f"no tracking store at {path}: run `bench run` there first, or pass --workdir "
                             "(or --tracking-uri / MLFLOW_TRACKING_URI) to the store that holds the suite")


def store_label(uri: str) -> str:
    """The store as a reader can use it: a server's address as it is; a local store (SQLite, a folder) by its
    file's name only, since its path is the rendering machine's."""
    if uri.startswith(("http://", "https://", "databricks")):
        return uri
    name = Path(uri.split("://", 1)[-1].lstrip("/") or uri).name
    return f"local store {name}" if name else "local store"


def pair_table(tracker, run_id: str):
    """A cell's ``pairs.csv`` (None: not logged), ``ok`` as booleans."""
    try:
        t = tracker.load_table(run_id, "pairs.csv")
    except Exception:  # noqa: BLE001 - a cell without its table
        return None
    if t is None or "ok" not in t:
        return None
    t["ok"] = t["ok"].astype(str).str.lower().isin(["true", "1", "1.0"])
    return t


def with_bound(tracker, row: dict[str, Any]) -> dict[str, Any]:
    """The ``*_bounded`` means and ``failed_bounded`` counts of a finished cell logged before the runner logged
    them, computed from its ``pairs.csv`` with the bound of today (:data:`bench.metrics.FAIL_RTE_M`)."""
    if row["status"] != "FINISHED" or "gt/rte_m" not in row or "gt/failed_bounded" in row:
        return row
    t = pair_table(tracker, row["run_id"])
    if t is None:
        return row
    for prefix in ("gt/", "teacher/"):
        if f"{prefix}rte_m" in t:
            row.update({k: v for k, v in M.bounded(t, prefix).items() if math.isfinite(v)})
    row["fail_rte_m"] = f"{M.FAIL_RTE_M:g}"
    return row


def cell_rows(tracker, suite_id: str) -> list[dict[str, Any]]:
    """One row per cell of suite ``suite_id``: its tags, params and metrics (the finished, not superseded,
    run of a cell that ran more than once), the suite's overrides that changed it (``overrides``), and the
    bounded means of a cell from before they were logged (:func:`with_bound`)."""
    suite_params = dict(tracker.client.get_run(suite_id).data.params)
    rows = []
    for key, cells in tracker.cells(suite_id).items():
        runs = [tracker.client.get_run(c.run_id) for c in cells]
        finished = [r for r in runs if r.info.status == "FINISHED" and r.data.tags.get("bench.superseded") != "true"]
        chosen = finished[0] if finished else runs[0]
        tags, params = chosen.data.tags, chosen.data.params
        rows.append({
            "method": tags.get("bench.method", key.split("|")[0]),
            "method_base": tags.get("bench.method_base", tags.get("bench.method", key.split("|")[0])),
            "method_cfg": {k[len("method_cfg."):]: v for k, v in params.items() if k.startswith("method_cfg.")},
            "table": params.get("name", ""),
            "dataset": tags.get("bench.dataset", key.split("|")[-1]),
            "kind": tags.get("bench.method_kind", ""),
            "simulated": tags.get("bench.simulated") == "true",
            "status": chosen.info.status,
            "error": tags.get("bench.error", ""),
            "run_id": chosen.info.run_id,
            "teacher": tags.get("bench.teacher", ""),
            "train_dataset": tags.get("bench.train_dataset", ""),
            "seed": tags.get("bench.seed", params.get("seed", "")),
            "preset": params.get("preset", ""),
            "pairs": params.get("data_cfg.sizes.test", ""),
            "split": params.get("data_cfg.meta.split", "test"),
            # a pooled real variant: the sequences it pools over and those without pairs (JSON lists; kitti_objects)
            "pooled_over": params.get("data_cfg.meta.pooled_over", ""),
            "without_pairs": params.get("data_cfg.meta.sequences_without_pairs", ""),
            "rr_protocol": tags.get("bench.rr_protocol", ""),
            "commit": tags.get("bench.git_commit", ""),
            "dirty": tags.get("bench.git_dirty", ""),
            "fail_rte_m": tags.get("bench.fail_rte_m", ""),
            **dict(chosen.data.metrics),
        })
        rows[-1]["overrides"] = cell_overrides(suite_params, rows[-1]["method"], rows[-1]["dataset"])
        with_bound(tracker, rows[-1])
    return rows


def attach(tracker, runs, paths: list[Path]) -> None:
    """The rendered report beside the suites' runs, as their artifacts (``report/``)."""
    try:
        for r_ in runs:
            for p in paths:
                tracker.log_file(r_.info.run_id, p, "report")
    except Exception as e:  # noqa: BLE001 - a read-only store still gets its files on disk
        print(f"bench: warning: could not attach the report to the suites' runs: {e}", file=sys.stderr)
