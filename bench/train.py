"""One training loop for every learned method.

``train(module, loss_fn, batch_for_step, val_fn, cfg, log, checkpoint_dir)``: the
optimiser of ``cfg`` (Adam, AdamW or SGD, with weight decay), a learning-rate schedule
(constant, cosine or step), gradient clipping by norm, a tqdm bar, validation every ``val_every`` steps, ``log(metrics,
step)`` for the caller's tracker (the runner passes MLflow's; nothing here imports
mlflow), and checkpoints every ``checkpoint_every`` steps (``bench.checkpoint``:
atomic, hash-tagged, read back with ``torch.load(weights_only=True)``).

Determinism and resume: batches come from ``batch_for_step(step)`` and every step's
random numbers (teacher forcing, sampling) from a generator seeded by
``(seed, step)``, so a run resumed from the checkpoint at step ``k`` continues exactly
as the uninterrupted run would have. A non-finite loss stops training with a
:class:`TrainingDiverged` error naming the step and the last good checkpoint.
"""
from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import torch

from .api import BenchError, LogFn
from .checkpoint import CheckpointError, load_checkpoint, save_checkpoint

Tensor = torch.Tensor
LossFn = Callable[[torch.nn.Module, Any, torch.Generator], "tuple[Tensor, Mapping[str, float]]"]


class TrainingDiverged(BenchError):
    """The loss became NaN or infinite."""


OPTIMIZERS = ("adam", "adamw", "sgd")
SCHEDULES = ("constant", "cosine", "step")


