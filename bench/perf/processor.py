"""Processor speed and memory on both graphs: the factorised Triplet-MPNN against the
naive dense CLRS implementation of the same computation (``(B, L, L, L, F)`` triplets
over all ``L = N + M`` nodes), side by side in one run.

    python -m bench.perf.processor [--sizes 32 64 128] [--hidden 128] [--batch 8] [--steps 15]
                                   [--naive-steps K] [--impls ...]

Implementations (``--impls``; default all): on the bipartite graph ``factorised``,
``factorised_ckpt`` (each processor step recomputed in backward,
``torch.utils.checkpoint``) and ``naive``; on the full graph (CLRS's: every node
receives from every node, triplets over all nodes) ``full``, ``full_ckpt``,
``full_all`` (edge outputs for every pair, ``edge_out="all"``: the max-plus product;
the model's decoders read only the source->target block) and ``naive_full``.

One *training step* = ``--steps`` recurrent processor steps on random embeddings,
a loss on the node and edge outputs, backward, Adam. Every (implementation, size)
runs in a fresh subprocess so its peak resident memory (``ru_maxrss``, minus the
memory held before the first step) is its own; the child allocates large blocks
through ``mmap`` (``MALLOC_MMAP_THRESHOLD_``) so that freed memory leaves the
process and the peak RSS is the peak of live memory, not of allocator caching. The naive implementations are skipped
above ``--naive-max`` nodes per cloud (the triplet tensor alone is
``B * L^3 * F * 4`` bytes; the estimate is printed). With ``--naive-steps K`` (K <
``--steps``; the naive version keeps ``B L^3 F`` floats per step for backward), every
implementation also runs K steps at the sizes the naive one runs, and the speed-ups
compare those like-for-like rows.

In the same run, ``--roofline`` (default ``quick paper``; none: off) measures one whole NAR-*ICP step
(encoders, processor, decoders) of ``--roofline-method`` at each preset's sizes: its FLOPs counted from
the shapes of its matrix products, the CPU's matmul throughput at those shapes and the fraction of it the
step reaches, for training and inference, the step before issue 28's fast paths beside the model's
(:mod:`bench.perf.roofline`); ``--roofline-malloc-kept`` then measures every roofline row again with
glibc's malloc keeping freed memory. ``--impls`` with no name runs the roofline alone. Ends with one JSON line.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time

#: impl -> (graph, naive, checkpoint, edge_out)
IMPLS = {
    "factorised": ("bipartite", False, False, "cross"),
    "factorised_ckpt": ("bipartite", False, True, "cross"),
    "naive": ("bipartite", True, False, "cross"),
    "full": ("full", False, False, "cross"),
    "full_ckpt": ("full", False, True, "cross"),
    "full_all": ("full", False, False, "all"),
    "naive_full": ("full", True, False, "cross"),
}
#: the naive reference of each implementation
REFERENCE = {k: ("naive" if v[0] == "bipartite" else "naive_full") for k, v in IMPLS.items() if not v[1]}


def _child(impl: str, n: int, hidden: int, batch: int, steps: int, reps: int, threads: int,
           mem_gib: float = 0.0) -> dict:
    import torch

    from bench.methods.naricp.processors import TripletMPNN
    from bench.perf.naive_processor import NaiveDenseTripletMPNN

    graph, naive, ckpt, edge_out = IMPLS[impl]
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    if mem_gib:
        cap = int(mem_gib * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    core = TripletMPNN(hidden, graph=graph)
    proc = NaiveDenseTripletMPNN(core) if naive else core
    opt = torch.optim.Adam(core.parameters(), 1e-3)
    B, N, M, H = batch, n, n, hidden
    nodes = torch.randn(B, N + M, H)
    edges = torch.randn(B, N, M, H)
    graph_fts = torch.randn(B, H)
    sm = torch.ones(B, N, dtype=torch.bool)
    tm = torch.ones(B, M, dtype=torch.bool)
    base_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss

    def call(h):
        return proc(nodes, edges, graph_fts, h, sm, tm, None, edge_out)

    def step() -> None:
        h = torch.zeros(B, N + M, H)
        loss = 0.0
        for _ in range(steps):
            if ckpt:
                from torch.utils.checkpoint import checkpoint

                h, tri = checkpoint(call, h, use_reentrant=False)
            else:
                h, tri = call(h)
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
    return {"impl": impl, "graph": graph, "nodes": f"2x{n}", "n": n, "processor_steps": steps,
            "step_s": min(times), "step_s_all": times, "peak_mib": (peak_kib - base_kib) / 1024.0}


def _run(a, impl: str, n: int, steps: int) -> dict:
    cmd = [sys.executable, "-m", "bench.perf.processor", "--child", impl, str(n), "--hidden", str(a.hidden),
           "--batch", str(a.batch), "--steps", str(steps), "--reps", str(a.reps), "--threads", str(a.threads),
           "--child-mem-gib", str(a.child_mem_gib)]
    # large blocks through mmap, returned to the OS when freed: peak RSS ~ peak live memory
    env = {**os.environ, "MALLOC_MMAP_THRESHOLD_": "65536"}
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if out.returncode != 0:
        row = {"impl": impl, "nodes": f"2x{n}", "n": n, "processor_steps": steps,
               "error": out.stderr.strip().splitlines()[-1:]}
    else:
        row = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"{impl:>16} 2x{n:<4} {steps:>3} steps   step {row.get('step_s', float('nan')):8.3f} s   "
          f"peak {row.get('peak_mib', float('nan')):9.1f} MiB" + (f"   {row['error']}" if "error" in row else ""),
          flush=True)
    return row


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", nargs="+", type=int, default=[32, 64, 128])
    ap.add_argument("--hidden", type=int, default=128)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--steps", type=int, default=15)
    ap.add_argument("--naive-steps", type=int, default=None,
                    help="processor steps of the like-for-like rows at the sizes the naive versions run "
                         "(default: --steps)")
    ap.add_argument("--impls", nargs="*", default=list(IMPLS), choices=list(IMPLS))
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--naive-max", type=int, default=64)
    ap.add_argument("--child-mem-gib", type=float, default=12.0,
                    help="address-space cap of each child: a run that needs more fails cleanly (reported) "
                         "instead of waking the OOM killer on a shared machine")
    ap.add_argument("--roofline", nargs="*", default=["quick", "paper"], choices=["quick", "paper"])
    ap.add_argument("--roofline-method", default="naricp_p2pv2_plus")
    ap.add_argument("--roofline-reps", type=int, default=3)
    ap.add_argument("--roofline-threads", type=int, default=1)
    ap.add_argument("--roofline-malloc-kept", action="store_true",
                    help="then every roofline row again with glibc's malloc keeping freed memory (no page faults "
                         "on reuse): what the allocator, not the step, leaves")
    ap.add_argument("--child", nargs=2, metavar=("IMPL", "N"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        try:
            res = _child(a.child[0], int(a.child[1]), a.hidden, a.batch, a.steps, a.reps, a.threads, a.child_mem_gib)
        except (MemoryError, RuntimeError) as e:  # the address-space cap
            res = {"impl": a.child[0], "nodes": f"2x{a.child[1]}", "n": int(a.child[1]), "processor_steps": a.steps,
                   "error": f"{type(e).__name__}: {str(e)[:160]}", "over_mem_gib": a.child_mem_gib}
        print(json.dumps(res))
        return
    cmp_steps = a.naive_steps or a.steps
    rows = []
    for n in a.sizes:
        plan = []  # (impl, steps)
        for impl in a.impls:
            if IMPLS[impl][1]:
                if n > a.naive_max:
                    L = 2 * n
                    est = a.batch * L**3 * 8 * 4 / 2**30
                    rows.append({"impl": impl, "nodes": f"2x{n}", "n": n, "skipped": True,
                                 "triplet_tensor_gib_per_step": est})
                    print(f"{impl:>16} 2x{n}: skipped (one triplet tensor is {est:.1f} GiB, "
                          f"x{a.steps} steps kept for backward)", flush=True)
                else:
                    plan.append((impl, cmp_steps))
            else:
                plan.append((impl, a.steps))
                if cmp_steps != a.steps and n <= a.naive_max:
                    plan.append((impl, cmp_steps))
        rows += [_run(a, impl, n, s) for impl, s in plan]
    fig = {"hidden": a.hidden, "batch": a.batch, "processor_steps": a.steps, "naive_processor_steps": cmp_steps,
           "threads": a.threads, "child_mem_gib": a.child_mem_gib, "rows": rows}
    by = {(r["impl"], r["n"], r.get("processor_steps")): r for r in rows}
    ok = lambda r: r is not None and "step_s" in r  # noqa: E731
    for n in a.sizes:
        for impl, ref in REFERENCE.items():  # like for like: the naive rows' step count
            f, d = by.get((impl, n, cmp_steps)), by.get((ref, n, cmp_steps))
            if ok(f) and ok(d):
                fig[f"{impl}_speedup_2x{n}"] = d["step_s"] / f["step_s"]
                fig[f"{impl}_memory_ratio_2x{n}"] = d["peak_mib"] / max(f["peak_mib"], 1e-9)
        f, b = by.get(("full", n, a.steps)), by.get(("factorised", n, a.steps))
        if ok(f) and ok(b):
            fig[f"full_over_bipartite_step_time_2x{n}"] = f["step_s"] / b["step_s"]
            fig[f"full_over_bipartite_peak_2x{n}"] = f["peak_mib"] / max(b["peak_mib"], 1e-9)
    for impl in a.impls:
        steps = cmp_steps if IMPLS[impl][1] else a.steps
        fs = [by[(impl, n, steps)] for n in a.sizes if ok(by.get((impl, n, steps)))]
        for r in fs:
            fig[f"{impl}_peak_mib_2x{r['n']}"] = r["peak_mib"]
            fig[f"{impl}_step_s_2x{r['n']}"] = r["step_s"]
        if len(fs) >= 2:  # growth exponent of peak memory in N (2 = quadratic, 3 = cubic)
            lo, hi = fs[-2], fs[-1]
            fig[f"{impl}_memory_exponent"] = (math.log(max(hi["peak_mib"], 1e-9) / max(lo["peak_mib"], 1e-9))
                                              / math.log(hi["n"] / lo["n"]))
    big = max(a.sizes)
    for impl in a.impls:
        r = by.get((impl, big, a.steps))
        if ok(r):
            fig[f"{impl}_2x{big}_within_8gib"] = r["peak_mib"] <= 8 * 1024
    if a.roofline:
        from bench.perf.roofline import report

        fig.update(report(a.roofline, a.roofline_method, a.batch, a.roofline_reps, a.roofline_threads,
                          a.roofline_malloc_kept))
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
