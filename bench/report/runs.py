"""What every report reads from and writes to the store: the store must exist, a suite's cells as
rows, and the rendered files attached to the suites' runs."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from ..api import BenchError


def require_store(uri: str) -> None:
    """Reading never creates a store: a local SQLite store that does not exist is an error."""
    if uri.startswith("sqlite:///"):
        path = Path(uri[len("sqlite:///"):])
        if not path.exists():
            raise BenchError(f"no tracking store at {path}: run `bench run` there first, or pass --workdir "
                             "(or --tracking-uri / MLFLOW_TRACKING_URI) to the store that holds the suite")


def cell_rows(tracker, suite_id: str) -> list[dict[str, Any]]:
    """One row per cell of suite ``suite_id``: its tags, params and metrics (the finished, not superseded,
    run of a cell that ran more than once)."""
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
            **dict(chosen.data.metrics),
        })
    return rows


def attach(tracker, runs, paths: list[Path]) -> None:
    """The rendered report beside the suites' runs, as their artifacts (``report/``)."""
    try:
        for r_ in runs:
            for p in paths:
                tracker.log_file(r_.info.run_id, p, "report")
    except Exception as e:  # noqa: BLE001 - a read-only store still gets its files on disk
        print(f"bench: warning: could not attach the report to the suites' runs: {e}", file=sys.stderr)
