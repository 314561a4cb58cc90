"""MLflow at the edge: one parent run per suite, one child run per (method, dataset).

The embedded default is a SQLite store in the working folder
(``sqlite:///<workdir>/mlflow.db``, artifacts under ``<workdir>/mlartifacts``); a
tracking server is used when ``MLFLOW_TRACKING_URI`` (or ``tracking_uri=``) says so.
Only this package and the report read or write MLflow.

Layout: what a run records beside its results (params, identity, provenance) :mod:`.runs`;
store addresses, the fallback store and error triage :mod:`.stores`; the fault-tolerant
client :mod:`.client`; the :class:`Tracker` of suites and cells :mod:`.tracker`.
"""
from .client import KIND, KIND_TAG, ui_url
from .runs import CELL_TAG, NOT_IDENTITY, PARAM_MAX, SUITE_TAG, Cell, finite, flatten, identity, provenance
from .stores import (
    ORIGIN_RUN_TAG,
    ORIGIN_URI_TAG,
    SYNCED_FROM_TAG,
    SYNCED_TO_TAG,
    default_uri,
    fallback_dir,
    fallback_uri,
    is_remote,
    resolve_uri,
    server_alive,
)
from .tracker import Tracker

__all__ = [
    "CELL_TAG", "KIND", "KIND_TAG", "NOT_IDENTITY", "ORIGIN_RUN_TAG", "ORIGIN_URI_TAG", "PARAM_MAX", "SUITE_TAG",
    "SYNCED_FROM_TAG", "SYNCED_TO_TAG", "Cell", "Tracker", "default_uri", "fallback_dir", "fallback_uri", "finite",
    "flatten", "identity", "is_remote", "provenance", "resolve_uri", "server_alive", "ui_url",
]
