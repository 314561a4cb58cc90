"""MLflow at the edge: one parent run per suite, one child run per (method, dataset).

The embedded default is a SQLite store in the working folder
(``sqlite:///<workdir>/mlflow.db``, artifacts under ``<workdir>/mlartifacts``); a
tracking server is used when ``MLFLOW_TRACKING_URI`` (or ``tracking_uri=``) says so.
Only this module and the report read or write MLflow.
"""
from __future__ import annotations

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
from typing import Any, Mapping

from .api import BenchError

SUITE_TAG = "bench.kind"
CELL_TAG = "bench.cell"
PARAM_MAX = 6000


def default_uri(workdir: str | os.PathLike = ".") -> str:
    return f"sqlite:///{Path(workdir).resolve() / 'mlflow.db'}"


def resolve_uri(explicit: str | None, workdir: str | os.PathLike = ".") -> str:
    return explicit or os.environ.get("MLFLOW_TRACKING_URI") or default_uri(workdir)


def _quiet_mlflow() -> None:
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")  # bench draws its own bars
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


#: suite params that say nothing about what was measured (left out of a suite's identity)
NOT_IDENTITY = ("seed", "sweep_id", "group_id", "jobs", "share_models", "workdir", "tracking_uri", "progress", "resume")


def identity(params: Mapping[str, str]) -> tuple:
    """A suite's config (its logged params, :func:`flatten`) less the keys that do not change what it measures."""
    return tuple(sorted((k, v) for k, v in params.items() if k.split(".")[0] not in NOT_IDENTITY))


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
            tags["mlflow.source.git.commit"] = commit.stdout.strip()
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
    # MLflow's own system tags, so its UI shows source, commit and user as for any MLflow run
    import getpass

    tags["mlflow.source.name"] = "bench run"
    tags["mlflow.source.type"] = "LOCAL"
    try:
        tags["mlflow.user"] = getpass.getuser()
    except (KeyError, OSError):  # no passwd entry (some containers)
        tags["mlflow.user"] = os.environ.get("USER", "unknown")
    return tags


@dataclass
class Cell:
    run_id: str
    key: str
    status: str
    metrics: dict[str, float]


# ----------------------------------------------------------------------------- fault tolerance

#: tags that tie a fallback run to the server it was meant for (read by ``bench sync``)
ORIGIN_URI_TAG = "bench.fallback_for"
ORIGIN_RUN_TAG = "bench.origin_run_id"
SYNCED_TO_TAG = "bench.synced_to"
SYNCED_FROM_TAG = "bench.synced_from"


def fallback_dir(workdir: str | os.PathLike = ".") -> Path:
    """Where runs go while the tracking server is unreachable."""
    return Path(workdir).resolve() / ".bench" / "fallback"


def fallback_uri(workdir: str | os.PathLike = ".") -> str:
    return f"sqlite:///{fallback_dir(workdir) / 'mlflow.db'}"


def is_remote(uri: str) -> bool:
    return uri.startswith(("http://", "https://"))


def server_alive(uri: str, timeout: float = 3.0) -> bool:
    """True when the MLflow server at ``uri`` answers ``/health``."""
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(uri.rstrip("/") + "/health", timeout=timeout) as r:
            return r.status == 200
    except (urllib.error.URLError, OSError, ValueError):
        return False


def _unreachable(e: BaseException) -> bool:
    """An error that means the server is gone (refused, reset, timed out, 5xx after retries)."""
    if isinstance(e, (ConnectionError, TimeoutError)):
        return True
    try:
        import requests

        if isinstance(e, (requests.exceptions.ConnectionError, requests.exceptions.Timeout)):
            return True
    except ImportError:  # pragma: no cover
        pass
    msg = str(e)
    return any(s in msg for s in ("Max retries exceeded", "Connection refused", "Connection reset",
                                  "failed with exception", "Read timed out", "RemoteDisconnected",
                                  "too many 5", "Failed to establish a new connection",
                                  "failed with error code 50"))  # 500-504: the server's own store is broken


def _locked(e: BaseException) -> bool:
    return "database is locked" in str(e) or "database table is locked" in str(e)


