"""Tracking server down: a suite whose server is missing from the start, or dies
in the middle of a cell, finishes into the local fallback store, says where, and
``bench sync`` copies every run to the server once it is back (once, not twice).
Two suites at once on one SQLite store neither corrupt it nor mix their runs."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from conftest import free_port, start_mlflow_server, stop  # noqa: E402

SIZES = "+data_overrides={synthetic: {sizes: {train: 8, val: 4, test: 8}}}"
DATA = "datasets=[synthetic]"


def _bench(args: list[str], workdir: Path, uri: str | None, cfg: dict | None = None,
           cmd: str = "run") -> subprocess.Popen:
    env = {**os.environ, "BENCH_FAULT_CFG": json.dumps(cfg or {}), "BENCH_FAULT_MARKS": str(workdir / "marks")}
    env.pop("MLFLOW_TRACKING_URI", None)
    if uri:
        env["MLFLOW_TRACKING_URI"] = uri
    extra = [f"workdir={workdir}"] if cmd == "run" else ["--workdir", str(workdir)]
    return subprocess.Popen([sys.executable, str(HERE / "_fault_methods.py"), cmd, *args, *extra], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def _done(p: subprocess.Popen, timeout: float = 300) -> tuple[str, str]:
    out, err = p.communicate(timeout=timeout)
    assert p.returncode == 0, err[-3000:]
    return out, err


def _server_cells(uri: str, suite_id: str) -> dict[str, list]:
    from mlflow.tracking import MlflowClient

    c = MlflowClient(uri)
    exp = c.get_experiment_by_name("bench").experiment_id
    out: dict[str, list] = {}
    for r in c.search_runs([exp], filter_string=f"tags.`mlflow.parentRunId` = '{suite_id}'", max_results=1000):
        out.setdefault(r.data.tags["bench.cell"], []).append(r)
    return out


def _live(runs):
    return [r for r in runs if r.info.status == "FINISHED" and r.data.tags.get("bench.superseded") != "true"]


@pytest.mark.server
@pytest.mark.slow
def test_server_missing_then_dying_mid_suite_then_sync(tmp_path):
    port = free_port()
    uri = f"http://127.0.0.1:{port}"
    work = tmp_path / "suite"
    methods = "methods=[identity,slow_identity,o3d_p2p]"

    # A. no server at all: the whole suite goes to the fallback store
    out, err = _done(_bench([methods, "progress=false", "seed=1", SIZES, DATA], work, uri))
    res_a = json.loads(out.strip().splitlines()[-1])
    fb = work / ".bench" / "fallback" / "mlflow.db"
    assert f"does not answer {uri}/health" in err and str(fb) in err and "bench sync" in err
    assert set(res_a["results"]) == {"identity", "slow_identity", "o3d_p2p"}

    # `bench sync` while the server is still down: refused, nothing lost
    p = _bench([], work, uri, cmd="sync")
    _, err = p.communicate(timeout=120)
    assert p.returncode == 2 and "still unreachable" in err

    # B. a server that dies while slow_identity evaluates (identity is done by then)
    import shutil

    shutil.rmtree(work / "marks")
    proc, _ = start_mlflow_server(tmp_path / "server", port)
    try:
        p = _bench([methods, "progress=false", "seed=2", SIZES, DATA], work, uri, {"slow_identity": {"sleep_s": 4}})
        t0 = time.time()
        while not (work / "marks" / "slow-register").exists():
            assert p.poll() is None and time.time() - t0 < 240, p.stderr.read()[-3000:] if p.poll() else "timeout"
            time.sleep(0.05)
    finally:
        stop(proc)  # SIGKILL: the server is gone mid-cell
    out, err = _done(p)
    res_b = json.loads(out.strip().splitlines()[-1])
    suite_b = res_b["suite_run_id"]
    assert "stopped answering" in err and str(fb) in err
    assert set(res_b["results"]) == {"identity", "slow_identity", "o3d_p2p"}
    assert all("error" not in v["synthetic"] for v in res_b["results"].values())

    # C. the server is back (same store): sync copies everything, once
    proc, _ = start_mlflow_server(tmp_path / "server", port)
    try:
        out, err = _done(_bench([], work, uri, cmd="sync"))
        assert "synced" in out
        from mlflow.tracking import MlflowClient

        client = MlflowClient(uri)
        # suite B keeps its server id: its cells joined it; the half-seen cell is superseded
        cells_b = _server_cells(uri, suite_b)
        assert sorted(cells_b) == ["identity|synthetic", "o3d_p2p|synthetic", "slow_identity|synthetic"]
        for key, runs in cells_b.items():
            assert len(_live(runs)) == 1, key
        assert len(cells_b["identity|synthetic"]) == 1  # logged to the server before it died, not copied again
        half = [r for r in cells_b["slow_identity|synthetic"] if r.data.tags.get("bench.superseded") == "true"]
        assert len(half) == 1 and half[0].info.status == "KILLED"
        assert client.get_run(suite_b).info.status == "FINISHED"
        for key, runs in cells_b.items():
            live = _live(runs)[0]
            want = {k: v for k, v in res_b["results"][key.split("|")[0]]["synthetic"].items()}
            assert {k: live.data.metrics[k] for k in want} == pytest.approx(want)
            assert "pairs.csv" in [a.path for a in client.list_artifacts(live.info.run_id)]
        # suite A was never on the server: copied as a new suite with its three cells
        exp = client.get_experiment_by_name("bench").experiment_id
        copies = client.search_runs([exp], filter_string=f"tags.`bench.synced_from` = '{res_a['suite_run_id']}'")
        assert len(copies) == 1
        cells_a = _server_cells(uri, copies[0].info.run_id)
        assert sorted(cells_a) == ["identity|synthetic", "o3d_p2p|synthetic", "slow_identity|synthetic"]
        assert all(len(_live(v)) == 1 for v in cells_a.values())
        n_runs = len(client.search_runs([exp], max_results=1000))

        # syncing again copies nothing
        out, err = _done(_bench([], work, uri, cmd="sync"))
        assert "nothing to sync" in err
        assert len(client.search_runs([exp], max_results=1000)) == n_runs
    finally:
        stop(proc)


@pytest.mark.slow
def test_two_suites_at_once_on_one_sqlite_store(tmp_path):
    """Two `bench run` processes start together on a fresh store (schema creation
    races, concurrent writes): both finish, the store is sound, runs do not mix."""
    from mlflow.tracking import MlflowClient

    work = tmp_path / "shared"
    procs = [_bench([f"methods=[identity,o3d_p2p]", "progress=false", f"seed={s}", SIZES, DATA], work, None)
             for s in (1, 2)]
    outs = [_done(p) for p in procs]
    res = [json.loads(o.strip().splitlines()[-1]) for o, _ in outs]
    ids = [r["suite_run_id"] for r in res]
    assert ids[0] != ids[1]
    uri = f"sqlite:///{work / 'mlflow.db'}"
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name("bench").experiment_id
    all_runs = client.search_runs([exp], max_results=1000)
    assert len(all_runs) == 2 + 4
    for sid, seed, r in zip(ids, (1, 2), res):
        suite = client.get_run(sid)
        assert suite.info.status == "FINISHED" and suite.data.tags["bench.seed"] == str(seed)
        cells = _server_cells(uri, sid)
        assert sorted(cells) == ["identity|synthetic", "o3d_p2p|synthetic"]
        for key, runs in cells.items():
            assert len(runs) == 1 and runs[0].info.status == "FINISHED"
            assert runs[0].data.params["seed"] == str(seed)  # its own suite's cell, not the other's
            m = key.split("|")[0]
            assert runs[0].data.metrics["gt/rte_m"] == pytest.approx(r["results"][m]["synthetic"]["gt/rte_m"])
    # different seeds, different data: the two suites really are distinct
    assert res[0]["results"]["identity"]["synthetic"]["gt/rte_m"] != res[1]["results"]["identity"]["synthetic"]["gt/rte_m"]
    import sqlite3

    assert sqlite3.connect(work / "mlflow.db").execute("PRAGMA integrity_check").fetchone()[0] == "ok"


def test_fallback_replays_the_open_runs(tmp_path, monkeypatch):
    """Unit: a remote store that fails mid-cell -> the suite and the open cell are
    re-created in the fallback store with all they had logged, ids stay the same."""
    from mlflow.tracking import MlflowClient

    from bench import tracking

    monkeypatch.setattr(tracking.client, "server_alive", lambda uri, timeout=3.0: True)  # where the tracker looks it up
    real_connect = tracking.Tracker._connect

    def connect(self, uri, artifacts):  # the "server" is a SQLite store that we can break
        if uri.startswith("http"):
            uri = f"sqlite:///{tmp_path / 'server.db'}"
        real_connect(self, uri, artifacts)

    monkeypatch.setattr(tracking.Tracker, "_connect", connect)
    t = tracking.Tracker("http://127.0.0.1:9/", "bench", tmp_path)
    suite = t.start_suite("s", {"bench.seed": "0"}, {"a": 1})
    t.log_text(suite, "{}", "suite_config.json")
    done = t.start_cell(suite, "m|d", "m on d", {}, {"x": 2})
    t.log_metrics(done, {"gt/rte_m": 1.5})
    t.end(done)
    cell = t.start_cell(suite, "n|d", "n on d", {}, {"y": 3})
    t.log_metrics(cell, {"train/loss": 0.5}, step=10)

    def dead(*a, **k):
        raise ConnectionError("Connection refused")

    monkeypatch.setattr(t.client, "log_batch", dead)
    t.log_metrics(cell, {"gt/rte_m": 0.25})  # fails on the "server", lands in the fallback
    t.log_text(cell, "id,ok\n", "pairs.csv")
    t.end(cell)
    t.end(suite)
    assert t.fell_back and "fallback store" in t.notice()
    fb = MlflowClient(tracking.fallback_uri(tmp_path))
    exp = fb.get_experiment_by_name("bench").experiment_id
    runs = {r.data.tags.get("bench.cell", "suite"): r for r in fb.search_runs([exp])}
    assert sorted(runs) == ["n|d", "suite"]  # the finished cell stayed on the server only
    assert runs["suite"].data.tags["bench.origin_run_id"] == suite
    assert runs["n|d"].data.tags["mlflow.parentRunId"] == runs["suite"].info.run_id
    assert runs["n|d"].data.params == {"y": "3"}
    assert runs["n|d"].data.metrics == {"train/loss": 0.5, "gt/rte_m": 0.25}
    assert runs["n|d"].info.status == "FINISHED" and runs["suite"].info.status == "FINISHED"
    assert [a.path for a in fb.list_artifacts(runs["suite"].info.run_id)] == ["suite_config.json"]


def test_server_answering_500_falls_back(tmp_path, monkeypatch):
    """A server that is up (/health 200) but fails every API call with 500 (its
    own store is broken): the suite's tracker goes to the fallback store."""
    import http.server
    import socketserver
    import threading

    from bench import tracking

    class Broken(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            self.send_response(200 if self.path.endswith("/health") else 500)
            self.end_headers()
            self.wfile.write(b"OK" if self.path.endswith("/health") else b"database disk image is malformed")

        do_POST = do_GET

        def log_message(self, *a):
            pass

    srv = socketserver.TCPServer(("127.0.0.1", 0), Broken)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    monkeypatch.setenv("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "0")
    try:
        uri = f"http://127.0.0.1:{srv.server_address[1]}"
        assert tracking.server_alive(uri)
        t = tracking.Tracker(uri, "bench", tmp_path)
        suite = t.start_suite("s", {}, {"a": 1})
        t.end(suite)
    finally:
        srv.shutdown()
        srv.server_close()
    assert t.fell_back and t.uri == tracking.fallback_uri(tmp_path)
    assert "500" in t.notice() and "bench sync" in t.notice()
