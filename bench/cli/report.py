"""``bench report``: tables and figures rendered from the logged runs.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import BenchError


def cmd_report(args: argparse.Namespace) -> int:
    from ..report import render
    from ..tracking import resolve_uri

    if args.experiment is not None and args.suite is not None:
        raise BenchError(f"bench report: pass --experiment {args.experiment} or --suite/--runs {args.suite}, not both")
    if args.experiment is not None and not args.experiment.strip():
        raise BenchError("bench report --experiment: expected an experiment name (bench/conf/experiment/<name>.yaml)")
    if args.index is not None:
        from ..report.index import update_readme

        print(update_readme(args.index))
        return 0
    uri = resolve_uri(args.tracking_uri, args.workdir)
    out = args.out or str(Path(args.workdir) / "reports")
    for p in render(uri=uri, suite=args.suite or "last", out_dir=out, experiment=args.mlflow_experiment,
                    name=args.experiment):
        print(p)
    return 0