def _fail_fast_http() -> None:
    """MLflow retries a dead server 7 times with exponential backoff (minutes); a
    suite should notice in seconds and fall back. Users can still override these."""
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "2")
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR", "1")
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", "30")


class _store_lock:
    """An exclusive file lock beside a SQLite store while it is created / migrated,
    so two suites starting at once on a fresh store do not race the schema."""

    def __init__(self, uri: str):
        self.path = None
        if uri.startswith("sqlite:///"):
            db = Path(uri[len("sqlite:///"):])
            db.parent.mkdir(parents=True, exist_ok=True)
            self.path = db.with_name(db.name + ".lock")
        self.fd = None

    def __enter__(self):
        if self.path is not None:
            import fcntl

            self.fd = os.open(self.path, os.O_CREAT | os.O_RDWR, 0o644)
            fcntl.flock(self.fd, fcntl.LOCK_EX)
        return self

    def __exit__(self, *exc):
        if self.fd is not None:
            import fcntl

            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
        return False


@dataclass
class _Open:
    """What has been logged to a run that is still open: replayed into the fallback
    store if the server dies before the run ends."""

    name: str
    tags: dict[str, str]
    parent: str | None
    ops: list[tuple[str, tuple]]


class Tracker:
    """A thin, explicit wrapper over ``MlflowClient`` (no global fluent state, so two
    suites in one process or two processes on one store never mix runs).

    Fault tolerance: with a remote ``uri`` (``http(s)://``), a server that is down at
    the start, or that stops answering mid-suite, does not lose results. The tracker
    switches to a local fallback store (:func:`fallback_uri`), re-creates there the
    runs that were still open (suite and current cell, with everything logged to
    them so far), and goes on; callers keep using the run ids they were given.
    :meth:`notice` says where the runs went; ``bench sync`` copies them back.
    A SQLite store is created under a file lock and ``database is locked`` errors
    from a concurrent suite are retried."""

    def __init__(self, uri: str, experiment_name: str = "bench", workdir: str | os.PathLike = ".",
                 fallback: bool = True):
        _quiet_mlflow()
        _fail_fast_http()
        self.primary_uri = uri
        self.uri = uri
        self.workdir = Path(workdir)
        self.experiment_name = experiment_name
        self.fallback_uri = fallback_uri(workdir) if (fallback and is_remote(uri)) else None
        self.fallback_reason: str | None = None
        self._ids: dict[str, str] = {}  # primary run id -> fallback run id
        self._open: dict[str, _Open] = {}
        self.fallback_runs: set[str] = set()
        if self.fallback_uri is not None and not server_alive(uri):
            self._switch(f"the tracking server {uri} does not answer {uri.rstrip('/')}/health")
            return
        try:
            self._connect(uri, (self.workdir.resolve() / "mlartifacts"))
        except Exception as e:
            if self.fallback_uri is None or not _unreachable(e):
                raise
            self._switch(f"the tracking server {uri} failed: {str(e).splitlines()[0][:200]}")

    # ---------------------------------------------------------------- connection
    def _connect(self, uri: str, artifacts: Path) -> None:
        from mlflow.tracking import MlflowClient

        with _store_lock(uri):
            self.client = MlflowClient(tracking_uri=uri)
            self.experiment_id = self._experiment(self.experiment_name, artifacts, uri)
        self.uri = uri

    def _experiment(self, name: str, artifacts: Path, uri: str) -> str:
        for attempt in range(6):
            try:
                exp = self.client.get_experiment_by_name(name)
                if exp is not None:
                    return exp.experiment_id
                location = None
                if uri.startswith("sqlite:") or uri.startswith("file:") or "://" not in uri:
                    location = artifacts.resolve().as_uri()
                return self.client.create_experiment(name, artifact_location=location)
            except Exception as e:  # created concurrently by another suite, or locked
                exp = None
                try:
                    exp = self.client.get_experiment_by_name(name)
                except Exception:  # noqa: BLE001
                    pass
                if exp is not None:
                    return exp.experiment_id
                if not _locked(e) or attempt == 5:
                    raise
                time.sleep(0.2 * 2**attempt)
        raise AssertionError("unreachable")

    @property
    def fell_back(self) -> bool:
        return self.fallback_reason is not None

    def _switch(self, reason: str) -> None:
        """Go on in the fallback store; re-create the open runs there."""
        assert self.fallback_uri is not None
        self.fallback_reason = reason
        _warn(f"{reason}; logging to the fallback store {self.fallback_uri} from now on "
              f"(`bench sync` copies it to the server when it is back)")
        self._connect(self.fallback_uri, fallback_dir(self.workdir) / "mlartifacts")
        for rid in sorted(self._open, key=lambda r: self._open[r].parent is not None):  # suites first
            rec = self._open[rid]
            parent = self._map(rec.parent) if rec.parent else None
            tags = {**rec.tags, ORIGIN_URI_TAG: self.primary_uri, ORIGIN_RUN_TAG: rid}
            if parent:
                tags["mlflow.parentRunId"] = parent
            run = self.client.create_run(self.experiment_id, run_name=rec.name, tags=tags)
            self._ids[rid] = run.info.run_id
            self.fallback_runs.add(run.info.run_id)
            for op, args in rec.ops:
                getattr(self, f"_op_{op}")(run.info.run_id, *args)

    def _map(self, run_id: str | None) -> str | None:
        return self._ids.get(run_id, run_id) if run_id is not None else None

    def _do(self, fn, run_id: str | None = None):
        """``fn(mapped_run_id)`` against the current store: falls back once when the
        server is gone, retries a locked SQLite store."""
        for attempt in range(8):
            try:
                return fn(self._map(run_id))
            except Exception as e:
                if self.fallback_uri is not None and not self.fell_back and _unreachable(e):
                    self._switch(f"the tracking server {self.primary_uri} stopped answering "
                                 f"({str(e).splitlines()[0][:200]})")
                    continue
                if _locked(e) and attempt < 7:
                    time.sleep(0.1 * 2**attempt)
                    continue
                raise
        raise AssertionError("unreachable")

    def _logged(self, run_id: str, op: str, *args) -> None:
        """Run op ``op`` and remember it while ``run_id`` is open."""
        self._do(lambda rid: getattr(self, f"_op_{op}")(rid, *args), run_id)
        if run_id in self._open:
            self._open[run_id].ops.append((op, args))

    def notice(self) -> str | None:
        """Where the runs went, if the server was lost; None otherwise."""
        if not self.fell_back:
            return None
        return (f"{self.fallback_reason}: results were logged to the fallback store {self.fallback_uri} "
                f"(artifacts in {fallback_dir(self.workdir) / 'mlartifacts'}); nothing was lost. "
                f"Run `bench sync` (MLFLOW_TRACKING_URI={self.primary_uri}) when the server is back.")

    # ---------------------------------------------------------------- suites
    def _create(self, name: str, tags: Mapping[str, str], parent: str | None) -> str:
        tags = dict(tags)
        if self.fell_back:
            tags[ORIGIN_URI_TAG] = self.primary_uri
        if parent is not None:
            tags["mlflow.parentRunId"] = parent

        def create(_):
            t = dict(tags)
            if parent is not None:
                t["mlflow.parentRunId"] = self._map(parent)
            return self.client.create_run(self.experiment_id, run_name=name, tags=t).info.run_id

        run_id = self._do(create)
        if self.fell_back:
            self.fallback_runs.add(run_id)
        self._open[run_id] = _Open(name, {k: v for k, v in tags.items() if k != "mlflow.parentRunId"}, parent, [])
        return run_id

    def start_suite(self, name: str, tags: Mapping[str, str], params: Mapping[str, Any]) -> str:
        run_id = self._create(name, {**tags, SUITE_TAG: "suite"}, None)
        self.log_params(run_id, params)
        return run_id

    def reopen_suite(self, run_id: str) -> None:
        """Mark a killed suite RUNNING again (resume) and keep it open."""
        run = self.get_suite(run_id)
        self._do(lambda rid: self.client.update_run(rid, status="RUNNING"), run_id)
        tags = {k: v for k, v in run.data.tags.items() if not k.startswith("mlflow.")}
        self._open[run_id] = _Open(run.info.run_name or "suite", tags, None, [])

    def load_text(self, run_id: str, path: str) -> str | None:
        """An artifact of ``run_id`` as text; None when it is not there."""
        with tempfile.TemporaryDirectory() as d:
            try:
                local = self._do(lambda rid: self.client.download_artifacts(rid, path, d), run_id)
            except Exception as e:  # noqa: BLE001 - a missing artifact
                if _unreachable(e):
                    raise
                return None
            return Path(local).read_text()

    def last_suite(self, asked_by: str = "resume=last") -> str:
        """The newest suite's run id; ``asked_by`` names the option in the error."""
        runs = self._do(lambda _: self.client.search_runs(
            [self.experiment_id], filter_string=f"tags.`{SUITE_TAG}` = 'suite'",
            order_by=["attributes.start_time DESC"], max_results=1))
        if not runs:
            raise BenchError(f"{asked_by}: no suite has been run in the store {self.uri}")
        return runs[0].info.run_id

    def get_suite(self, run_id: str, asked_by: str = "resume="):
        """The suite run ``run_id``; ``asked_by`` names the option in the error (``resume=``, ``--suite ``)."""
        try:
            run = self._do(lambda rid: self.client.get_run(rid), run_id)
        except Exception:
            raise BenchError(f"{asked_by}{run_id}: no such suite run in the store {self.uri}") from None
        if run.data.tags.get(SUITE_TAG) != "suite":
            raise BenchError(f"{asked_by}{run_id}: that run is not a bench suite")
        return run

    def cells(self, suite_id: str) -> dict[str, list[Cell]]:
        """Child runs of a suite by cell key, newest first."""
        runs = self._do(lambda sid: self.client.search_runs(
            [self.experiment_id], filter_string=f"tags.`mlflow.parentRunId` = '{sid}'",
            order_by=["attributes.start_time DESC"], max_results=10000), suite_id)
        out: dict[str, list[Cell]] = {}
        for r in runs:
            key = r.data.tags.get(CELL_TAG)
            if key:
                out.setdefault(key, []).append(Cell(r.info.run_id, key, r.info.status, dict(r.data.metrics)))
        return out

    def start_cell(self, suite_id: str, key: str, name: str, tags: Mapping[str, str], params: Mapping[str, Any]) -> str:
        run_id = self._create(name, {**tags, CELL_TAG: key}, suite_id)
        self.log_params(run_id, params)
        return run_id

    # ---------------------------------------------------------------- logging
    def log_params(self, run_id: str, params: Mapping[str, Any]) -> None:
        self._logged(run_id, "params", flatten(params))

    def log_metrics(self, run_id: str, metrics: Mapping[str, float], step: int = 0) -> None:
        now = int(time.time() * 1000)
        items = tuple((k, float(v), now, int(step)) for k, v in metrics.items() if v is not None)
        self._logged(run_id, "metrics", items)

    def set_tags(self, run_id: str, tags: Mapping[str, str]) -> None:
        self._logged(run_id, "tags", {k: str(v)[:5000] for k, v in tags.items()})

    def log_text(self, run_id: str, text: str, path: str) -> None:
        self._logged(run_id, "text", text, path)

    def log_file(self, run_id: str, local: str | os.PathLike, folder: str | None = None) -> None:
        self._logged(run_id, "file", str(local), folder)

    def log_table(self, run_id: str, frame, path: str) -> None:
        """A pandas frame as a CSV artifact at ``path``."""
        self._logged(run_id, "text", frame.to_csv(index=False), path)

    def log_mlflow_table(self, run_id: str, frame, path: str) -> None:
        """A pandas frame as an MLflow table (``mlflow.log_table``: JSON the run page shows as a table)."""
        data = {str(c): [None if isinstance(v, float) and not math.isfinite(v) else v for v in frame[c].tolist()]
                for c in frame.columns}
        self._logged(run_id, "mtable", data, path)

    def log_dataset(self, run_id: str, name: str, digest: str, source: str, context: str,
                    profile: Mapping[str, Any] | None = None) -> None:
        """An MLflow dataset input (the run page's Datasets panel): ``digest`` the config hash."""
        self._logged(run_id, "dataset", name, digest[:36], source, context, json.dumps(dict(profile or {}), default=str))

    def log_model(self, run_id: str, name: str, local: str | os.PathLike, tags: Mapping[str, str],
                  params: Mapping[str, Any]) -> str | None:
        """The trained model as an MLflow logged model (listed in the experiment's Models tab),
        its files the safe ``model.pt`` state dict (loaded with ``weights_only=True``). Returns its
        model id, or None where the store keeps no logged models (the run artifact stays the copy)."""
        try:
            return self._do(lambda rid: self._op_model(rid, name, str(local), dict(tags), flatten(params)), run_id)
        except Exception as e:  # noqa: BLE001 - an older server without logged models
            _warn(f"could not log {name} as an MLflow model ({str(e).splitlines()[0][:200]}); "
                  "it is still the run artifact model.pt")
            return None

    def load_table(self, run_id: str, path: str):
        import pandas as pd

        with tempfile.TemporaryDirectory() as d:
            local = self._do(lambda rid: self.client.download_artifacts(rid, path, d), run_id)
            return pd.read_csv(local)

    def status(self, run_id: str) -> str:
        return self._do(lambda rid: self.client.get_run(rid), run_id).info.status

    def end(self, run_id: str, status: str = "FINISHED") -> None:
        self._do(lambda rid: self.client.set_terminated(rid, status), run_id)
        self._open.pop(run_id, None)

    # ---------------------------------------------------------------- operations (replayable)
    def _op_params(self, rid: str, flat: Mapping[str, str]) -> None:
        from mlflow.entities import Param

        items = [Param(k[:250], v) for k, v in flat.items()]
        for i in range(0, len(items), 100):
            self.client.log_batch(rid, params=items[i : i + 100])

    def _op_metrics(self, rid: str, items: tuple) -> None:
        from mlflow.entities import Metric

        ms = [Metric(k, v, t, s) for k, v, t, s in items]
        for i in range(0, len(ms), 500):
            self.client.log_batch(rid, metrics=ms[i : i + 500])

    def _op_tags(self, rid: str, tags: Mapping[str, str]) -> None:
        from mlflow.entities import RunTag

        if tags:
            self.client.log_batch(rid, tags=[RunTag(k, v) for k, v in tags.items()])

    def _op_text(self, rid: str, text: str, path: str) -> None:
        self.client.log_text(rid, text, path)

    def _op_file(self, rid: str, local: str, folder: str | None) -> None:
        self.client.log_artifact(rid, local, folder)

    def _op_mtable(self, rid: str, data: dict, path: str) -> None:
        self.client.log_table(rid, data, path)

    def _op_dataset(self, rid: str, name: str, digest: str, source: str, context: str, profile: str) -> None:
        from mlflow.entities import Dataset, DatasetInput, InputTag

        ds = Dataset(name=name, digest=digest, source_type="bench", source=source, profile=profile)
        self.client.log_inputs(rid, [DatasetInput(ds, tags=[InputTag("mlflow.data.context", context)])])

    def _op_model(self, rid: str, name: str, local: str, tags: dict, params: dict) -> str:
        model = self.client.create_logged_model(self.experiment_id, name=name, source_run_id=rid, tags=tags,
                                                params=params, model_type="bench")
        self.client.log_model_artifact(model.model_id, local)
        self.client.finalize_logged_model(model.model_id, "READY")
        return model.model_id


def _warn(msg: str) -> None:
    import sys

    print(f"bench: warning: {msg}", file=sys.stderr, flush=True)


def finite(metrics: Mapping[str, float]) -> dict[str, float]:
    """Drop NaN/inf values (kept out of MLflow; a missing metric reads as 'n/a')."""
    return {k: float(v) for k, v in metrics.items() if v is not None and math.isfinite(float(v))}
