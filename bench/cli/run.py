"""``bench run``: one suite (or experiment=paper's tables) in this process, or a hydra multirun,
checked first so that a typo never launches jobs.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

from ..config import compose
from ..errors import EXIT_USER, BenchError


def _print_result(result: dict) -> None:
    print(json.dumps(result, sort_keys=True, default=float), flush=True)


@hydra.main(config_path=str(Path(__file__).resolve().parent.parent / "conf"), config_name="config", version_base="1.3")
def _hydra_task(cfg: DictConfig) -> None:
    """One job of a multirun sweep (``bench run -m ...``)."""
    from ..runner import run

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
    from ..data import registry as data_registry
    from ..runner.plan import method_spec
    from ..schema import validate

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


def experiments_help() -> str:
    """``bench run --help``'s experiments: the paper's tables (``experiment=paper`` runs them all), each with what it
    is (the first sentence of its file's comment), then the names of the other studies."""
    import textwrap

    from ..config import _yaml, conf_dir, summary

    folder = conf_dir() / "experiment"
    tables = [e if isinstance(e, str) else e["experiment"] for e in _yaml(folder / "paper.yaml").get("tables") or []]
    tables = ["paper", *dict.fromkeys(tables)]
    width = max(len(t) for t in tables) + 4
    lines = []
    for t in tables:
        lines += textwrap.wrap(summary(folder / f"{t}.yaml"), 116, initial_indent=f"  {t:{width - 2}s}",
                               subsequent_indent=" " * width)
    others = sorted(p.stem for p in folder.glob("*.yaml") if p.stem not in tables)
    lines += ["", "  More studies (what each is: the comment at the top of bench/conf/experiment/NAME.yaml):"]
    lines += textwrap.wrap(", ".join(others), 116, initial_indent="    ", subsequent_indent="    ")
    return "\n".join(lines)


def _hydra(argv: list[str]) -> None:
    """Hydra's own entry point on ``argv`` (with the resolver bench's help page uses)."""
    from omegaconf import OmegaConf

    OmegaConf.register_new_resolver("bench_experiments", experiments_help, replace=True)
    sys.argv = ["bench", *argv]
    _hydra_task()


def cmd_run(args: list[str]) -> int:
    if any(a.split("=", 1)[0] in HYDRA_FLAGS for a in args):  # hydra's own flags, through hydra's own entry point
        _hydra(args)
        return 0
    multirun = any(a in ("-m", "--multirun") for a in args)
    overrides = [a for a in args if a not in ("-m", "--multirun")]
    if not multirun:
        from ..runner import run

        cfg = compose(overrides)
        if cfg.get("tables"):
            from ..runner.tables import run_tables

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
    _hydra(["-m", *overrides, f"+sweep_id={sweep}"])
    return 0
