"""NAR-*ICP inference latency (batch 1) and throughput (batched), per variant.

    python -m bench.perf.naricp_inference [--preset quick] [--points 32] [--pairs 16] [--batch 16]

Models are freshly initialised with the preset's config and their stop head is
biased never to fire, so every variant runs its full step cap (``P2``: one step per
teacher iteration, ``P12``: two, plus one for the ground-truth step of ``+`` models;
``nar_clrs`` runs the teacher's trajectory length, which includes running the
teacher on the pair). The per-step time is what the learned termination saves per
step it cuts. Ends with one JSON line.
"""
from __future__ import annotations

import argparse
import json
import time

import torch

from ..config import described

#: every NAR-*ICP variant, in the tables' order (the methods whose describe block says group: nar)
VARIANTS = tuple(described("nar"))


def main(argv=None) -> None:
    from bench.config import method_config
    from bench.data.synthetic import DEFAULTS, make_split
    from bench.factory import create

    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--points", type=int, default=32)
    ap.add_argument("--pairs", type=int, default=16)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS))
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    test = make_split(dict(DEFAULTS, num_points=a.points, rotation_max_deg=90.0), a.pairs, 5, "perf")
    out = {"preset": a.preset, "points": f"2x{a.points}", "threads": a.threads, "variants": {}}
    for name in a.variants:
        m = create(name, **method_config(name, a.preset))
        torch.manual_seed(0)
        m._build(0)
        with torch.no_grad():
            m.model.decoders.heads["stop"].l2.bias.copy_(torch.tensor([50.0, -50.0]))
        m.register(test.batch(slice(0, 1)))  # warm-up
        lat, steps = [], []
        for i in range(a.pairs):
            b = test.batch(slice(i, i + 1))
            t0 = time.perf_counter()
            r = m.register(b)
            lat.append(time.perf_counter() - t0)
            steps.append(int(r.steps[0]))
        t0 = time.perf_counter()
        n = 0
        for s in range(0, a.pairs, a.batch):
            r = m.register(test.batch(slice(s, min(a.pairs, s + a.batch))))
            n += r.T_tgt_src.shape[0]
        thr = n / (time.perf_counter() - t0)
        lat_s = sorted(lat)[len(lat) // 2]
        mean_steps = sum(steps) / len(steps)
        row = {"latency_s_per_pair": lat_s, "throughput_pairs_per_s": thr, "steps_mean": mean_steps,
               "seconds_per_step": lat_s / max(mean_steps, 1), "params": m.num_parameters()}
        out["variants"][name] = row
        print(f"{name:>20}: {1e3 * lat_s:8.1f} ms/pair (batch 1), {thr:7.1f} pairs/s (batch {a.batch}), "
              f"{mean_steps:5.1f} steps, {1e3 * row['seconds_per_step']:6.2f} ms/step, {row['params']} params", flush=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
