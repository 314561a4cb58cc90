"""MLflow at the edge: one parent run per suite, one child run per (method, dataset).

The embedded default is a SQLite store in the working folder
(``sqlite:///<workdir>/mlflow.db``, artifacts under ``<workdir>/mlartifacts``); a
tracking server is used when ``MLFLOW_TRACKING_URI`` (or ``tracking_uri=``) says so.
Only this module and the report read or write MLflow.
"""
from __future__ import annotations

import io
import json
import math
import os
import platform
import socket
import subprocess
import tempfile
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable, Mapping

from .api import BenchError

SUITE_TAG = "bench.kind"
CELL_TAG = "bench.cell"
PARAM_MAX = 6000


def default_uri(workdir: str | os.PathLike = ".") -> str:
    return f"sqlite:///{Path(workdir).resolve() / 'mlflow.db'}"


def resolve_uri(explicit: str | None, workdir: str | os.PathLike = ".") -> str:
    return explicit or os.environ.get("MLFLOW_TRACKING_URI") or default_uri(workdir)


def _quiet_mlflow() -> None:
    import logging

    for name in ("mlflow", "alembic", "sqlalchemy"):
        logging.getLogger(name).setLevel(logging.ERROR)
    os.environ.setdefault("MLFLOW_ENABLE_ASYNC_LOGGING", "false")


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """Nested config -> ``{"a.b": "value"}`` strings (MLflow params)."""
    out: dict[str, str] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and v:
            out.update(flatten(v, key + "."))
        else:
            s = json.dumps(v, default=str) if not isinstance(v, str) else v
            out[key] = s[:PARAM_MAX]
    return out


def provenance(seed: int | None = None) -> dict[str, str]:
    """Git commit, package versions, seed and host: tags of every run."""
    tags: dict[str, str] = {"bench.host": socket.gethostname(), "bench.python": platform.python_version()}
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=5)
        if commit.returncode == 0:
            tags["bench.git_commit"] = commit.stdout.strip()
            tags["bench.git_dirty"] = str(bool(dirty.stdout.strip())).lower()
    except (OSError, subprocess.SubprocessError):
        pass
    for pkg in ("bench", "torch", "numpy", "scipy", "open3d", "kiss-icp", "mlflow", "hydra-core", "pandas"):
        try:
            tags[f"bench.version.{pkg}"] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            tags[f"bench.version.{pkg}"] = "missing"
    if seed is not None:
        tags["bench.seed"] = str(seed)
    return tags


@dataclass
class Cell:
    run_id: str
    key: str
    status: str
    metrics: dict[str, float]


