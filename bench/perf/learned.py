"""Seconds per pair of every learned method at its ``paper`` preset, side by side in one run
(the paper's runtime/parameters table: NAR-P2Pv2+ 0.02 s against DCP 0.03 s and
GeoTransformer 0.13 s, on a GPU).

    python -m bench.perf.learned [--pairs 16] [--points 64] [--batch 1] [--repeats 3] [--threads 1] [--profile 5]
                                 [--throughput 64]

Each model is built at its paper sizes with the seed's initial weights (the architecture's
cost, not a trained model's accuracy: a paper-scale training is a GPU job) and registers the
same synthetic pairs, one pair per call by default as the paper times them; warm-up excluded,
best of ``--repeats``. A NAR model's time depends on how many processor steps it runs: an
untrained stop flag stops at random, so NAR models run the teacher's full trajectory length
here: their stop head is set to never fire, so each runs its full ``max_steps`` (the teacher's
trajectory length at the paper's 30 iterations plus the ground-truth step), the upper end of its
cost; a trained model that stops earlier is faster (``s_per_step`` gives the cost of one step).
For NAR models ``top_ops`` names the operators that take most of one register call (torch's
profiler, self CPU time), i.e. what dominates. Ratios are against ``naricp_p2pv2_plus``. Beside the latency,
``pairs_per_s``: the throughput of one call over ``--throughput`` pairs at once (a batch; 0: off), best of
``--repeats``.
The last line of output is one JSON object.
"""
from __future__ import annotations

import argparse
import json
import os
import time


def learned_methods() -> list[str]:
    """The NAR models trained with the ground-truth step (the paper's runtime rows) and the learned
    baselines, as their config files describe them (``describe: {group: ...}``)."""
    from bench.config import described, method_config

    return [m for m in described("nar") if method_config(m).get("plus")] + described("learned")


def never_stop(method):
    """Set a NAR model's stop head to never fire (an untrained stop flag fires at random), so that it runs its
    full ``max_steps``, the upper end of its cost; returns the head, or None for a model without one."""
    import torch

    stop = getattr(getattr(method.model, "decoders", None), "stop", None)
    if stop is None:
        heads = getattr(getattr(method.model, "decoders", None), "heads", None)
        stop = heads["stop"] if heads is not None and "stop" in heads else None
    if stop is not None:
        with torch.no_grad():
            for lin in (stop.l1, stop.l2):
                lin.weight.zero_()
                lin.bias.copy_(torch.tensor([10.0, -10.0], dtype=lin.bias.dtype, device=lin.bias.device))
    return stop


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=16)
    ap.add_argument("--points", type=int, default=64)
    ap.add_argument("--batch", type=int, default=1, help="pairs per register call (the paper: one)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--methods", nargs="*", default=learned_methods())
    ap.add_argument("--throughput", type=int, default=64, metavar="B",
                    help="also time one call over B pairs at once: pairs per second (0: off)")
    ap.add_argument("--profile", type=int, default=5, metavar="K",
                    help="for each NAR model, the K operators that take most of one register call (0: off)")
    a = ap.parse_args(argv)
    os.environ["OMP_NUM_THREADS"] = str(a.threads)
    import torch

    from bench.api import FitContext
    from bench.data.synthetic import DEFAULTS, make_split
    from bench.factory import create

    torch.set_num_threads(a.threads)
    cfg = dict(DEFAULTS, num_points=a.points)
    pairs = make_split(cfg, a.pairs, 0, "test")
    many = make_split(cfg, a.throughput, 2, "test") if a.throughput > 0 else None
    tiny = make_split(cfg, 8, 1, "train")
    rows: dict[str, dict] = {}
    for name in a.methods:
        # one optimiser step builds the paper-size model (epochs off: a paper preset may train by epochs)
        over = {"steps": 1, "epochs": None, "val_every": 10**6, "checkpoint_every": 10**6}
        m = create(name, "paper", **over)
        m.fit(tiny, None, FitContext(seed=0, progress=False))  # builds the paper-size model (one step)
        stop = never_stop(m)
        m.register(pairs.batch(slice(0, a.batch)))  # warm-up
        best = float("inf")
        steps = None
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            for s in range(0, len(pairs), a.batch):
                r = m.register(pairs.batch(slice(s, min(len(pairs), s + a.batch))))
            best = min(best, (time.perf_counter() - t0) / len(pairs))
            steps = None if r.steps is None else float(r.steps.double().mean())
        rows[name] = {"s_per_pair": best, "params": m.num_parameters(), "steps": steps}
        if many is not None:
            whole = many.batch(slice(0, len(many)))
            m.register(whole)  # warm-up at the batch's shapes
            t_batch = float("inf")
            for _ in range(a.repeats):
                t0 = time.perf_counter()
                m.register(whole)
                t_batch = min(t_batch, time.perf_counter() - t0)
            rows[name]["pairs_per_s"] = len(many) / t_batch
            rows[name]["batch_speedup"] = best * len(many) / t_batch  # against one pair a call
        if steps:
            rows[name]["s_per_step"] = best / steps
        if stop is not None and a.profile > 0:
            rows[name]["top_ops"] = _top_ops(lambda: m.register(pairs.batch(slice(0, a.batch))), a.profile)
        print(f"{name:22s} {best * 1e3:9.2f} ms/pair  {m.num_parameters():>12,d} params"
              + (f"  {steps:.1f} steps" if steps is not None else "")
              + (f"  {rows[name]['pairs_per_s']:8.1f} pairs/s at {len(many)} a call" if many is not None else ""),
              flush=True)
    ref = rows.get("naricp_p2pv2_plus", {}).get("s_per_pair")
    if ref:
        for r in rows.values():
            r["ratio_vs_naricp_p2pv2_plus"] = r["s_per_pair"] / ref
    out = {"benchmark": "learned", "threads": a.threads, "points": a.points, "batch": a.batch,
           "throughput_batch": a.throughput, "methods": rows}
    print(json.dumps(out))
    return out


def _top_ops(call, k: int) -> list[dict]:
    """The ``k`` operators with the most self CPU time in one ``call()``, with their share."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        call()
    events = [e for e in prof.key_averages() if e.self_cpu_time_total > 0]
    total = sum(e.self_cpu_time_total for e in events) or 1.0
    events.sort(key=lambda e: -e.self_cpu_time_total)
    return [{"op": e.key, "share": round(e.self_cpu_time_total / total, 3), "calls": e.count} for e in events[:k]]


if __name__ == "__main__":
    main()
