"""The learner probe of issue 25: train one NAR-*ICP model on a small synthetic set and score it
against its teacher and the floors, in one JSON line; or tabulate many such lines.

    python scripts/learner_probe.py '{"seed": 0, "pointer_head": "clrs"}'   # one row (NAR keys override)
    python scripts/learner_probe.py --table rows/*.json                       # mean and spread per setting

Setting (the trial of issue 25): 16 + 16 points of the default synthetic protocol (45 deg, 10 m), 256
training pairs (seed 1000 + seed), 64 test pairs (seed 3000, the same for every row), batch 8, hidden 32
(the quick preset), 200 steps, the model's seed ``seed``. Scored on the test pairs:

* ``acc``: correct final correspondences, each target's most likely source against the teacher's final
  correspondence; ``acc_init`` the same for the initial nearest neighbours (what one ICP step uses);
  ``copy_init``: the fraction of the model's final correspondences equal to the initial ones (1.0: the
  model copies its input);
* ``rteT``/``rreT`` against the teacher's final transform, ``rteGT``/``rreGT`` against the ground truth,
  on the model's own read-out (its configured ``readout`` over the final positions);
* the floors: one ICP step on the initial correspondences, the identity, the teacher itself.

Each row trains for real (about a minute on one thread of this CPU); nothing is cached.
"""
from __future__ import annotations

import json
import os
import statistics
import sys
import tempfile
import time

import torch


def row(args: dict) -> dict:
    from bench.api import FitContext
    from bench.config import method_config
    from bench.data.synthetic import DEFAULTS, make_split
    from bench.factory import create
    from bench.icp import run_icp
    from bench.metrics import rre_deg, rte_m

    args = dict(args)
    n, seed = int(args.pop("n", 16)), int(args.pop("seed", 0))
    name, steps = args.pop("method", "naricp_p2pv1"), int(args.pop("steps", 200))
    cfg = dict(DEFAULTS, num_points=n)
    train, test = make_split(cfg, 256, 1000 + seed, "train"), make_split(cfg, 64, 3000, "test")
    m = create(name, **method_config(name, "quick", {"steps": steps, "val_every": 10**6,
                                                     "checkpoint_every": 10**6, **args}))
    t0 = time.time()
    with tempfile.TemporaryDirectory() as ck:
        m.fit(train, None, FitContext(seed=seed, progress=False, checkpoint_dir=ck))
    seconds = time.time() - t0
    b = test.batch(slice(0, len(test)))
    r = m.register(b)
    tr = run_icp(b.replace(T_gt=None, adj_gt=None), m.teacher_config(False))
    tm = b.masks()[1]
    pred, first = r.adj.argmax(1), tr.corr[:, 0]

    def frac(x):
        return float((x & tm).sum() / tm.sum())

    mean = lambda x: float(x.mean())  # noqa: E731
    out = {"settings": args, "method": name, "n": n, "seed": seed, "steps": steps, "train_s": round(seconds, 1),
           "acc": frac(pred == tr.corr_final), "acc_init": frac(first == tr.corr_final),
           "copy_init": frac(pred == first), "proc_steps": mean(r.steps.float()),
           "teacher_steps": mean(tr.lengths.float() - 1)}
    for key, T, ref in (("", r.T_tgt_src, None), ("one_step_", tr.T_h[:, 1], None),
                        ("identity_", torch.eye(4).expand_as(r.T_tgt_src), None), ("teacher_", tr.T_final, None)):
        for tag, Tref in (("T", tr.T_final), ("GT", b.T_gt)):
            if key == "teacher_" and tag == "T":
                continue
            rte, rre = rte_m(T, Tref), rre_deg(T, Tref)
            out[f"{key}rte{tag}"], out[f"{key}rre{tag}"] = mean(rte), mean(rre)
    return out


COLUMNS = ("acc", "copy_init", "rteT", "rreT", "rteGT", "rreGT", "proc_steps", "train_s")


def table(paths: list[str]) -> str:
    """Markdown: one line per row label (``row``, else the settings), mean (min-max) over its seeds, in the
    order first seen; ``-`` where a row has no such figure."""
    groups: dict[str, list[dict]] = {}
    for p in paths:
        with open(p) as f:
            lines = [ln for ln in f.read().splitlines() if ln.strip()]
        if not lines:
            continue
        d = json.loads(lines[-1])
        key = d.get("row") or json.dumps(d.get("settings", {}), sort_keys=True)
        groups.setdefault(key, []).append(d)
    out = ["| row | settings | seeds | " + " | ".join(COLUMNS) + " |", "|---|---|---|" + "---|" * len(COLUMNS)]
    for key, rows in groups.items():
        cells = []
        for c in COLUMNS:
            v = [r[c] for r in rows if r.get(c) is not None]
            if not v:
                cells.append("-")
                continue
            m = statistics.mean(v)
            cells.append(f"{m:.3f}" if len(v) == 1 else f"{m:.3f} ({min(v):.3f}-{max(v):.3f})")
        seeds = ",".join(str(r["seed"]) for r in sorted(rows, key=lambda r: r["seed"]))
        settings = json.dumps(rows[0].get("settings", {}), sort_keys=True)
        out.append(f"| {key} | `{settings}` | {seeds} | " + " | ".join(cells) + " |")
    return "\n".join(out)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--table":
        print(table(sys.argv[2:]))
    else:
        torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
        print(json.dumps(row(json.loads(sys.argv[1] if len(sys.argv) > 1 else "{}"))))
