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
