"""The parser and ``main``: a subcommand to its handler (``HANDLERS``; ``_HOOKS``: the subcommands that
live in other modules); a user's mistake is one line and exit code 2.

A handler's module is imported only when its subcommand runs, and a hook's parser only when the hook
runs (``bench --help`` and the other subcommands see its one help line): ``bench list`` and
``bench --help`` import no torch, hydra or mlflow.
"""
from __future__ import annotations

from . import clock  # noqa: F401 - first: the clock of ``bench register``'s wall_seconds where /proc is not there

import argparse  # noqa: E402
import importlib  # noqa: E402
import sys  # noqa: E402
from pathlib import Path
from typing import Sequence

from ..errors import EXIT_USER, BenchError

#: subcommand -> its handler, ``"module:function"`` imported when the subcommand runs
HANDLERS: dict[str, str] = {
    "list": "bench.cli.listing:cmd_list",
    "register": "bench.cli.register:cmd_register",
    "report": "bench.cli.report:cmd_report",
}


def _err(msg: str) -> int:
    print(f"bench: error: {msg}", file=sys.stderr)
    return EXIT_USER


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``bench`` parser; a hook's own arguments are added only where ``command`` is that hook (any other
    command, or none, gets its help line)."""
    p = argparse.ArgumentParser(prog="bench", description="Benchmark NAR-*ICP against learned and classical registration.")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("run", help="run a suite: bench run [hydra overrides] (e.g. methods=[o3d_gicp] datasets=[synthetic])",
                   add_help=False)
    lst = sub.add_parser("list", help="registered methods, one a line: name, kind and what it is")
    lst.add_argument("--json", action="store_true", help="one JSON list of {name, kind, description, target}")
    lst.add_argument("--prepares", action="store_true",
                     help="also how each method prepares clouds (builds every method: a few seconds)")
    r = sub.add_parser("register", help="register SOURCE onto TARGET and print T_tgt_src")
    r.add_argument("source")
    r.add_argument("target")
    r.add_argument("--method", help="a registered method (bench list); with --model: its method, or left out")
    r.add_argument("--checkpoint", help="model.pt of a trained cell (an artifact of `bench run`), loaded with weights_only=True")
    r.add_argument("--model", metavar="METHOD@DATASET",
                   help="a shipped model (weights/manifest.json, e.g. naricp_p2pv2_plus@synthetic), checksum checked")
    r.add_argument("--weights-dir", default=None, help="the shipped weights' folder (default: $BENCH_WEIGHTS, else the "
                   "repository's weights/)")
    r.add_argument("--preset", default="quick", choices=sorted(p.stem for p in (Path(__file__).resolve().parent.parent / "conf" / "preset").glob("*.yaml")),
                   help="which presets: entry of the method's config to apply (default: quick)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="a method setting on top of its config (repeatable), e.g. --set max_iterations=50")
    r.add_argument("--init", metavar="T.txt", help="initial guess: a 4x4 T_tgt_src text file (np.loadtxt)")
    r.add_argument("--json", action="store_true",
                   help='print {"T_tgt_src": 4x4, "seconds": the registration, "startup_seconds": before it, '
                        '"wall_seconds": the whole command, "method": M}')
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
    for hook, (module, line) in _HOOKS.items():
        if hook != command:
            sub.add_parser(hook, help=line, add_help=False)
            continue
        try:
            importlib.import_module(module).add_parser(sub)
        except ModuleNotFoundError as e:
            if e.name != module:
                raise
    return p


#: subcommands that live in other modules: command -> (module with add_parser(sub) and run(args) -> int,
#: the help line ``bench --help`` shows for it)
_HOOKS: dict[str, tuple[str, str]] = {
    "calibrate": ("bench.calibrate", "the teachers against the paper's Table I rows (experiment=calibration), then its report"),
    "contrastive": ("bench.report.contrastive", "the contrastive object encoder's measurements on real objects, as a Markdown page"),
    "data": ("bench.data.cli", "build datasets from raw files (bench data kitti | stats)"),
    "sync": ("bench.sync", "copy runs from the local fallback store to the tracking server once it is back"),
}


def _handler(command: str):
    module, _, attr = HANDLERS[command].partition(":")
    return getattr(importlib.import_module(module), attr)


#: subcommands whose process ends at once when run from the command line (:func:`_exit_now`): they write nothing
#: but what they print, and tearing down torch and Open3D at interpreter exit takes 1-2 s (``bench register``)
EXIT_NOW = frozenset({"register"})


def _exit_now(code: int) -> None:
    """End the process with ``code`` now: output flushed, no interpreter teardown (module finalisers, atexit)."""
    import os

    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def main(argv: Sequence[str] | None = None) -> int:
    from_command_line = argv is None  # the console script or python -m bench.cli: the process is ours to end
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] == "run":
            from .run import cmd_run

            return cmd_run(argv[1:])
        args = build_parser(argv[0] if argv else None).parse_args(argv)
        if args.command in _HOOKS:
            return int(importlib.import_module(_HOOKS[args.command][0]).run(args))
        code = _handler(args.command)(args)
        if from_command_line and args.command in EXIT_NOW:
            _exit_now(int(code or 0))
        return code
    except BenchError as e:
        return _err(str(e))
    except FileNotFoundError as e:
        return _err(f"{e.filename or e}: no such file")
    except KeyboardInterrupt:
        return 130