@dataclass(frozen=True)
class TrainConfig:
    """How a module is trained. ``steps`` optimiser steps, or ``epochs`` passes over
    ``num_pairs`` training pairs in batches of ``batch_size`` (see :meth:`total_steps`)."""

    steps: int = 1000
    lr: float = 1e-3
    #: gradient clipping by global norm (``inf``: none)
    grad_clip: float = 1.0
    #: "adam" | "adamw" | "sgd"
    optimizer: str = "adam"
    weight_decay: float = 0.0
    #: SGD momentum (ignored by Adam/AdamW)
    momentum: float = 0.9
    #: "constant" | "cosine" (to ``min_lr`` at the last step) | "step" (x ``lr_gamma`` every ``lr_step_every``)
    schedule: str = "constant"
    min_lr: float = 0.0
    lr_step_every: int = 1000
    lr_gamma: float = 0.1
    #: when set, training lasts this many epochs instead of ``steps``
    epochs: int | None = None
    batch_size: int = 8
    num_pairs: int = 0
    val_every: int = 100
    checkpoint_every: int = 100
    log_every: int = 10
    keep_checkpoints: int = 2
    seed: int = 0
    progress: bool = True
    #: config hash written into every checkpoint; a checkpoint of another config is ignored
    key: str = "default"
    #: check every parameter's gradient before each optimiser step (names the bad ones)
    debug: bool = False

    def __post_init__(self) -> None:
        if self.optimizer not in OPTIMIZERS:
            raise BenchError(f"optimizer={self.optimizer!r}: use one of {', '.join(OPTIMIZERS)}")
        if self.schedule not in SCHEDULES:
            raise BenchError(f"schedule={self.schedule!r}: use one of {', '.join(SCHEDULES)}")
        if self.epochs is not None and (self.epochs < 1 or self.num_pairs < 1):
            raise BenchError(f"epochs={self.epochs} needs epochs >= 1 and training pairs (got {self.num_pairs})")

    def total_steps(self) -> int:
        """``steps``, or ``epochs`` x the steps of one epoch (as :func:`sample_indices` draws them)."""
        if self.epochs is None:
            return int(self.steps)
        return int(self.epochs) * max(1, self.num_pairs // max(1, self.batch_size))

    def lr_at(self, step: int) -> float:
        """The learning rate of optimiser step ``step`` (0-based): a pure function of the
        step, so a resumed run follows the same schedule with no scheduler state."""
        if self.schedule == "cosine":
            frac = min(1.0, step / max(1, self.total_steps()))
            return self.min_lr + 0.5 * (self.lr - self.min_lr) * (1.0 + math.cos(math.pi * frac))
        if self.schedule == "step":
            return self.lr * self.lr_gamma ** (step // max(1, self.lr_step_every))
        return self.lr


def make_optimizer(params, cfg: TrainConfig) -> torch.optim.Optimizer:
    if cfg.optimizer == "adamw":
        return torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    if cfg.optimizer == "sgd":
        return torch.optim.SGD(params, lr=cfg.lr, momentum=cfg.momentum, weight_decay=cfg.weight_decay)
    return torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)


def step_generator(seed: int, step: int) -> torch.Generator:
    return torch.Generator().manual_seed((int(seed) * 1_000_003 + int(step)) % (2**63 - 1))


def sample_indices(n: int, batch_size: int, seed: int, step: int) -> Tensor:
    """The pair indices of training step ``step``: epochs of seeded permutations."""
    per_epoch = max(1, n // batch_size)
    epoch, k = divmod(step, per_epoch)
    perm = torch.randperm(n, generator=step_generator(seed + 7, epoch))
    return perm[k * batch_size : (k + 1) * batch_size] if n >= batch_size else perm


_CKPT = re.compile(r"step-(\d+)\.pt$")


def _checkpoints(d: Path) -> list[tuple[int, Path]]:
    if not d.exists():
        return []
    out = [(int(m.group(1)), p) for p in d.iterdir() if (m := _CKPT.search(p.name))]
    return sorted(out)


def latest_checkpoint(checkpoint_dir: str | Path, key: str) -> tuple[int, dict] | None:
    """The newest readable checkpoint of config ``key`` in ``checkpoint_dir``."""
    for step, path in reversed(_checkpoints(Path(checkpoint_dir))):
        try:
            return step, load_checkpoint(path, key)
        except CheckpointError as e:  # truncated / another config's: say so, try the one before
            import sys

            print(f"bench: warning: {e}; trying the previous checkpoint", file=sys.stderr, flush=True)
            continue
    return None


def check_gradients(module: torch.nn.Module, step: int, last_good: str = "none") -> None:
    """Raise :class:`TrainingDiverged` naming every parameter whose gradient holds
    NaN or inf (debug mode, before the optimiser step)."""
    bad = [name for name, p in module.named_parameters()
           if p.grad is not None and not bool(torch.isfinite(p.grad).all())]
    if bad:
        raise TrainingDiverged(
            f"non-finite gradient at step {step} in {len(bad)} parameter(s): {', '.join(bad[:10])}"
            f"{' ...' if len(bad) > 10 else ''}; the weights were not updated; last good checkpoint: {last_good}"
        )


#: training steps timed before the estimate of the rest is said
ESTIMATE_AFTER = 10


def _say(message: str) -> None:
    import sys

    print(f"bench: {message}", file=sys.stderr, flush=True)


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def train(
    module: torch.nn.Module,
    loss_fn: LossFn,
    batch_for_step: Callable[[int], Any],
    val_fn: Callable[[torch.nn.Module], Mapping[str, float]] | None,
    cfg: TrainConfig,
    log: LogFn | None = None,
    checkpoint_dir: str | Path | None = None,
    resume: bool = True,
) -> dict[str, float]:
    """Train ``module`` for ``cfg.total_steps()`` steps; returns the last training and validation figures."""
    from tqdm.auto import tqdm

    opt = make_optimizer(module.parameters(), cfg)
    total = cfg.total_steps()
    start = 0
    ckdir = Path(checkpoint_dir) if checkpoint_dir is not None else None
    last_good = "none (no checkpoint written yet)"
    if ckdir is not None and resume:
        found = latest_checkpoint(ckdir, cfg.key)
        if found is not None:
            step, state = found
            module.load_state_dict(state["model"])
            opt.load_state_dict(state["optim"])
            start = step
            last_good = str(ckdir / f"step-{step:06d}.pt")
    figures: dict[str, float] = {}

    def save(step: int) -> None:
        nonlocal last_good
        if ckdir is None:
            return
        path = ckdir / f"step-{step:06d}.pt"
        save_checkpoint(path, {"model": module.state_dict(), "optim": opt.state_dict(), "step": step}, cfg.key)
        last_good = str(path)
        for _, old in _checkpoints(ckdir)[: -max(1, cfg.keep_checkpoints)]:
            old.unlink(missing_ok=True)

    bar = tqdm(range(start, total), desc="train", disable=not cfg.progress, initial=start, total=total,
               leave=False)
    # say the work before it starts, and the estimate once the first steps are timed (the bar is gone afterwards)
    probe_at = start + min(ESTIMATE_AFTER, max(1, total - start))
    if cfg.progress and total > start:
        _say(f"training: {total - start} steps{f' (resumed at step {start} of {total})' if start else ''}; "
             f"an estimate after the first {probe_at - start}")
    t_start = time.perf_counter()
    val_s = 0.0  # seconds in validation, apart from the steps (bench.perf.training extrapolates each)
    for step in bar:
        module.train()
        batch = batch_for_step(step)
        loss, metrics = loss_fn(module, batch, step_generator(cfg.seed, step))
        if not torch.isfinite(loss):
            raise TrainingDiverged(
                f"training loss is {float(loss.detach())} at step {step} (figures {dict(metrics)}); "
                f"last good checkpoint: {last_good}"
            )
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.debug:
            check_gradients(module, step, last_good)
        gnorm = torch.nn.utils.clip_grad_norm_(module.parameters(), cfg.grad_clip)
        if not torch.isfinite(gnorm):  # never let a NaN step corrupt the weights
            raise TrainingDiverged(
                f"gradient norm is {float(gnorm)} at step {step} (loss {float(loss.detach()):.6g}); the weights were "
                f"not updated; last good checkpoint: {last_good} (train with debug=True to name the parameters)"
            )
        if cfg.schedule != "constant":
            for group in opt.param_groups:
                group["lr"] = cfg.lr_at(step)
        opt.step()
        done = step + 1
        if cfg.progress and done == probe_at and done < total:
            per = (time.perf_counter() - t_start) / (done - start)
            _say(f"training: {1 / per:.1f} steps/s over the first {done - start}; about "
                 f"{_duration(per * (total - done))} for the {total - done} left")
        figures = {**{k: float(v) for k, v in metrics.items()}, "grad_norm": float(gnorm)}
        if cfg.schedule != "constant":
            figures["lr"] = cfg.lr_at(step)
        if log is not None and (done % cfg.log_every == 0 or done == total):
            log(figures, done)
        if cfg.progress:
            bar.set_postfix(loss=f"{float(loss.detach()):.4f}")
        if val_fn is not None and (done % cfg.val_every == 0 or done == total):
            module.eval()
            t_val = time.perf_counter()
            val = {f"val/{k}": float(v) for k, v in val_fn(module).items()}
            val_s += time.perf_counter() - t_val
            figures.update(val)
            if log is not None:
                log(val, done)
        if done % cfg.checkpoint_every == 0 or done == total:
            save(done)
    bar.close()
    module.eval()
    if not figures and val_fn is not None:  # resumed at the end: report validation again
        figures = {f"val/{k}": float(v) for k, v in val_fn(module).items()}
    figures["steps"] = float(total)
    loop_s = time.perf_counter() - t_start
    # this call's time split (a resumed call: its own steps only): the steps with their checkpoints, and validation
    figures["seconds_steps"], figures["seconds_val"] = loop_s - val_s, val_s
    return {k: v for k, v in figures.items() if math.isfinite(v)}
