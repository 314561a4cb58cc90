"""The tracker: suites (parent runs) and cells (child runs), and what bench logs to them."""
from __future__ import annotations

import json
import math
import os
import tempfile
import time
from pathlib import Path
from typing import Any, Mapping

from ..errors import BenchError
from .client import _FallbackClient, _Open, _warn
from .runs import CELL_TAG, SUITE_TAG, Cell, flatten
from .stores import _unreachable


class Tracker(_FallbackClient):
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

    # ---------------------------------------------------------------- suites
    def start_suite(self, name: str, tags: Mapping[str, str], params: Mapping[str, Any]) -> str:
        """A suite's parent run, named ``<name> (<the first 8 characters of its run id>)``: two suites of the
        same config (a rerun, another checkout) never share a name in MLflow's run list."""
        run_id = self._create(name, {**tags, SUITE_TAG: "suite"}, None)
        unique = f"{name} ({run_id[:8]})"
        self._do(lambda rid: self.client.update_run(rid, name=unique), run_id)
        self._open[run_id].name = unique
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
        from mlflow.entities import LoggedModelOutput

        model = self.client.create_logged_model(self.experiment_id, name=name, source_run_id=rid, tags=tags,
                                                params=params, model_type="bench")
        self.client.log_model_artifact(model.model_id, local)
        self.client.finalize_logged_model(model.model_id, "READY")
        # the run's outputs name the model, as mlflow.<flavor>.log_model does (Model.log): the run page's
        # "Logged models" lists it (source_run_id alone leaves that panel empty)
        self.client.log_outputs(rid, [LoggedModelOutput(model.model_id, step=0)])
        return model.model_id
