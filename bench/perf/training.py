"""Training seconds of every learned method's ``quick`` preset on every default dataset, side by side
in one run (issue 30: each should train in about 3 minutes on a 2-core CPU).

    python -m bench.perf.training [--methods M ...] [--datasets D ...] [--probe 20] [--threads T]
                                  [--preset quick] [--workdir DIR] [OVERRIDE ...]

Each (method, dataset) is built and trained as ``bench run`` builds and trains its cell: the suite's
config at the preset, the same data, the cell's seed, a fresh trajectory cache (so no method reuses
another's teacher runs). ``--probe K`` (the default) trains K optimiser steps and extrapolates to the
preset's full length from the training loop's own time split (``bench.train.train``): the fixed cost
(data preparation, the teacher's trajectories, a contrastive encoder's pre-training, model
construction) once, the steps at their measured rate, and each validation the preset would run at the
measured cost of one. ``--probe 0`` trains the whole preset and reports what it took. A method whose
loop is not ``bench.train.train`` (the CLRS reference) is extrapolated linearly from its probe, an
upper bound (its fixed cost counted once per probe length). Threads: torch's default, as a ``bench
run`` cell gets (``--threads`` sets it). The last line of output is one JSON object of figures.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path


def learned_methods() -> list[str]:
    """Every registered method that trains and can run here (an optional extra that is not installed: left out)."""
    from bench import registry
    from bench.api import Trainable

    out = []
    for name in registry.available():
        cls = registry.resolve(name)
        if cls.kind == "learned" and issubclass(cls, Trainable) and not getattr(cls, "unavailable", lambda: "")():
            out.append(name)
    return out


def default_datasets() -> list[str]:
    from bench.config import compose

    return list(compose([])["datasets"])


def time_cell(spec, vname: str, splits, seed: int, probe: int, device: str = "cpu") -> dict:
    """Train ``spec`` on ``splits`` as the runner's cell would (``probe`` > 0: only that many steps, then the
    full preset extrapolated); returns the cell's figures."""
    from bench import registry
    from bench.api import FitContext

    method = registry.build(spec.base, spec.cfg)
    method.name = spec.name
    ts = getattr(method, "train_settings", None)
    row: dict = {"method": spec.name, "dataset": vname, "train_pairs": len(splits.train)}
    if ts is not None:
        full = replace(ts, num_pairs=max(1, len(splits.train)))
        steps, val_every = full.total_steps(), int(full.val_every)
        if probe > 0:
            k = min(probe, steps)
            method.train_settings = replace(ts, steps=k, epochs=None, val_every=k, checkpoint_every=k)
    elif hasattr(method, "steps"):  # its own loop (the CLRS reference)
        steps, val_every = int(method.steps), 0
        if probe > 0:
            method.steps = min(probe, steps)
    else:
        return {**row, "error": "no training steps to time (neither train_settings nor steps)"}
    k = steps if probe <= 0 else min(probe, steps)
    with tempfile.TemporaryDirectory(prefix="bench-perf-training-") as tmp:
        ctx = FitContext(seed=seed, device=device, progress=False, checkpoint_dir=None,
                         cache_dir=str(Path(tmp) / "cache"), log=None)
        t0 = time.perf_counter()
        out = method.fit(splits.train, splits.val, ctx) or {}
        wall = time.perf_counter() - t0
    row.update(steps=steps, timed_steps=k, timed_seconds=wall)
    if probe <= 0 or k == steps:
        row.update(seconds=wall, how="measured")
    elif "seconds_steps" in out:
        step_s = float(out["seconds_steps"]) / k
        val_s = float(out.get("seconds_val", 0.0))  # one validation (at the probe's end)
        fixed = max(0.0, wall - float(out["seconds_steps"]) - val_s)
        n_val = math.ceil(steps / max(1, val_every))
        row.update(seconds=fixed + step_s * steps + val_s * n_val, how=f"extrapolated from {k} steps",
                   fixed_seconds=fixed, seconds_per_step=step_s, validations=n_val, seconds_per_validation=val_s)
    else:
        row.update(seconds=wall * steps / k, how=f"linear from {k} steps (an upper bound)",
                   seconds_per_step=wall / k)
    return row


