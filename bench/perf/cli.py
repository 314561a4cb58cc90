"""``bench register`` as a user runs it: whole commands, ``--method g_icp`` against ``--method o3d_gicp``
(issue 28 item 4, a fast CLI), side by side in one run.

    python -m bench.perf.cli [--data ../shared/data] [--repeats 5] [--methods g_icp,o3d_gicp]

Each repeat runs every method once, in turn (interleaved, so a loaded machine slows them alike), as a fresh
``python -m bench.cli register SOURCE TARGET --method M --json`` process on the raw small_gicp outdoor pair
(about 70k points a cloud). Per method: the first call (cold: the OS file cache and numba's on-disk cache as
they are) apart, then the median over the repeats of the command's wall time measured outside it, and of what
the command reports: ``seconds`` (the registration), ``startup_seconds`` (before it), ``wall_seconds`` (from its
process's start). ``ratio`` is the first method's median command time over the second's (goal: at most 2).
The import time of ``bench.cli`` and of the register path's heavy modules is measured once each in a fresh
process. The last line of output is one JSON object.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path


def _run(method: str, d: Path) -> dict:
    cmd = [sys.executable, "-m", "bench.cli", "register", str(d / "source.ply"), str(d / "target.ply"),
           "--method", method, "--json"]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    outside = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{r.stderr}")
    out = json.loads(r.stdout.strip().splitlines()[-1])
    return {"command_s": outside, "seconds": out["seconds"], "startup_seconds": out["startup_seconds"],
            "wall_seconds": out.get("wall_seconds")}


def _import_seconds(module: str) -> float:
    code = f"import time; t = time.perf_counter(); import {module}; print(time.perf_counter() - t)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    return float(r.stdout.strip()) if r.returncode == 0 else float("nan")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[2].parent / "shared" / "data"))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--methods", default="g_icp,o3d_gicp")
    args = ap.parse_args(argv)
    d = Path(args.data) / "pairs" / "small_gicp_outdoor"
    methods = [m for m in args.methods.split(",") if m]
    cold = {m: _run(m, d) for m in methods}
    runs: dict[str, list[dict]] = {m: [] for m in methods}
    for _ in range(args.repeats):
        for m in methods:
            runs[m].append(_run(m, d))
    res: dict = {"pair": "small_gicp_outdoor", "repeats": args.repeats, "cpus": os.cpu_count(),
                 "load_1min": os.getloadavg()[0], "methods": {}}
    print(f"bench register on small_gicp_outdoor: cold first call, then the median of {args.repeats} (seconds)")
    print(f"{'method':<12}{'cold':>8}{'command':>9}{'wall':>8}{'startup':>9}{'register':>10}")
    for m in methods:
        med = {k: statistics.median(r[k] for r in runs[m]) for k in ("command_s", "seconds", "startup_seconds")}
        walls = [r["wall_seconds"] for r in runs[m] if r["wall_seconds"] is not None]
        med["wall_seconds"] = statistics.median(walls) if walls else None
        med["beyond_registration_s"] = med["command_s"] - med["seconds"]
        res["methods"][m] = {"cold": cold[m], "median": med, "command_s_all": [r["command_s"] for r in runs[m]]}
        print(f"{m:<12}{cold[m]['command_s']:>8.2f}{med['command_s']:>9.2f}"
              f"{(med['wall_seconds'] or float('nan')):>8.2f}{med['startup_seconds']:>9.2f}{med['seconds']:>10.3f}")
    if len(methods) >= 2:
        a, b = (res["methods"][m]["median"]["command_s"] for m in methods[:2])
        res["ratio"] = a / b
        print(f"{methods[0]} / {methods[1]} (median command): {a / b:.2f}x (goal: at most 2)")
    res["import_s"] = {mod: _import_seconds(mod) for mod in ("bench.cli", "bench.cli.register", "numpy", "open3d",
                                                             "torch", "numba", "omegaconf")}
    print("import (s, fresh process each): " + ", ".join(f"{k} {v:.2f}" for k, v in res["import_s"].items()))
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
