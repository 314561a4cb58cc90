"""Evaluation: a method registers a whole test split in batches, and the per-pair
table and cell metrics that follow from it (pure: no tracking, no files)."""
from __future__ import annotations

import time
from typing import Mapping

import numpy as np
import torch

from .. import geometry as G
from .. import metrics as M
from ..api import BenchError, Method, Registration
from ..data import PairSet


def register_safely(method: Method, batch) -> Registration:
    """Register a batch; if the method raises, retry pair by pair and mark the pairs
    that still raise as not registered (identity, ok=False), their errors in ``info["errors"]``."""
    try:
        return method.register(batch)
    except BenchError:
        raise
    except Exception:  # noqa: BLE001 - retried pair by pair below
        pass
    regs = []
    for b in range(batch.batch_size):
        one = batch.select([b])
        try:
            regs.append(method.register(one))
        except Exception as e:  # noqa: BLE001 - recorded per pair
            regs.append(Registration(T_tgt_src=G.identity(1, batch.src.dtype, batch.device),
                                     ok=torch.zeros(1, dtype=torch.bool, device=batch.device),
                                     info={"errors": [f"{one.ids[0] if one.ids else b}: {type(e).__name__}: {e}"]}))
    return Registration.concat(regs)


def evaluate(method: Method, test: PairSet, batch_size: int, device: str = "cpu", progress: bool = True,
             desc: str = "evaluate") -> Registration:
    """Register every test pair in batches: one :class:`Registration` over the split, on
    the CPU. ``pair_seconds`` is each pair's time: the method's own where it times pairs
    one by one, else its batch's wall clock divided by the batch size. One warm-up pair is
    registered first and not timed. ``ok`` is also False where the transform is not finite;
    ``info["errors"]`` lists the pairs whose registration raised."""
    from tqdm.auto import tqdm

    method.to(device)
    if len(test):
        try:
            method.register(test.batch(slice(0, 1)).to(device))  # warm-up, excluded
        except Exception:  # noqa: BLE001 - the timed pass records the failure
            pass
    regs = []
    with tqdm(total=len(test), desc=desc, unit="pair", disable=not progress, leave=False) as bar:
        for batch in test.batches(batch_size):
            batch = batch.to(device)
            t0 = time.perf_counter()
            reg = register_safely(method, batch)
            dt = time.perf_counter() - t0
            timed = reg.pair_seconds is not None
            per_pair = (reg.pair_seconds.detach().double().cpu() if timed
                        else torch.full((batch.batch_size,), dt / batch.batch_size, dtype=torch.float64))
            regs.append(Registration(**{**reg.detached().__dict__, "ok": reg.ok_mask.detach().cpu(),
                                        "seconds": dt, "pair_seconds": per_pair,
                                        "info": {"errors": list(reg.info.get("errors", [])),
                                                 "timing": ["per pair" if timed else "batch / size"] * batch.batch_size}}))
            bar.update(batch.batch_size)
    r = Registration.concat(regs) if regs else Registration(T_tgt_src=torch.zeros(0, 4, 4))
    ok = r.ok_mask & torch.isfinite(r.T_tgt_src).flatten(1).all(-1)
    return Registration(**{**r.__dict__, "ok": ok, "info": {"errors": list(r.info.get("errors", [])),
                                                             "timing": list(r.info.get("timing", []))}})


def pair_table(test: PairSet, ev: Registration, teacher: Registration | None, direction: str) -> dict[str, np.ndarray]:
    """Per-pair columns: id, ok, seconds, steps, gt/<metric>, teacher/<metric>."""
    cols: dict[str, np.ndarray] = {
        "id": np.asarray(test.ids if test.ids else [str(i) for i in range(len(test))]),
        "ok": ev.ok_mask.numpy().astype(bool),
        "seconds": pair_seconds(ev),
        # how "seconds" was measured: "per pair" (the method timed each pair) or "batch / size"
        # (a batched method's wall clock for the batch divided by its size)
        "seconds_measured": np.asarray(ev.info.get("timing") or ["batch / size"] * len(test)),
    }
    if ev.steps is not None:
        cols["steps"] = ev.steps.double().numpy()
    T = torch.where(torch.isfinite(ev.T_tgt_src), ev.T_tgt_src, torch.eye(4).expand_as(ev.T_tgt_src))
    gt = M.per_pair(test.src, test.tgt, test.src_mask, test.tgt_mask, T, test.T_gt,
                    src_final=ev.src_final, adj=ev.adj, adj_ref=test.adj_gt, direction=direction)
    for k, v in gt.items():
        cols[f"gt/{k}"] = v.numpy()
    if teacher is not None:
        tt = M.per_pair(test.src, test.tgt, test.src_mask, test.tgt_mask, T, teacher.T_tgt_src,
                        src_final=ev.src_final, adj=ev.adj, src_ref=teacher.src_final, adj_ref=teacher.adj,
                        direction=direction)
        for k, v in tt.items():
            cols[f"teacher/{k}"] = v.numpy()
    return cols


def pair_seconds(ev: Registration) -> np.ndarray:
    return (ev.pair_seconds.numpy() if ev.pair_seconds is not None
            else np.zeros(ev.batch_size, dtype=np.float64))


def cell_metrics(cols: Mapping[str, np.ndarray], ev: Registration, teacher: Registration | None, test: PairSet,
                 method: Method, thresholds: M.RRThresholds
                 ) -> tuple[dict[str, float], np.ndarray | None, dict[str, np.ndarray] | None]:
    """The cell's logged metrics, the per-step MSE^t values behind its box statistics, and the MSE^t curve
    (:func:`bench.metrics.step_curve`, with the per-step correspondence accuracy where both have a
    ``corr_trace``; None without a teacher's and the method's trace)."""
    out = M.summarize(cols, "gt/", thresholds)
    if teacher is not None:
        out.update(M.summarize(cols, "teacher/", thresholds))
    seconds = pair_seconds(ev)
    out["time/s_per_pair"] = float(np.mean(seconds)) if len(seconds) else float("nan")
    if ev.steps is not None:
        out["steps/mean"] = float(ev.steps.double().mean())
    out["model/params"] = float(method.num_parameters())
    step_values = curve = None
    if teacher is not None and ev.trace is not None and teacher.trace is not None:
        per = M.step_mse(ev.trace, ev.trace_lengths(), teacher.trace, teacher.trace_lengths(), test.src_mask)
        step_values = np.concatenate(per) if per else np.zeros(0)
        acc = None
        if (ev.corr_trace is not None and teacher.corr_trace is not None
                and ev.corr_trace.shape[-1] == teacher.corr_trace.shape[-1]):
            K = ev.corr_trace.shape[-1]
            qmask = test.tgt_mask if K == test.tgt_mask.shape[1] else test.src_mask
            acc = M.step_corr_acc(ev.corr_trace, ev.trace_lengths(), teacher.corr_trace, teacher.trace_lengths(), qmask)
            every = np.concatenate(acc) if acc else np.zeros(0)
            out["step/corr_acc_mean"] = float(every.mean()) if every.size else float("nan")
        curve = M.step_curve(per, acc)
        for k, v in M.box_stats(step_values).items():
            out[f"step/mse_{k}"] = v
    return out, step_values, curve
