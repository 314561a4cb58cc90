"""Shared fixtures: the real data beside the repo, temporary stores, a real mlflow server."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

# Suites in tests train their own models: whether a checkout is a clean commit (CI) or not (a working tree)
# must not change what a test sees. Sharing is tested where it is asked for (share_models=always).
os.environ.setdefault("BENCH_SHARE_MODELS", "never")
# Rendering each suite's report onto its run costs seconds a suite; tests/test_tracking_panels.py asks for it.
os.environ.setdefault("BENCH_ATTACH_REPORT", "false")

ROOT = Path(__file__).resolve().parents[1]


def _copy_initialised_mlflow_stores() -> None:
    """Each new ``sqlite:///.../mlflow.db`` of a test's in-process run gets its tables from a template made once
    per test process by MLflow's own migrations, instead of running those migrations again (2-3 s a store; a run
    of the tests makes hundreds of stores). Patched on first import of ``mlflow.store.db.utils``, so a test that
    imports no MLflow still does not load it; stores that already have tables go through MLflow's check as before."""
    def patch(utils) -> None:
        import sqlite3
        import tempfile

        real = utils._initialize_tables
        template = Path(tempfile.mkdtemp(prefix="bench-mlflow-template-")) / "mlflow.db"

        def initialise(engine):
            path = engine.url.database if engine.url.get_backend_name() == "sqlite" else None
            if not path or path == ":memory:":
                return real(engine)
            with sqlite3.connect(path) as con:
                empty = not con.execute("select name from sqlite_master where type='table'").fetchall()
            if not empty or not template.exists():
                real(engine)
                if empty:
                    with sqlite3.connect(path) as src, sqlite3.connect(template) as dst:
                        src.backup(dst)
                return None
            engine.dispose()
            with sqlite3.connect(template) as src, sqlite3.connect(path) as dst:
                src.backup(dst)
            return None

        utils._initialize_tables = initialise

    def registry_loaded(module) -> None:  # it imported the function by name
        module._initialize_tables = sys.modules["mlflow.store.db.utils"]._initialize_tables

    after_import("mlflow.store.db.utils", patch)
    after_import("mlflow.store.model_registry.sqlalchemy_store", registry_loaded)


def after_import(name: str, then) -> None:
    """``then(module)`` once module ``name`` has been imported (now, when it already is)."""
    import importlib.abc
    import importlib.util

    if name in sys.modules:
        then(sys.modules[name])
        return

    class Hook(importlib.abc.MetaPathFinder):
        def find_spec(self, fullname, path, target=None):
            if fullname != name:
                return None
            sys.meta_path.remove(self)
            spec = importlib.util.find_spec(fullname)
            if spec is None or spec.loader is None:
                return spec
            run = spec.loader.exec_module

            def exec_module(module):
                run(module)
                then(module)

            spec.loader.exec_module = exec_module
            return spec

    sys.meta_path.insert(0, Hook())


def _one_process_compiles_each_kernel() -> None:
    """The test processes (pytest-xdist's workers) take a file lock per kernel of ``bench._numba_kernels`` while
    numba compiles it: a fresh checkout has no numba cache yet, and two workers reaching one kernel together would
    each spend a minute compiling it; with the lock the second waits and loads what the first wrote to the cache
    (``cache=True``: ``bench/__pycache__``). Callers lock before their callees, so the locks cannot deadlock."""
    import fcntl
    import hashlib
    import tempfile

    locks = Path(tempfile.gettempdir()) / f"bench-numba-locks-{hashlib.md5(str(ROOT).encode()).hexdigest()[:12]}"

    def patch(dispatcher) -> None:
        real = dispatcher.Dispatcher.compile

        def compile(self, sig):
            if getattr(self.py_func, "__module__", None) != "bench._numba_kernels":
                return real(self, sig)
            locks.mkdir(exist_ok=True)
            with open(locks / f"{self.py_func.__qualname__}.lock", "a") as f:
                fcntl.flock(f, fcntl.LOCK_EX)
                try:
                    return real(self, sig)
                finally:
                    fcntl.flock(f, fcntl.LOCK_UN)

        dispatcher.Dispatcher.compile = compile

    after_import("numba.core.dispatcher", patch)


_copy_initialised_mlflow_stores()
_one_process_compiles_each_kernel()

SHARED_DATA = ROOT.parent / "shared" / "data"
BIN = Path(sys.executable).parent


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.exists():
        pytest.skip(f"real test data not found at {SHARED_DATA}")
    return SHARED_DATA


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_mlflow_server(tmp: Path, port: int | None = None) -> tuple[subprocess.Popen, str]:
    """A real ``mlflow server`` on 127.0.0.1, waited for until /health answers."""
    port = port or free_port()
    tmp.mkdir(parents=True, exist_ok=True)
    proc = subprocess.Popen(
        [str(BIN / "mlflow"), "server", "--host", "127.0.0.1", "--port", str(port),
         "--backend-store-uri", f"sqlite:///{tmp / 'server.db'}", "--default-artifact-root", str(tmp / "artifacts"),
         "--workers", "1"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.time() + 90
    while time.time() < deadline:
        if proc.poll() is not None:
            raise RuntimeError("mlflow server exited at start")
        try:
            with urllib.request.urlopen(url + "/health", timeout=2) as r:
                if r.status == 200:
                    return proc, url
        except OSError:
            time.sleep(0.5)
    proc.kill()
    raise RuntimeError("mlflow server did not answer /health in 90 s")


def stop(proc: subprocess.Popen) -> None:
    import signal

    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=30)


@pytest.fixture
def mlflow_server(tmp_path):
    proc, url = start_mlflow_server(tmp_path / "server")
    yield url
    stop(proc)


PLUGIN = Path(__file__).resolve().parent / "plugins" / "soft_match"


def installed_plugin(tmp_path: Path) -> dict:
    """The soft_match plugin as an installed distribution (package + dist-info with its
    ``bench.methods`` entry point) on PYTHONPATH: what `pip install` leaves behind. Returns the
    environment for :func:`run_cli` (this checkout stays on the path after the plugin)."""
    import shutil

    site = tmp_path / "site"
    pkg = site / "softmatch_pkg"
    pkg.mkdir(parents=True)
    shutil.copy(PLUGIN / "soft_match.py", pkg / "soft_match.py")
    shutil.copy(PLUGIN / "soft_match.yaml", pkg / "soft_match.yaml")
    (pkg / "__init__.py").write_text("")
    info = site / "softmatch_pkg-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: softmatch-pkg\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[bench.methods]\nsoft_match = softmatch_pkg.soft_match:SoftMatch\n")
    return {"PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}


def run_cli(*args: str, cwd: Path | None = None, env: dict | None = None, timeout: int = 600) -> subprocess.CompletedProcess:
    """``bench ARGS`` in a subprocess, as a user runs it."""
    full_env = {**os.environ, **(env or {})}
    full_env.pop("MLFLOW_TRACKING_URI", None) if env is None or "MLFLOW_TRACKING_URI" not in env else None
    return subprocess.run([str(BIN / "bench"), *args], cwd=cwd, env=full_env, capture_output=True, text=True,
                          timeout=timeout)
