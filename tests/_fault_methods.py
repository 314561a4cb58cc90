"""Methods used only by the fault-tolerance tests, and a ``bench`` entry point that
registers them (``python tests/_fault_methods.py run ...``), so a suite can be run
in a subprocess, killed at a known place and resumed.

* ``slow_identity``: the identity, ``sleep_s`` per batch; touches ``<marks>/slow-register``;
  ``interrupt=True`` raises KeyboardInterrupt inside the cell (a Ctrl-C).
* ``toy_translation``: a Trainable that learns the mean source->target translation
  with :func:`bench.train.train`; ``step_sleep_s`` per step, checkpoints every
  ``checkpoint_every`` steps, touches ``<marks>/toy-step-<k>``; ``nan_at_step`` makes
  the loss NaN from that step on; ``nan_grad_at_step`` makes only the gradient NaN;
  ``interrupt_at_step`` raises KeyboardInterrupt at that step.

Method kwargs come from the JSON in ``$BENCH_FAULT_CFG`` ({name: {kwarg: value}}).
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import torch

from bench import geometry as G
from bench.api import Method, Registration
from bench.methods.learned import LearnedMethod

METHODS = {"slow_identity": "_fault_methods:SlowIdentity", "toy_translation": "_fault_methods:ToyTranslation"}


def _mark(event: str) -> None:
    d = os.environ.get("BENCH_FAULT_MARKS")
    if d:
        Path(d).mkdir(parents=True, exist_ok=True)
        (Path(d) / event).touch()


class SlowIdentity(Method):
    name = "slow_identity"
    kind = "floor"
    prepares = "nothing"

    def __init__(self, sleep_s: float = 0.0, interrupt: bool = False):
        self.sleep_s = float(sleep_s)
        self.interrupt = bool(interrupt)

    def register(self, batch):
        _mark("slow-register")
        if self.interrupt:
            raise KeyboardInterrupt("simulated Ctrl-C inside a cell")
        time.sleep(self.sleep_s)
        return Registration(T_tgt_src=G.identity(batch.batch_size, batch.src.dtype, batch.device))


class _Shift(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.t = torch.nn.Parameter(torch.zeros(3, dtype=torch.float64))


class ToyTranslation(LearnedMethod):
    """The mean source->target centroid translation, trained through the learned-method base."""

    name = "toy_translation"
    prepares = "centroids"

    def __init__(self, steps: int = 30, step_sleep_s: float = 0.0, checkpoint_every: int = 5,
                 nan_at_step: int | None = None, nan_grad_at_step: int | None = None, debug: bool = False,
                 interrupt_at_step: int | None = None):
        super().__init__(steps=int(steps), lr=0.3, grad_clip=100.0, val_every=10, checkpoint_every=int(checkpoint_every),
                         log_every=5, batch_size=4, debug=bool(debug))
        self.step_sleep_s = float(step_sleep_s)
        self.nan_at_step, self.nan_grad_at_step, self.interrupt_at_step = nan_at_step, nan_grad_at_step, interrupt_at_step
        self.model = _Shift()
        self.model_args_ = {}
        self.resumed_from = 0

    def make_model(self, args):
        return _Shift()

    def fit(self, train, val, ctx):
        from bench.train import latest_checkpoint

        key = f"{self.config_key()}-s{int(ctx.seed)}"
        found = latest_checkpoint(ctx.checkpoint_dir, key) if ctx.checkpoint_dir else None
        self.resumed_from = found[0] if found else 0
        out = super().fit(train, val, ctx)
        return {**out, "resumed_from_step": float(self.resumed_from)}

    def training_item(self, pairs, index):
        b = pairs.batch(index)
        sm, tm = b.masks()
        src_c = (b.src * sm[..., None]).sum(1) / sm.sum(1, keepdim=True)
        tgt_c = (b.tgt * tm[..., None]).sum(1) / tm.sum(1, keepdim=True)
        return src_c.double(), tgt_c.double()

    def loss(self, module, item, gen):
        s, t = item
        step = self.step
        if gen is not None:
            _mark(f"toy-step-{step}")
            if self.interrupt_at_step is not None and step == self.interrupt_at_step:
                raise KeyboardInterrupt(f"simulated Ctrl-C at training step {step}")
            time.sleep(self.step_sleep_s)
        loss = ((s + module.t - t) ** 2).sum(-1).mean()
        if gen is not None and self.nan_at_step is not None and step >= self.nan_at_step:
            loss = loss * float("nan")
        if gen is not None and self.nan_grad_at_step is not None and step >= self.nan_grad_at_step:
            loss = loss + 0.0 * torch.sqrt(module.t.sum() * 0.0)  # value 0, gradient 0 * inf = NaN
        return loss, {"loss": float(loss.detach())}

    def register(self, batch):
        T = G.identity(batch.batch_size, batch.src.dtype, batch.device)
        T[:, :3, 3] = self.model.t.detach().to(batch.src.dtype)
        return Registration(T_tgt_src=T)


def install(monkeypatch=None) -> None:
    """Register the test methods and feed their kwargs from $BENCH_FAULT_CFG
    (through pytest's ``monkeypatch`` when given, so it is undone after the test)."""
    from bench import config, registry

    original = config._load_group

    def load(group, name, preset, overrides):
        if group == "method" and name in METHODS:
            kw = json.loads(os.environ.get("BENCH_FAULT_CFG", "{}")).get(name, {})
            return {**kw, **dict(overrides or {})}
        return original(group, name, preset, overrides)

    if monkeypatch is None:
        registry.BUILTIN.update(METHODS)
        config._load_group = load
    else:
        for k, v in METHODS.items():
            monkeypatch.setitem(registry.BUILTIN, k, v)
        monkeypatch.setattr(config, "_load_group", load)


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import _fault_methods  # the module under its import name, so registry paths resolve

    _fault_methods.install()
    from bench.cli import main

    raise SystemExit(main(sys.argv[1:]))
