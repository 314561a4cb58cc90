"""Resume: a suite killed in the middle of a cell (SIGKILL during training, SIGTERM or
Ctrl-C during evaluation) is finished by ``bench run resume=...``: finished cells are
neither recomputed nor logged twice, the running cell is redone (training from its
last checkpoint), and the results equal an uninterrupted run's."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import _fault_methods  # noqa: E402

SIZES = "+data_overrides={synthetic: {sizes: {train: 16, val: 4, test: 8}}}"
DATA = "datasets=[synthetic]"


def _same_results(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for m in a:
        assert a[m].keys() == b[m].keys()
        for d in a[m]:
            ka = {k: v for k, v in a[m][d].items() if not k.startswith("time/")}
            kb = {k: v for k, v in b[m][d].items() if not k.startswith("time/")}
            assert ka.keys() == kb.keys(), (m, d)
            for k in ka:
                assert ka[k] == pytest.approx(kb[k], rel=1e-12, abs=1e-12), (m, d, k)


def _cells(workdir: Path, suite_id: str) -> dict[str, list]:
    from mlflow.tracking import MlflowClient

    c = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    exp = c.get_experiment_by_name("bench").experiment_id
    out: dict[str, list] = {}
    for r in c.search_runs([exp], filter_string=f"tags.`mlflow.parentRunId` = '{suite_id}'", max_results=1000):
        out.setdefault(r.data.tags["bench.cell"], []).append(r)
    return out


def _live(runs) -> list:
    return [r for r in runs if r.info.status == "FINISHED" and r.data.tags.get("bench.superseded") != "true"]


# ----------------------------------------------------------------------------- in process (fast)


def test_ctrl_c_inside_a_cell_then_resume_last_in_process(tmp_path, monkeypatch, capfd):
    from bench.config import compose
    from bench.runner import run

    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    _fault_methods.install(monkeypatch)
    args = ["methods=[identity,slow_identity,o3d_p2p]", "progress=false", "seed=5", SIZES, DATA]
    monkeypatch.setenv("BENCH_FAULT_CFG", json.dumps({"slow_identity": {"interrupt": True}}))
    with pytest.raises(KeyboardInterrupt):
        run(compose([*args, f"workdir={tmp_path / 'a'}"]))
    said = capfd.readouterr().err
    monkeypatch.setenv("BENCH_FAULT_CFG", "{}")
    # the resume line names no methods: the suite's own config is used
    resumed = run(compose(["resume=last", "progress=false", f"workdir={tmp_path / 'a'}"]))
    clean = run(compose([*args, f"workdir={tmp_path / 'b'}"]))
    _same_results(resumed["results"], clean["results"])
    assert f"continue it with: bench run resume={resumed['suite_run_id']} workdir={tmp_path / 'a'}\n" in said
    cells = _cells(tmp_path / "a", resumed["suite_run_id"])
    assert sorted(cells) == ["identity|synthetic", "o3d_p2p|synthetic", "slow_identity|synthetic"]
    assert len(cells["identity|synthetic"]) == 1  # finished before the interrupt: not redone
    killed = [r for r in cells["slow_identity|synthetic"] if r.info.status == "KILLED"]
    assert len(killed) == 1 and killed[0].data.tags.get("bench.superseded") == "true"
    assert killed[0].data.tags["bench.error"].startswith("killed by Ctrl-C")  # a KILLED cell says why
    for key, runs in cells.items():
        assert len(_live(runs)) == 1, key


def test_a_killed_run_says_which_signal():
    from bench.runner.log import killed_reason

    assert killed_reason(KeyboardInterrupt("signal 15")).startswith("killed by signal 15 (SIGTERM) while it ran")
    assert killed_reason(KeyboardInterrupt()).startswith("killed by Ctrl-C")
    assert "resume" in killed_reason(KeyboardInterrupt())


def test_resume_of_unknown_suite_is_a_clear_error(tmp_path, monkeypatch):
    from bench.api import BenchError
    from bench.config import compose
    from bench.runner import run

    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    with pytest.raises(BenchError, match="resume=last: no suite has been run"):
        run(compose(["resume=last", f"workdir={tmp_path}", "progress=false"]))
    with pytest.raises(BenchError, match="resume=0123abc: no such suite run"):
        run(compose(["resume=0123abc", f"workdir={tmp_path}", "progress=false"]))


# ----------------------------------------------------------------------------- real kills (subprocess)


def _bench(args: list[str], workdir: Path, cfg: dict) -> subprocess.Popen:
    env = {**os.environ, "BENCH_FAULT_CFG": json.dumps(cfg), "BENCH_FAULT_MARKS": str(workdir / "marks")}
    env.pop("MLFLOW_TRACKING_URI", None)
    return subprocess.Popen([sys.executable, str(HERE / "_fault_methods.py"), "run", *args, f"workdir={workdir}"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _result(proc: subprocess.Popen, timeout: float = 300) -> dict:
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err[-3000:]
    return json.loads(out.strip().splitlines()[-1])


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 240) -> None:
    t0 = time.time()
    while not path.exists():
        if proc.poll() is not None:
            raise AssertionError(f"suite ended before {path.name}: {proc.stderr.read()[-3000:]}")
        if time.time() - t0 > timeout:
            proc.kill()
            raise AssertionError(f"{path.name} never appeared")
        time.sleep(0.05)


@pytest.mark.slow
def test_sigkill_in_training_and_sigterm_in_evaluation_then_resume(tmp_path):
    args = ["methods=[o3d_p2p,toy_translation,slow_identity]", "progress=false", "seed=11", SIZES, DATA]
    toy = {"steps": 30, "checkpoint_every": 5}
    work = tmp_path / "killed"

    # 1. SIGKILL while toy_translation trains (after its step-15 checkpoint)
    p = _bench(args, work, {"toy_translation": {**toy, "step_sleep_s": 0.25}})
    _wait_for(work / "marks" / "toy-step-17", p)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait(timeout=30)
    ckpts = sorted((work / ".bench" / "checkpoints").rglob("step-*.pt"))
    assert ckpts and ckpts[-1].name == "step-000015.pt"

    # 2. resume; SIGTERM (cluster pre-emption) while slow_identity evaluates
    p = _bench(["resume=last", "progress=false", SIZES], work,
               {"toy_translation": toy, "slow_identity": {"sleep_s": 120}})
    _wait_for(work / "marks" / "slow-register", p)
    os.killpg(p.pid, signal.SIGTERM)
    _, killed_err = p.communicate(timeout=60)
    assert p.returncode == 130, killed_err[-2000:]

    # 3. resume again: finishes
    resumed = _result(_bench(["resume=last", "progress=false"], work, {"toy_translation": toy}))
    clean = _result(_bench(args, tmp_path / "clean", {"toy_translation": toy}))
    _same_results(resumed["results"], clean["results"])

    # the killed run said the exact line that continued it
    assert f"continue it with: bench run resume={resumed['suite_run_id']} workdir={work}" in killed_err
    cells = _cells(work, resumed["suite_run_id"])
    assert len(cells["o3d_p2p|synthetic"]) == 1  # finished in the first attempt: kept, not logged again
    toy_runs = cells["toy_translation|synthetic"]
    assert sorted(r.info.status for r in toy_runs) == ["FINISHED", "KILLED"]
    live_toy = _live(toy_runs)[0]
    assert live_toy.data.metrics["fit/resumed_from_step"] == 15.0  # continued from the checkpoint
    assert live_toy.data.metrics["fit/steps"] == 30.0
    assert "SIGKILL" in next(r for r in toy_runs if r.info.status == "KILLED").data.tags["bench.error"]
    slow_runs = cells["slow_identity|synthetic"]
    assert sorted(r.info.status for r in slow_runs) == ["FINISHED", "KILLED"]
    assert "(SIGTERM)" in next(r for r in slow_runs if r.info.status == "KILLED").data.tags["bench.error"]
    for key, runs in cells.items():
        assert len(_live(runs)) == 1, key
    from mlflow.tracking import MlflowClient

    suite = MlflowClient(f"sqlite:///{work / 'mlflow.db'}").get_run(resumed["suite_run_id"])
    assert suite.info.status == "FINISHED"


def test_truncated_checkpoint_and_cache_on_resume(tmp_path, monkeypatch, capfd):
    """Interrupted in training; then the newest checkpoint and the dataset cache are
    truncated (a disk that filled up, a copy cut short). The resume says which files
    it could not use, continues from the previous checkpoint, rebuilds the cache,
    and still ends with the uninterrupted run's results."""
    from bench.config import compose
    from bench.runner import run

    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    _fault_methods.install(monkeypatch)
    toy = {"steps": 20, "checkpoint_every": 5}
    args = ["methods=[identity,toy_translation]", "progress=false", "seed=4", SIZES, DATA]
    monkeypatch.setenv("BENCH_FAULT_CFG", json.dumps({"toy_translation": {**toy, "interrupt_at_step": 13}}))
    with pytest.raises(KeyboardInterrupt):
        run(compose([*args, f"workdir={tmp_path / 'a'}"]))
    ckpts = sorted((tmp_path / "a" / ".bench" / "checkpoints").rglob("step-*.pt"))
    assert [p.name for p in ckpts] == ["step-000005.pt", "step-000010.pt"]
    ckpts[-1].write_bytes(ckpts[-1].read_bytes()[:100])
    caches = sorted((tmp_path / "a" / ".bench" / "cache" / "synthetic").glob("*.pt"))
    assert len(caches) == 1
    caches[0].write_bytes(caches[0].read_bytes()[:-500])
    capfd.readouterr()

    monkeypatch.setenv("BENCH_FAULT_CFG", json.dumps({"toy_translation": toy}))
    resumed = run(compose(["resume=last", "progress=false", f"workdir={tmp_path / 'a'}"]))
    err = capfd.readouterr().err
    assert f"cache file {caches[0]} is unreadable" in err and "rebuilding it" in err
    assert f"checkpoint {ckpts[-1]} is truncated or corrupt" in err and "trying the previous" in err
    clean = run(compose([*args, f"workdir={tmp_path / 'b'}"]))
    _same_results(resumed["results"], clean["results"])
    live = _live(_cells(tmp_path / "a", resumed["suite_run_id"])["toy_translation|synthetic"])[0]
    assert live.data.metrics["fit/resumed_from_step"] == 5.0
