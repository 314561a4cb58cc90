"""The parser and ``main``: a subcommand to its handler (``_HOOKS``: the subcommands that live in
other modules); a user's mistake is one line and exit code 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path
from typing import Sequence

from ..api import BenchError
from .listing import cmd_list
from .register import cmd_register
from .report import cmd_report
from .run import EXIT_USER, cmd_run


def _err(msg: str) -> int:
    print(f"bench: error: {msg}", file=sys.stderr)
    return EXIT_USER


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="bench", description="Benchmark NAR-*ICP against learned and classical registration.")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("run", help="run a suite: bench run [hydra overrides] (e.g. methods=[o3d_gicp] datasets=[synthetic])",
                   add_help=False)
    lst = sub.add_parser("list", help="registered methods: name, kind, a one-line description, how each prepares clouds")
    lst.add_argument("--json", action="store_true", help="one JSON list of {name, kind, prepares, description, target}")
    r = sub.add_parser("register", help="register SOURCE onto TARGET and print T_tgt_src")
    r.add_argument("source")
    r.add_argument("target")
    r.add_argument("--method", required=True)
    r.add_argument("--checkpoint", help="model.pt of a trained cell (an artifact of `bench run`), loaded with weights_only=True")
    r.add_argument("--preset", default="quick", choices=sorted(p.stem for p in (Path(__file__).resolve().parent.parent / "conf" / "preset").glob("*.yaml")),
                   help="which presets: entry of the method's config to apply (default: quick)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="a method setting on top of its config (repeatable), e.g. --set max_iterations=50")
    r.add_argument("--init", metavar="T.txt", help="initial guess: a 4x4 T_tgt_src text file (np.loadtxt)")
    r.add_argument("--json", action="store_true", help='print {"T_tgt_src": 4x4, "seconds": s}')
    rep = sub.add_parser("report", help="render tables and figures from the logged runs")
    rep.add_argument("--suite", "--runs", dest="suite", default=None, metavar="IDS",
                     help="suite run id, 'last' (default), or sweep:<id> (the suites of one bench run -m), several joined by "
                          "commas; several seeds of one cell are averaged")
    rep.add_argument("--experiment", default=None, metavar="NAME",
                     help="the suites that ran experiment=NAME (bench/conf/experiment/NAME.yaml): the latest finished "
                          "one of each config and seed")
    rep.add_argument("--workdir", default=".", help="the suite's workdir (holds mlflow.db); default: here")
    rep.add_argument("--out", default=None, help="output folder (default: <workdir>/reports); index.html is the page")
    rep.add_argument("--tracking-uri", default=None, help="default: $MLFLOW_TRACKING_URI, else <workdir>/mlflow.db")
    rep.add_argument("--index", default=None, metavar="DIR",
                     help="rebuild the index section of DIR/README.md from the report.json of every report under DIR "
                          "(what, preset, commit), then stop")
    rep.add_argument("--mlflow-experiment", default="bench", help="the MLflow experiment holding the suites (default: bench)")
    for module in _HOOKS.values():
        try:
            importlib.import_module(module).add_parser(sub)
        except ModuleNotFoundError as e:
            if e.name != module:
                raise
    return p


#: subcommands that live in other modules: command -> module with add_parser(sub) and run(args) -> int
_HOOKS: dict[str, str] = {
    "calibrate": "bench.calibrate",
    "contrastive": "bench.report.contrastive",
    "data": "bench.data.cli",
    "sync": "bench.sync",
}


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] == "run":
            return cmd_run(argv[1:])
        args = build_parser().parse_args(argv)
        handler = {"list": cmd_list, "register": cmd_register, "report": cmd_report}.get(args.command)
        if handler is None:
            return int(importlib.import_module(_HOOKS[args.command]).run(args))
        return handler(args)
    except BenchError as e:
        return _err(str(e))
    except FileNotFoundError as e:
        return _err(f"{e.filename or e}: no such file")
    except KeyboardInterrupt:
        return 130