class Tracker:
    """A thin, explicit wrapper over ``MlflowClient`` (no global fluent state, so two
    suites in one process or two processes on one store never mix runs)."""

    def __init__(self, uri: str, experiment_name: str = "bench", workdir: str | os.PathLike = "."):
        _quiet_mlflow()
        from mlflow.tracking import MlflowClient

        self.uri = uri
        self.client = MlflowClient(tracking_uri=uri)
        self.experiment_id = self._experiment(experiment_name, Path(workdir))

    def _experiment(self, name: str, workdir: Path) -> str:
        exp = self.client.get_experiment_by_name(name)
        if exp is not None:
            return exp.experiment_id
        location = None
        if self.uri.startswith("sqlite:") or self.uri.startswith("file:") or "://" not in self.uri:
            location = (workdir.resolve() / "mlartifacts").as_uri()
        try:
            return self.client.create_experiment(name, artifact_location=location)
        except Exception:  # created concurrently by another suite
            exp = self.client.get_experiment_by_name(name)
            if exp is None:
                raise
            return exp.experiment_id

    # ---------------------------------------------------------------- suites
    def start_suite(self, name: str, tags: Mapping[str, str], params: Mapping[str, Any]) -> str:
        run = self.client.create_run(self.experiment_id, run_name=name, tags={**tags, SUITE_TAG: "suite"})
        self.log_params(run.info.run_id, params)
        return run.info.run_id

    def last_suite(self) -> str:
        runs = self.client.search_runs([self.experiment_id], filter_string=f"tags.`{SUITE_TAG}` = 'suite'",
                                       order_by=["attributes.start_time DESC"], max_results=1)
        if not runs:
            raise BenchError(f"resume=last: no suite has been run in the store {self.uri}")
        return runs[0].info.run_id

    def get_suite(self, run_id: str):
        try:
            run = self.client.get_run(run_id)
        except Exception:
            raise BenchError(f"resume={run_id}: no such suite run in the store {self.uri}") from None
        if run.data.tags.get(SUITE_TAG) != "suite":
            raise BenchError(f"resume={run_id}: that run is not a bench suite")
        return run

    def cells(self, suite_id: str) -> dict[str, list[Cell]]:
        """Child runs of a suite by cell key, newest first."""
        runs = self.client.search_runs(
            [self.experiment_id], filter_string=f"tags.`mlflow.parentRunId` = '{suite_id}'",
            order_by=["attributes.start_time DESC"], max_results=10000,
        )
        out: dict[str, list[Cell]] = {}
        for r in runs:
            key = r.data.tags.get(CELL_TAG)
            if key:
                out.setdefault(key, []).append(Cell(r.info.run_id, key, r.info.status, dict(r.data.metrics)))
        return out

    def start_cell(self, suite_id: str, key: str, name: str, tags: Mapping[str, str], params: Mapping[str, Any]) -> str:
        run = self.client.create_run(
            self.experiment_id, run_name=name,
            tags={**tags, CELL_TAG: key, "mlflow.parentRunId": suite_id},
        )
        self.log_params(run.info.run_id, params)
        return run.info.run_id

    # ---------------------------------------------------------------- logging
    def log_params(self, run_id: str, params: Mapping[str, Any]) -> None:
        from mlflow.entities import Param

        flat = flatten(params)
        items = [Param(k[:250], v) for k, v in flat.items()]
        for i in range(0, len(items), 100):
            self.client.log_batch(run_id, params=items[i : i + 100])

    def log_metrics(self, run_id: str, metrics: Mapping[str, float], step: int = 0) -> None:
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = [Metric(k, float(v), now, int(step)) for k, v in metrics.items() if v is not None]
        for i in range(0, len(items), 500):
            self.client.log_batch(run_id, metrics=items[i : i + 500])

    def set_tags(self, run_id: str, tags: Mapping[str, str]) -> None:
        for k, v in tags.items():
            self.client.set_tag(run_id, k, str(v)[:5000])

    def log_text(self, run_id: str, text: str, path: str) -> None:
        self.client.log_text(run_id, text, path)

    def log_file(self, run_id: str, local: str | os.PathLike, folder: str | None = None) -> None:
        self.client.log_artifact(run_id, str(local), folder)

    def log_table(self, run_id: str, frame, path: str) -> None:
        """A pandas frame as a CSV artifact at ``path``."""
        with tempfile.TemporaryDirectory() as d:
            local = Path(d) / Path(path).name
            frame.to_csv(local, index=False)
            folder = str(Path(path).parent) if str(Path(path).parent) != "." else None
            self.client.log_artifact(run_id, str(local), folder)

    def load_table(self, run_id: str, path: str):
        import pandas as pd

        with tempfile.TemporaryDirectory() as d:
            local = self.client.download_artifacts(run_id, path, d)
            return pd.read_csv(local)

    def end(self, run_id: str, status: str = "FINISHED") -> None:
        self.client.set_terminated(run_id, status)


def finite(metrics: Mapping[str, float]) -> dict[str, float]:
    """Drop NaN/inf values (kept out of MLflow; a missing metric reads as 'n/a')."""
    return {k: float(v) for k, v in metrics.items() if v is not None and math.isfinite(float(v))}
