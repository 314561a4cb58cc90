"""``bench``: run | list | register | report | calibrate | data | sync.

A user's mistake (bad file, unknown method, bad config key) prints one clear line
and exits with code 2; nothing is left half-written in the tracking store.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import time
from pathlib import Path
from typing import Sequence

import hydra
from omegaconf import DictConfig

from . import registry
from .api import BenchError, PairBatch, Trainable
from .config import compose, conf_dir, method_config
from .factory import create

EXIT_USER = 2


def _err(msg: str) -> int:
    print(f"bench: error: {msg}", file=sys.stderr)
    return EXIT_USER


# ----------------------------------------------------------------------------- run


def _print_result(result: dict) -> None:
    print(json.dumps(result, sort_keys=True, default=float), flush=True)


@hydra.main(config_path=str(Path(__file__).resolve().parent / "conf"), config_name="config", version_base="1.3")
def _hydra_task(cfg: DictConfig) -> None:
    """One job of a multirun sweep (``bench run -m ...``)."""
    from .runner import run

    try:
        _print_result(run(cfg))
    except BenchError as e:
        print(f"bench: error: {e}", file=sys.stderr)
        raise SystemExit(EXIT_USER) from None


def _first_of_sweeps(overrides: list[str]) -> list[str]:
    """The overrides with every sweep (``seed=1,2,3``) replaced by its first value."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except Exception as e:  # noqa: BLE001 - hydra's grammar errors
        raise BenchError(f"bad override: {str(e).splitlines()[0]}") from None
    out = []
    for text, o in zip(overrides, parsed):
        if o.is_sweep_override():
            first = next(iter(o.sweep_string_iterator()))
            text = f"{o.get_key_element()}={first}"
        out.append(text)
    return out


#: hydra's own flags: ``bench run --help``, ``--cfg job`` etc. mean what they mean for any hydra app
HYDRA_FLAGS = ("--help", "-h", "--hydra-help", "--cfg", "-c", "--info", "-i", "--resolve", "--package", "-p",
               "--version", "--shell-completion", "-sc", "--config-path", "-cp", "--config-name", "-cn",
               "--config-dir", "-cd", "--experimental-rerun")


def check_suite(cfg) -> dict:
    """Everything about a suite config that can be checked without building data or
    touching a store: types (:mod:`bench.schema`), method and dataset names, method configs."""
    from .data import registry as data_registry
    from .runner.plan import method_spec
    from .schema import validate

    out = validate(cfg)
    for name in out["methods"]:
        method_spec(name, out["preset"]["name"], out.get("method_variants"), (out.get("method_overrides") or {}).get(name))
    for name in out["datasets"]:
        data_registry.resolve(name)
    return out


def _exit_code(result: dict) -> int:
    """0 when every cell finished; 1 when every cell failed (the suite produced nothing)."""
    cells = [row for per in result["results"].values() for row in per.values()]
    return 1 if cells and all("error" in row for row in cells) else 0


def cmd_run(args: list[str]) -> int:
    if any(a.split("=", 1)[0] in HYDRA_FLAGS for a in args):  # hydra's own flags, through hydra's own entry point
        sys.argv = ["bench", *args]
        _hydra_task()
        return 0
    multirun = any(a in ("-m", "--multirun") for a in args)
    overrides = [a for a in args if a not in ("-m", "--multirun")]
    if not multirun:
        from .runner import run

        cfg = compose(overrides)
        if cfg.get("tables"):
            from .runner.tables import run_tables

            result = run_tables(cfg, overrides)
            _print_result(result)
            return 1 if all(t["status"] == "error" for t in result["tables"]) else 0
        result = run(cfg)
        _print_result(result)
        return _exit_code(result)
    if any(o.split("=", 1)[0].lstrip("+") == "tables" for o in overrides):
        raise BenchError("bench run -m with tables=: a tables run (experiment=paper) sweeps its own tables; "
                         "run it without -m")
    # validate first (the first value of every sweep), so a typo never launches jobs
    check_suite(compose([o for o in _first_of_sweeps(overrides) if not o.lstrip("+~").startswith("hydra")]))
    import uuid

    sweep = uuid.uuid4().hex[:12]
    print(f"bench: sweep {sweep}: every suite of this multirun is tagged bench.sweep={sweep}", file=sys.stderr)
    sys.argv = ["bench", "-m", *overrides, f"+sweep_id={sweep}"]
    _hydra_task()
    return 0


# ----------------------------------------------------------------------------- list


def describe(name: str, cls: type) -> str:
    """A method's one-line description: the first comment line of its config file, else the
    first line of its own class docstring, else of its module's docstring."""
    import inspect
    import sys as _sys

    path = conf_dir() / "method" / f"{name}.yaml"
    if path.exists():
        first = path.read_text().splitlines()[:1]
        if first and first[0].startswith("#"):
            return first[0].lstrip("# ").strip()
    for doc in (cls.__dict__.get("__doc__"), getattr(_sys.modules.get(cls.__module__), "__doc__", None)):
        doc = inspect.cleandoc(doc or "")
        if doc:
            return " ".join(doc.split("\n\n")[0].split())[:160]
    return ""


def cmd_list(args: argparse.Namespace) -> int:
    rows = []
    for name in registry.list_methods():
        try:
            cls = registry.resolve(name)
            try:  # as configured (a peer's preparation depends on its settings); no model is built
                prepares = create(name).prepares
            except Exception:  # noqa: BLE001 - listing never fails on one method's config
                prepares = cls.prepares
            why = getattr(cls, "unavailable", lambda: "")()  # an optional extra that is not installed
            desc = describe(name, cls) + (f" ({why})" if why else "")
            rows.append({"name": name, "kind": cls.kind, "prepares": prepares, "description": desc,
                         "target": registry.available()[name]})
        except Exception as e:  # a broken plugin is listed, not fatal
            rows.append({"name": name, "kind": "broken", "prepares": "", "description": f"{type(e).__name__}: {e}",
                         "target": registry.available()[name]})
    if getattr(args, "json", False):
        print(json.dumps(rows))
        return 0
    for r in rows:
        print(f"{r['name']:20s} {r['kind']:9s} {r['description']}")
        if r["prepares"]:
            print(f"{'':20s} {'':9s} prepares: {r['prepares']}")
    return 0


