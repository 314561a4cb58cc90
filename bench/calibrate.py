"""``bench calibrate``: the teachers' regime against the paper's Table I teacher rows (issue 12,
``reports/calibration.md``), a door in front of the one runner and the report.

It runs ``experiment=calibration`` (one suite per candidate, :mod:`bench.runner.tables`) at seeds 0 .. N-1, only the
tables of the datasets asked for, then renders its page (:mod:`bench.report.calibration`) from every calibration suite
in the store. The same by hand::

    bench run experiment=calibration seed=0 kitti_root=PATH     # and seed=1, seed=2
    bench report --experiment calibration --out reports/calibration

A finished suite is kept on a second call (same config, seed and clean commit), so a killed call continues.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from .errors import BenchError

DATASETS = ("kitti", "street_sim", "synthetic")
#: the SemanticKITTI copy beside the repository (../shared/data/semantickitti), when there is one
DEFAULT_KITTI = Path(__file__).resolve().parents[2] / "shared" / "data" / "semantickitti"


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("calibrate", help="the teachers against the paper's Table I rows: experiment=calibration "
                                                "at each seed, then its report")
    p.add_argument("--only", choices=DATASETS, action="append", help="only these datasets' candidates (repeatable)")
    p.add_argument("--seeds", type=int, default=3, help="run seeds 0 .. N-1 (default 3); the report pools every seed found")
    p.add_argument("--kitti-root", default=str(DEFAULT_KITTI) if DEFAULT_KITTI.exists() else None,
                   help="SemanticKITTI root (the folder holding sequences/); default ../shared/data/semantickitti")
    p.add_argument("--workdir", default=".", help="where the store (mlflow.db) and caches live; default: here")
    p.add_argument("--out", default=None, help="the report's folder (default: <workdir>/reports/calibration)")
    p.add_argument("overrides", nargs="*", help="hydra overrides for every suite, e.g. "
                                                "'++data_overrides.street_sim.sizes={train: 1, val: 1, test: 16}'")
    p.set_defaults(func=run)
    return p


def tables_of(dataset: str, entry) -> bool:
    """Whether a ``tables:`` entry of experiment=calibration (``calibration_<dataset>[_knobs]``) is ``dataset``'s."""
    name = entry if isinstance(entry, str) else entry["experiment"]
    return name.removeprefix("calibration_").removesuffix("_knobs") == dataset


def run(args: argparse.Namespace) -> int:
    from .config import compose
    from .report.calibration import NAME, render
    from .runner.tables import run_tables
    from .schema import validate
    from .tracking import resolve_uri

    only = set(args.only or DATASETS)
    if "kitti" in only and not args.kitti_root:
        raise BenchError("bench calibrate: the real scans need --kitti-root PATH (a SemanticKITTI copy); "
                         "or leave them out: --only street_sim --only synthetic")
    if args.seeds < 1:
        raise BenchError(f"bench calibrate --seeds {args.seeds}: at least 1")
    base = [f"experiment={NAME}", f"workdir={args.workdir}", *args.overrides]
    if "kitti" in only:
        base.append(f"kitti_root={args.kitti_root}")
    failed = 0
    for seed in range(args.seeds):
        over = [*base, f"seed={seed}"]
        cfg = validate(compose(over))
        cfg["tables"] = [t for t in cfg["tables"] if any(tables_of(d, t) for d in only)]
        failed += sum(t["status"] == "error" for t in run_tables(cfg, over)["tables"])
    for p in render(resolve_uri(cfg.get("tracking_uri"), args.workdir),
                    args.out or Path(args.workdir) / "reports" / "calibration", cfg.get("experiment_name", "bench"), NAME):
        print(p)
    return 1 if failed else 0
