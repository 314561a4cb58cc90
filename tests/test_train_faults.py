"""Numerical faults in training: a NaN/inf loss or gradient stops training with the
step and the last good checkpoint named, the weights are not updated, and the
runner marks the cell FAILED and goes on with the suite."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

from bench.train import TrainConfig, TrainingDiverged, train

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _fault_methods  # noqa: E402


class _Lin(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.w = torch.nn.Parameter(torch.ones(3))
        self.b = torch.nn.Parameter(torch.zeros(1))


def _loss(bad_step: int, kind: str):
    def loss_fn(module, batch, gen):
        step = batch
        loss = ((module.w - 2.0) ** 2).sum() + module.b.pow(2).sum()
        if step >= bad_step and kind == "loss_nan":
            loss = loss * float("nan")
        if step >= bad_step and kind == "loss_inf":
            loss = loss + float("inf")
        if step >= bad_step and kind == "grad_nan":  # finite loss, NaN gradient in w only
            loss = loss + 0.0 * torch.sqrt(module.w.sum() * 0.0)
        return loss, {"loss": float(loss.detach())}

    return loss_fn


@pytest.mark.parametrize("kind,what", [("loss_nan", "training loss is nan"), ("loss_inf", "training loss is inf")])
def test_nonfinite_loss_names_step_and_last_checkpoint(tmp_path, kind, what):
    m = _Lin()
    cfg = TrainConfig(steps=20, lr=0.1, checkpoint_every=5, val_every=100, progress=False, key="k")
    with pytest.raises(TrainingDiverged, match=rf"{what} at step 7.*last good checkpoint: .*step-000005\.pt"):
        train(m, _loss(7, kind), lambda s: s, None, cfg, None, tmp_path)
    assert torch.isfinite(m.w).all()


def test_nan_gradient_never_reaches_the_weights(tmp_path):
    m = _Lin()
    cfg = TrainConfig(steps=20, lr=0.1, checkpoint_every=5, val_every=100, progress=False, key="k")
    with pytest.raises(TrainingDiverged, match=r"gradient norm is nan at step 3.*not updated.*step-none|"
                                               r"gradient norm is nan at step 3.*last good checkpoint: none"):
        train(m, _loss(3, "grad_nan"), lambda s: s, None, cfg, None, tmp_path)
    assert torch.isfinite(m.w).all() and torch.isfinite(m.b).all()


def test_debug_mode_names_the_parameter(tmp_path):
    m = _Lin()
    cfg = TrainConfig(steps=20, lr=0.1, checkpoint_every=5, val_every=100, progress=False, key="k", debug=True)
    with pytest.raises(TrainingDiverged, match=r"non-finite gradient at step 5 in 1 parameter\(s\): w;.*step-000005"):
        train(m, _loss(5, "grad_nan"), lambda s: s, None, cfg, None, tmp_path)
    w_after = m.w.detach().clone()
    # the weights are those after step 5, the ones in the last good checkpoint
    from bench.checkpoint import load_checkpoint

    assert torch.equal(load_checkpoint(tmp_path / "step-000005.pt", "k")["model"]["w"], w_after)


def _suite_cfg(tmp_path, methods):
    from bench.config import compose

    cfg = compose([f"methods=[{','.join(methods)}]", f"workdir={tmp_path}", "progress=false", "datasets=[synthetic]",
                   "+data_overrides={synthetic: {sizes: {train: 16, val: 4, test: 8}}}"])
    return cfg


def test_runner_marks_diverged_cell_failed_and_goes_on(tmp_path, monkeypatch):
    from mlflow.tracking import MlflowClient

    from bench.runner import run

    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.setenv("BENCH_FAULT_CFG", '{"toy_translation": {"steps": 20, "nan_at_step": 12, "checkpoint_every": 5}}')
    _fault_methods.install(monkeypatch)
    out = run(_suite_cfg(tmp_path, ["toy_translation", "identity"]))
    err = out["results"]["toy_translation"]["synthetic"]["error"]
    assert "TrainingDiverged" in err and "at step 12" in err and "step-000010.pt" in err
    assert "gt/rte_m" in out["results"]["identity"]["synthetic"]  # the suite went on
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    runs = client.search_runs([client.get_experiment_by_name("bench").experiment_id],
                              filter_string="tags.`bench.method` = 'toy_translation'")
    assert len(runs) == 1 and runs[0].info.status == "FAILED"
    assert "at step 12" in runs[0].data.tags["bench.error"]


def test_training_says_its_steps_before_it_starts_and_an_estimate_after_the_first(capsys):
    """Issue 30: the step count before training, the rate and time left once the first steps are timed."""
    train(_Lin(), _loss(10**9, "none"), lambda s: s, None, TrainConfig(steps=25, progress=True))
    err = capsys.readouterr().err
    assert "training: 25 steps; an estimate after the first 10" in err
    assert "steps/s over the first 10; about" in err and "for the 15 left" in err
    train(_Lin(), _loss(10**9, "none"), lambda s: s, None, TrainConfig(steps=5, progress=False))
    assert "training:" not in capsys.readouterr().err  # progress=false: quiet