def _timed(the_plan, spec, vname: str, suite_seed: int, probe: int) -> dict:
    """One (method, dataset) timed with the cell's own seed; an error is its row, never the end of the run."""
    from bench.runner.log import cell_seed, seed_everything

    tname, tsplits = the_plan.training_for(vname, spec)
    seed = cell_seed(suite_seed, f"{spec.model_of or spec.name}|{vname}")
    seed_everything(seed)
    try:
        return time_cell(spec, tname, tsplits, seed, probe)
    except Exception as e:  # noqa: BLE001 - one method that cannot train never hides the others' figures
        return {"method": spec.name, "dataset": tname, "error": f"{type(e).__name__}: {e}"}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--methods", nargs="*", default=None, help="default: every learned method that can run here")
    ap.add_argument("--datasets", nargs="*", default=None, help="default: the default suite's datasets")
    ap.add_argument("--probe", type=int, default=20, metavar="K",
                    help="train K steps and extrapolate to the preset's length (0: train the whole preset)")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default, as bench run)")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workdir", default=".", help="where the datasets' cache lives (bench run's workdir)")
    ap.add_argument("--object-points", type=int, default=32,
                    help="points per object of the datasets given to the methods that read them (_contrastive)")
    ap.add_argument("--budget", type=float, default=180.0, help="seconds a quick preset should take (the verdict)")
    ap.add_argument("overrides", nargs="*", help="hydra overrides of the suite, as bench run takes them "
                    "(+data_overrides.synthetic.num_points=32)")
    a = ap.parse_args(argv)
    if a.threads > 0:
        os.environ["OMP_NUM_THREADS"] = str(a.threads)
    import torch

    from bench.config import compose
    from bench.runner.plan import plan
    from bench.schema import validate

    if a.threads > 0:
        torch.set_num_threads(a.threads)
    methods = a.methods or learned_methods()
    datasets = a.datasets or default_datasets()
    from bench import registry

    # methods that read each object's points (the _contrastive models) get datasets that keep them, as
    # experiment=contrastive gives them (the same pairs: the centroids do not change with object_points)
    needs = [m for m in methods if getattr(registry.resolve(m), "needs_object_points", False)]
    groups = [(g, extra) for g, extra in (([m for m in methods if m not in needs], []),
                                          (needs, [f"+data_overrides.{d}.object_points={a.object_points}"
                                                   for d in datasets])) if g]
    plans = []
    for group, extra in groups:
        cfg = validate(compose([f"methods=[{','.join(group)}]", f"datasets=[{','.join(datasets)}]",
                                f"preset={a.preset}", f"seed={a.seed}", f"workdir={a.workdir}", "progress=false",
                                *extra, *a.overrides]))
        plans.append((cfg, plan(cfg)))
    rows = []
    print(f"training seconds at preset {a.preset}, {torch.get_num_threads()} thread(s), "
          f"{'the whole preset' if a.probe <= 0 else f'{a.probe} steps timed, the rest extrapolated'}", flush=True)
    print(f"{'method':34s} {'dataset':18s} {'steps':>6s} {'seconds':>8s}  how", flush=True)
    for cfg, the_plan in plans:
        for vname in the_plan.variants:
            for spec in the_plan.methods:
                row = _timed(the_plan, spec, vname, int(cfg["seed"]), a.probe)
                rows.append(row)
                if "error" in row:
                    print(f"{spec.name:34s} {row['dataset']:18s} error: {row['error']}", flush=True)
                else:
                    print(f"{spec.name:34s} {row['dataset']:18s} {row['steps']:6d} {row['seconds']:8.1f}  {row['how']}",
                          flush=True)
    timed = [r for r in rows if "seconds" in r]
    over = sorted({r["method"] for r in timed if r["seconds"] > a.budget})
    summary = {"benchmark": "training", "preset": a.preset, "threads": torch.get_num_threads(), "probe": a.probe,
               "budget_s": a.budget, "cells": rows,
               "per_method_max_s": {m: max(r["seconds"] for r in timed if r["method"] == m)
                                    for m in dict.fromkeys(r["method"] for r in timed)},
               "over_budget": over, "total_s": sum(r["seconds"] for r in timed)}
    print(f"{len(over)} of {len(summary['per_method_max_s'])} method(s) over {a.budget:.0f} s on some dataset"
          + (f": {', '.join(over)}" if over else ""), flush=True)
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    main()
