"""The fault-tolerant MLflow client under :class:`bench.tracking.Tracker`: a connection to one store
that, when a remote server is down at the start or stops answering, switches to the local fallback
store and re-creates there the runs still open, with everything logged to them so far; callers keep
their run ids. What is logged goes through :meth:`_FallbackClient._logged` as a replayable operation
``op``, run by the subclass's ``_op_<op>(run_id, *args)``."""
from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from .stores import (
    ORIGIN_RUN_TAG,
    ORIGIN_URI_TAG,
    _fail_fast_http,
    _locked,
    _quiet_mlflow,
    _store_lock,
    _unreachable,
    fallback_dir,
    fallback_uri,
    is_remote,
    server_alive,
)


#: the experiment tag MLflow 3's UI reads (and writes, from its experiment-type selector) for what an experiment
#: is: "custom_model_development" ("Machine learning") opens the runs table where the UI goes by the tag; the
#: default, "genai_development", opens the GenAI overview. MLflow 3.18's UI goes by its sidebar switch
#: (GenAI / Model training, remembered by the browser) or the link's ``workflowType`` (:func:`ui_url`) instead.
KIND_TAG = "mlflow.experimentKind"
KIND = "custom_model_development"


def ui_url(uri: str, experiment_id: str, run_id: str | None = None) -> str:
    """The MLflow UI's page of an experiment's runs table (or of one run), with ``workflowType=machine_learning``
    so that MLflow 3's UI opens it in its "Model training" view, not the GenAI start page. A local store is
    served by ``mlflow ui`` on its default address."""
    base = uri.rstrip("/") if uri.startswith(("http://", "https://")) else "http://127.0.0.1:5000"
    page = f"runs/{run_id}" if run_id else "runs"
    return f"{base}/#/experiments/{experiment_id}/{page}?workflowType=machine_learning"


@dataclass
class _Open:
    """What has been logged to a run that is still open: replayed into the fallback
    store if the server dies before the run ends."""

    name: str
    tags: dict[str, str]
    parent: str | None
    ops: list[tuple[str, tuple]]


class _FallbackClient:
    """The connection to the store and the fallback to the local one (:class:`bench.tracking.Tracker`'s
    docstring); subclasses define the ``_op_<op>`` that :meth:`_logged` runs and replays."""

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
                    self._mark_kind(exp)
                    return exp.experiment_id
                location = None
                if uri.startswith("sqlite:") or uri.startswith("file:") or "://" not in uri:
                    location = artifacts.resolve().as_uri()
                return self.client.create_experiment(name, artifact_location=location, tags={KIND_TAG: KIND})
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

    def _mark_kind(self, exp) -> None:
        """An experiment made before bench marked its kind (or by another tool) is marked now; a kind someone
        chose in the UI is kept. A store that refuses the tag (read-only) is only read."""
        if KIND_TAG in (exp.tags or {}):
            return
        try:
            self.client.set_experiment_tag(exp.experiment_id, KIND_TAG, KIND)
        except Exception:  # noqa: BLE001 - the landing page is a convenience
            pass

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


def _warn(msg: str) -> None:
    import sys

    print(f"bench: warning: {msg}", file=sys.stderr, flush=True)
