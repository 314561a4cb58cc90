"""Where runs go: the store's address (the embedded SQLite default, ``MLFLOW_TRACKING_URI``), the
local fallback store and the tags that tie its runs to their server, and telling a dead server or a
locked SQLite store from other errors."""
from __future__ import annotations

import os
from pathlib import Path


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