# ----------------------------------------------------------------------------- register


def cmd_register(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from .io import read_cloud

    src = read_cloud(args.source)
    tgt = read_cloud(args.target)
    cls = registry.resolve(args.method)
    T_init = read_init(args.init) if args.init else None
    cfg = method_config(args.method, args.preset, parse_settings(args.set or []))
    state = None
    if args.checkpoint:
        if not issubclass(cls, Trainable):
            raise BenchError(f"--checkpoint: method {args.method!r} is not trainable")
        from .checkpoint import load_checkpoint

        state = load_checkpoint(args.checkpoint)
        if "state" in state and "method_cfg" in state:  # model.pt of a `bench run` cell: self-describing
            if state.get("bench_method") != args.method:
                raise BenchError(f"--checkpoint {args.checkpoint} holds a {state.get('bench_method')!r} model, "
                                 f"not {args.method!r}")
            cfg, state = {**dict(state["method_cfg"]), **parse_settings(args.set or [])}, state["state"]
    elif issubclass(cls, Trainable):
        raise BenchError(f"method {args.method!r} is learned: pass --checkpoint model.pt "
                         "(the artifact of its cell in a `bench run`)")
    method = registry.build(args.method, cfg)
    if state is not None:
        method.load_state_dict(state)
    if T_init is not None:  # start from the guess: register the moved source, then compose
        src = src @ T_init[:3, :3].T + T_init[:3, 3]
    dtype = torch.float32 if issubclass(cls, Trainable) else torch.float64  # models run in float32
    batch = PairBatch(src=torch.as_tensor(src, dtype=dtype)[None],
                      tgt=torch.as_tensor(tgt, dtype=dtype)[None], ids=(os.path.basename(args.source),))
    print(f"bench: registering {len(src):,} onto {len(tgt):,} points with {args.method} "
          f"(prepares: {method.prepares})...", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    reg = method.register(batch)
    seconds = time.perf_counter() - t0
    if not bool(reg.ok_mask[0]):
        raise BenchError(f"{args.method} could not register {args.source} to {args.target}")
    T = reg.T_tgt_src[0].double().cpu().numpy()
    if T_init is not None:
        T = T @ T_init
    if args.json:
        print(json.dumps({"T_tgt_src": T.tolist(), "seconds": seconds, "method": args.method}))
    else:
        print(f"T_tgt_src ({args.method}, {seconds:.3f} s):")
        print(np.array2string(T, precision=6, suppress_small=True))
    return 0


def parse_settings(items: Sequence[str]) -> dict:
    """``--set key=value`` pairs, values read as YAML (``k_normals=10``, ``max_correspondence_distance=null``)."""
    import yaml

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise BenchError(f"--set {item!r}: expected key=value")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError as e:
            raise BenchError(f"--set {item!r}: the value is not YAML ({str(e).splitlines()[0]})") from None
    return out


def read_init(path: str):
    """``--init T.txt``: a 4x4 (or 3x4) rigid transform mapping the source into the target."""
    import numpy as np

    try:
        T = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except OSError:
        raise BenchError(f"--init {path}: no such file") from None
    except ValueError as e:
        raise BenchError(f"--init {path}: not a matrix of numbers ({e})") from None
    if T.shape == (3, 4):
        T = np.vstack([T, [0, 0, 0, 1]])
    if T.shape != (4, 4):
        raise BenchError(f"--init {path}: expected a 4x4 (or 3x4) transform, got shape {T.shape}")
    R = T[:3, :3]
    if not np.isfinite(T).all() or np.abs(R @ R.T - np.eye(3)).max() > 1e-3 or abs(np.linalg.det(R) - 1) > 1e-3 \
            or np.abs(T[3] - [0, 0, 0, 1]).max() > 1e-9:
        raise BenchError(f"--init {path}: not a rigid transform (its 3x3 block must be a rotation, last row 0 0 0 1)")
    U, _, Vt = np.linalg.svd(R)  # written-out rotations are orthonormal only to their printed digits
    T = T.copy()
    T[:3, :3] = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    return T


# ----------------------------------------------------------------------------- report


def cmd_report(args: argparse.Namespace) -> int:
    from .report import render
    from .tracking import resolve_uri

    if args.experiment is not None and args.suite is not None:
        raise BenchError(f"bench report: pass --experiment {args.experiment} or --suite/--runs {args.suite}, not both")
    if args.experiment is not None and not args.experiment.strip():
        raise BenchError("bench report --experiment: expected an experiment name (bench/conf/experiment/<name>.yaml)")
    if args.index is not None:
        from .report.index import update_readme

        print(update_readme(args.index))
        return 0
    uri = resolve_uri(args.tracking_uri, args.workdir)
    out = args.out or str(Path(args.workdir) / "reports")
    for p in render(uri=uri, suite=args.suite or "last", out_dir=out, experiment=args.mlflow_experiment,
                    name=args.experiment):
        print(p)
    return 0


# ----------------------------------------------------------------------------- main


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
    r.add_argument("--preset", default="quick", choices=sorted(p.stem for p in (Path(__file__).resolve().parent / "conf" / "preset").glob("*.yaml")),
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


if __name__ == "__main__":
    raise SystemExit(main())
