"""``bench``: run | list | register | report | data | sync.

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

from .api import BenchError

EXIT_USER = 2


def _err(msg: str) -> int:
    print(f"bench: error: {msg}", file=sys.stderr)
    return EXIT_USER


# ----------------------------------------------------------------------------- run


def compose(overrides: Sequence[str]) -> DictConfig:
    """The suite config with hydra ``overrides`` applied (errors as BenchError)."""
    from hydra import compose as h_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from .config import conf_dir

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            return h_compose("config", overrides=list(overrides))
    except Exception as e:  # hydra's override / composition errors
        raise BenchError(f"bad override: {str(e).splitlines()[0]}") from None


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


def cmd_run(args: list[str]) -> int:
    multirun = any(a in ("-m", "--multirun") for a in args)
    overrides = [a for a in args if a not in ("-m", "--multirun")]
    if not multirun:
        from .runner import run

        _print_result(run(compose(overrides)))
        return 0
    # validate first (the first value of every sweep), so a typo never launches jobs
    compose([o for o in _first_of_sweeps(overrides) if not o.lstrip("+~").startswith("hydra")])
    sys.argv = ["bench", "-m", *overrides]
    _hydra_task()
    return 0


# ----------------------------------------------------------------------------- list


def cmd_list(_: argparse.Namespace) -> int:
    from . import registry

    for name in registry.list_methods():
        try:
            cls = registry.resolve(name)
            print(f"{name:24s} {cls.kind:10s} {registry.available()[name]}")
        except Exception as e:  # a broken plugin is listed, not fatal
            print(f"{name:24s} {'broken':10s} {type(e).__name__}: {e}")
    return 0


# ----------------------------------------------------------------------------- register


def cmd_register(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from . import registry
    from .api import PairBatch, Trainable
    from .config import method_config
    from .io import read_cloud

    src = read_cloud(args.source)
    tgt = read_cloud(args.target)
    cls = registry.resolve(args.method)
    cfg = method_config(args.method, args.preset)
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
            cfg, state = dict(state["method_cfg"]), state["state"]
    elif issubclass(cls, Trainable):
        raise BenchError(f"method {args.method!r} is learned: pass --checkpoint model.pt "
                         "(the artifact of its cell in a `bench run`)")
    method = cls(**cfg)
    if state is not None:
        method.load_state_dict(state)
    dtype = torch.float32 if issubclass(cls, Trainable) else torch.float64  # models run in float32
    batch = PairBatch(src=torch.as_tensor(src, dtype=dtype)[None],
                      tgt=torch.as_tensor(tgt, dtype=dtype)[None], ids=(os.path.basename(args.source),))
    t0 = time.perf_counter()
    reg = method.register(batch)
    seconds = time.perf_counter() - t0
    if not bool(reg.ok_mask[0]):
        raise BenchError(f"{args.method} could not register {args.source} to {args.target}")
    T = reg.T_tgt_src[0].double().cpu().numpy()
    if args.json:
        print(json.dumps({"T_tgt_src": T.tolist(), "seconds": seconds, "method": args.method}))
    else:
        print(f"T_tgt_src ({args.method}, {seconds:.3f} s):")
        print(np.array2string(T, precision=6, suppress_small=True))
    return 0


# ----------------------------------------------------------------------------- report


def cmd_report(args: argparse.Namespace) -> int:
    from .report import render
    from .tracking import resolve_uri

    uri = resolve_uri(args.tracking_uri, args.workdir)
    out = args.out or str(Path(args.workdir) / "reports")
    for p in render(uri=uri, suite=args.suite, out_dir=out, experiment=args.experiment):
        print(p)
    return 0


# ----------------------------------------------------------------------------- main


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="bench", description="Benchmark NAR-*ICP against learned and classical registration.")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("run", help="run a suite: bench run [hydra overrides] (e.g. methods=[o3d_gicp] datasets=[synthetic])",
                   add_help=False)
    sub.add_parser("list", help="registered methods, one a line, with their kind")
    r = sub.add_parser("register", help="register SOURCE onto TARGET and print T_tgt_src")
    r.add_argument("source")
    r.add_argument("target")
    r.add_argument("--method", required=True)
    r.add_argument("--checkpoint", help="model.pt of a trained cell (an artifact of `bench run`), loaded with weights_only=True")
    r.add_argument("--preset", default="quick")
    r.add_argument("--json", action="store_true", help='print {"T_tgt_src": 4x4, "seconds": s}')
    rep = sub.add_parser("report", help="render tables and figures from the logged runs")
    rep.add_argument("--suite", default="last", help="suite run id, or 'last' (default)")
    rep.add_argument("--workdir", default=".", help="the suite's workdir (holds mlflow.db); default: here")
    rep.add_argument("--out", default=None, help="output folder (default: <workdir>/reports)")
    rep.add_argument("--tracking-uri", default=None, help="default: $MLFLOW_TRACKING_URI, else <workdir>/mlflow.db")
    rep.add_argument("--experiment", default="bench")
    for module in _HOOKS.values():
        try:
            importlib.import_module(module).add_parser(sub)
        except ModuleNotFoundError as e:
            if e.name != module:
                raise
    return p


#: subcommands that live in other modules: command -> module with add_parser(sub) and run(args) -> int
_HOOKS: dict[str, str] = {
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
