"""Multirun sweeps: `bench run -m seed=1,2` runs two suites, through hydra's launchers."""
import pytest

from bench.tracking import SUITE_TAG, Tracker, default_uri
from conftest import run_cli

SMALL = ["methods=[identity]", "datasets=[synthetic]", "progress=false", "+data_overrides.synthetic.sizes={train: 2, val: 2, test: 4}",
         "+data_overrides.synthetic.num_points=8"]


def _suite_seeds(workdir):
    tr = Tracker(default_uri(workdir), "bench", workdir)
    runs = tr.client.search_runs([tr.experiment_id], filter_string=f"tags.`{SUITE_TAG}` = 'suite'")
    return sorted((r.data.tags["bench.seed"], r.info.status) for r in runs)


@pytest.mark.slow
@pytest.mark.parametrize("launcher", ["submitit_local", "joblib"])
def test_two_job_sweep(tmp_path, launcher):
    r = run_cli("run", "-m", f"hydra/launcher={launcher}", "seed=1,2", f"workdir={tmp_path}", *SMALL, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert _suite_seeds(tmp_path) == [("1", "FINISHED"), ("2", "FINISHED")]


def test_sweep_with_a_typo_launches_nothing(tmp_path):
    r = run_cli("run", "-m", "seed=1,2", "methodz=[identity]", f"workdir={tmp_path}", cwd=tmp_path)
    assert r.returncode == 2 and "methodz" in r.stderr
    assert not (tmp_path / "mlflow.db").exists()
