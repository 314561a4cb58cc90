"""The GPU check (issue 28 item 5): one NAR-*ICP model and DCP at their paper sizes, a short training then the
paper's timing (one pair per call), on the GPU and on the CPU side by side, in one run.

    python -m bench.perf.gpu_check [--devices cuda cpu] [--steps 50] [--pairs 16] [--out reports/gpu]
    scripts/gpu_check.sh                         # the install, then this, on a CUDA machine (under 8 minutes)

For each device and method: the seconds per training step (after the first, which builds and warms up), the
seconds per pair registered one pair per call (warm-up excluded, best of ``--repeats``) and the processor steps
taken. A NAR model this briefly trained has a stop flag that fires at random, so its stop head is set never to fire
(:func:`bench.perf.learned.never_stop`): it runs its full ``max_steps``, the upper end of its cost, as
``bench.perf.learned`` times it. Ratios are CPU over GPU. ``--preset quick`` shrinks both models (the CI test of the
CPU path). Writes ``OUT/gpu_check.json`` and ``OUT/gpu_check.md``; the last line of output is the JSON object.
"""
from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

#: the cells of the check: the paper's fastest learned method on a GPU and its nearest learned rival
METHODS = ("naricp_p2pv2_plus", "dcp")


def _sync(device) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize(device)


def cell(name: str, device: str, preset: str, steps: int, pairs: int, points: int, repeats: int) -> dict:
    """Train ``name`` for ``steps`` steps on ``device`` at ``preset``, then time it one pair per call."""
    import torch

    from bench.api import FitContext
    from bench.data.synthetic import DEFAULTS, make_split
    from bench.factory import create

    from .learned import never_stop

    dev = torch.device(device)
    cfg = dict(DEFAULTS, num_points=points)
    train, test = make_split(cfg, 64, 1, "train"), make_split(cfg, pairs, 0, "test")
    over = {"epochs": None, "val_every": 10**6, "checkpoint_every": 10**6}
    m = create(name, preset, steps=1, **over)
    m.fit(train, None, FitContext(seed=0, device=device, progress=False))  # builds the model, warms the device up
    m = create(name, preset, steps=int(steps), **over)
    _sync(dev)
    t0 = time.perf_counter()
    m.fit(train, None, FitContext(seed=0, device=device, progress=False))
    _sync(dev)
    fit_s = time.perf_counter() - t0
    never_stop(m)
    m.register(test.batch(slice(0, 1)))  # warm-up
    best, r = float("inf"), None
    for _ in range(repeats):
        _sync(dev)
        t0 = time.perf_counter()
        for i in range(len(test)):
            r = m.register(test.batch(slice(i, i + 1)))
        _sync(dev)
        best = min(best, (time.perf_counter() - t0) / len(test))
    steps_taken = None if r is None or r.steps is None else float(r.steps.double().mean())
    return {"fit_s_per_step": fit_s / max(1, int(steps)), "s_per_pair": best, "steps": steps_taken,
            "params": m.num_parameters()}


def markdown(out: dict) -> str:
    devices = out["devices"]
    head = ["method"] + [f"{d}: train s/step" for d in devices] + [f"{d}: s/pair" for d in devices]
    ratio = len(devices) == 2
    if ratio:
        head += [f"{devices[1]} / {devices[0]}: train", f"{devices[1]} / {devices[0]}: pair"]
    lines = [f"# GPU check ({out['preset']} preset, {out['steps']} training steps, {out['points']} points a cloud, "
             f"one pair per call)", "", f"Machine: {out['machine']}.", "", "| " + " | ".join(head) + " |",
             "|" + "---|" * len(head)]
    for name, per in out["methods"].items():
        row = [f"`{name}`"] + [f"{per[d]['fit_s_per_step']:.4f}" for d in devices] + \
              [f"{per[d]['s_per_pair']:.4f}" for d in devices]
        if ratio:
            a, b = per[devices[0]], per[devices[1]]
            row += [f"{b['fit_s_per_step'] / a['fit_s_per_step']:.1f}x", f"{b['s_per_pair'] / a['s_per_pair']:.1f}x"]
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "Written by `python -m bench.perf.gpu_check` (`scripts/gpu_check.sh`); NAR-*ICP runs its full "
              "`max_steps` (its stop head never fires), the upper end of its cost."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--devices", nargs="+", default=["cuda", "cpu"])
    ap.add_argument("--methods", nargs="+", default=list(METHODS))
    ap.add_argument("--preset", default="paper", choices=["paper", "quick"])
    ap.add_argument("--steps", type=int, default=50, help="training steps timed (after one that builds the model)")
    ap.add_argument("--pairs", type=int, default=16)
    ap.add_argument("--points", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default="reports/gpu")
    a = ap.parse_args(argv)
    import torch

    from bench.api import BenchError

    if "cuda" in a.devices and not torch.cuda.is_available():
        raise BenchError("bench.perf.gpu_check --devices cuda: torch sees no CUDA device here (torch "
                         f"{torch.__version__}); install a CUDA build of torch, or pass --devices cpu")
    machine = platform.processor() or platform.machine()
    if torch.cuda.is_available():
        machine = f"{torch.cuda.get_device_name(0)}; CPU {machine}"
    rows: dict[str, dict] = {}
    for name in a.methods:
        for d in a.devices:
            rows.setdefault(name, {})[d] = cell(name, d, a.preset, a.steps, a.pairs, a.points, a.repeats)
            c = rows[name][d]
            print(f"{name:20s} {d:5s} train {c['fit_s_per_step'] * 1e3:9.2f} ms/step  "
                  f"register {c['s_per_pair'] * 1e3:9.2f} ms/pair", flush=True)
    out = {"benchmark": "gpu_check", "devices": list(a.devices), "preset": a.preset, "steps": a.steps,
           "points": a.points, "pairs": a.pairs, "machine": machine, "torch": torch.__version__, "methods": rows}
    folder = Path(a.out)
    folder.mkdir(parents=True, exist_ok=True)
    from bench.cache import atomic_write_text

    atomic_write_text(folder / "gpu_check.json", json.dumps(out, indent=1) + "\n")
    atomic_write_text(folder / "gpu_check.md", markdown(out))
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    from bench.api import BenchError

    try:
        main()
    except BenchError as e:
        raise SystemExit(f"error: {e}")
