"""Processor speed and memory: the factorised bipartite Triplet-MPNN against the naive
dense CLRS implementation of the same computation (``(B, L, L, L, F)`` triplets over all
``L = N + M`` nodes), side by side in one run.

    python -m bench.perf.processor [--sizes 32 64 128] [--hidden 128] [--batch 8] [--steps 15]

One *training step* = ``--steps`` recurrent processor steps on random embeddings,
a loss on the node and edge outputs, backward, Adam. Every (implementation, size)
runs in a fresh subprocess so its peak resident memory (``ru_maxrss``, minus the
memory held before the first step) is its own; the child allocates large blocks
through ``mmap`` (``MALLOC_MMAP_THRESHOLD_``) so that freed memory leaves the
process and the peak RSS is the peak of live memory, not of allocator caching. The naive implementation is skipped
above ``--naive-max`` nodes per cloud (its triplet tensor alone is
``B * L^3 * F * 4`` bytes; the estimate is printed). Ends with one JSON line.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time


def _child(impl: str, n: int, hidden: int, batch: int, steps: int, reps: int, threads: int,
           mem_gib: float = 0.0) -> dict:
    import torch

    from bench.methods.naricp.processors import TripletMPNN
    from bench.perf.naive_processor import NaiveDenseTripletMPNN

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    if mem_gib:
        cap = int(mem_gib * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    core = TripletMPNN(hidden)
    proc = NaiveDenseTripletMPNN(core) if impl == "naive" else core
    opt = torch.optim.Adam(core.parameters(), 1e-3)
    B, N, M, H = batch, n, n, hidden
    nodes = torch.randn(B, N + M, H)
    edges = torch.randn(B, N, M, H)
    graph = torch.randn(B, H)
    sm = torch.ones(B, N, dtype=torch.bool)
    tm = torch.ones(B, M, dtype=torch.bool)
    base_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss

    def step() -> None:
        h = torch.zeros(B, N + M, H)
        loss = 0.0
        for _ in range(steps):
            if impl == "factorised_ckpt":
                from torch.utils.checkpoint import checkpoint

                h, tri = checkpoint(proc, nodes, edges, graph, h, sm, tm, use_reentrant=False)
            else:
                h, tri = proc(nodes, edges, graph, h, sm, tm)
            loss = loss + h.square().mean() + tri.square().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        step()
        times.append(time.perf_counter() - t0)
    peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {"impl": impl, "nodes": f"2x{n}", "n": n, "step_s": min(times), "step_s_all": times,
            "peak_mib": (peak_kib - base_kib) / 1024.0}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", nargs="+", type=int, default=[32, 64, 128])
    ap.add_argument("--hidden", type=int, default=128)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--steps", type=int, default=15)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--naive-max", type=int, default=64)
    ap.add_argument("--child-mem-gib", type=float, default=12.0,
                    help="address-space cap of each child: a run that needs more fails cleanly (reported) "
                         "instead of waking the OOM killer on a shared machine")
    ap.add_argument("--child", nargs=2, metavar=("IMPL", "N"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        try:
            res = _child(a.child[0], int(a.child[1]), a.hidden, a.batch, a.steps, a.reps, a.threads, a.child_mem_gib)
        except (MemoryError, RuntimeError) as e:  # the address-space cap
            res = {"impl": a.child[0], "nodes": f"2x{a.child[1]}", "n": int(a.child[1]),
                   "error": f"{type(e).__name__}: {str(e)[:160]}", "over_mem_gib": a.child_mem_gib}
        print(json.dumps(res))
        return
    rows = []
    for n in a.sizes:
        for impl in ("factorised", "factorised_ckpt", "naive"):
            if impl == "naive" and n > a.naive_max:
                L = 2 * n
                est = a.batch * L**3 * 8 * 4 / 2**30
                row = {"impl": impl, "nodes": f"2x{n}", "n": n, "skipped": True,
                       "triplet_tensor_gib_per_step": est}
                print(f"naive 2x{n}: skipped (one triplet tensor is {est:.1f} GiB, x{a.steps} steps kept for backward)",
                      flush=True)
                rows.append(row)
                continue
            cmd = [sys.executable, "-m", "bench.perf.processor", "--child", impl, str(n), "--hidden", str(a.hidden),
                   "--batch", str(a.batch), "--steps", str(a.steps), "--reps", str(a.reps), "--threads", str(a.threads),
                   "--child-mem-gib", str(a.child_mem_gib)]
            # large blocks through mmap, returned to the OS when freed: peak RSS ~ peak live memory
            env = {**os.environ, "MALLOC_MMAP_THRESHOLD_": "65536"}
            out = subprocess.run(cmd, capture_output=True, text=True, env=env)
            if out.returncode != 0:
                row = {"impl": impl, "nodes": f"2x{n}", "n": n, "error": out.stderr.strip().splitlines()[-1:]}
            else:
                row = json.loads(out.stdout.strip().splitlines()[-1])
            rows.append(row)
            print(f"{impl:>10} 2x{n:<4} step {row.get('step_s', float('nan')):8.3f} s   peak {row.get('peak_mib', float('nan')):9.1f} MiB",
                  flush=True)
    fig = {"hidden": a.hidden, "batch": a.batch, "processor_steps": a.steps, "threads": a.threads, "rows": rows}
    by = {(r["impl"], r["n"]): r for r in rows}
    import math

    for n in a.sizes:
        d = by.get(("naive", n))
        for impl in ("factorised", "factorised_ckpt"):
            f = by.get((impl, n))
            if f and d and "step_s" in f and "step_s" in d:
                fig[f"{impl}_speedup_2x{n}"] = d["step_s"] / f["step_s"]
                fig[f"{impl}_memory_ratio_2x{n}"] = d["peak_mib"] / max(f["peak_mib"], 1e-9)
    for impl in ("factorised", "factorised_ckpt", "naive"):
        fs = [by[(impl, n)] for n in a.sizes if "peak_mib" in by.get((impl, n), {})]
        for r in fs:
            fig[f"{impl}_peak_mib_2x{r['n']}"] = r["peak_mib"]
            fig[f"{impl}_step_s_2x{r['n']}"] = r["step_s"]
        if len(fs) >= 2:  # growth exponent of peak memory in N (2 = quadratic, 3 = cubic)
            lo, hi = fs[-2], fs[-1]
            fig[f"{impl}_memory_exponent"] = (math.log(max(hi["peak_mib"], 1e-9) / max(lo["peak_mib"], 1e-9))
                                              / math.log(hi["n"] / lo["n"]))
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
