"""The suite config's typed schema: every top-level key of ``bench/conf/config.yaml`` with
its type, checked before anything runs. A wrong value is one line naming the key, what
it should be and what it got (``bench run`` exits with code 2), never a traceback."""
from __future__ import annotations

import difflib
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, Mapping, Optional, Union, get_args, get_origin, get_type_hints

from .errors import BenchError


class RunId(str):
    """A run's or group's id: hydra reads an all-digit one (``+group_id=341939088172``) as an integer,
    so an integer is taken as its digits."""


@dataclass
class PresetSchema:
    name: str = "quick"
    eval_batch_size: int = 64


@dataclass
class SuiteSchema:
    methods: list[str] = field(default_factory=list)
    datasets: list[str] = field(default_factory=list)
    #: learned methods train on this dataset (its train/val splits) and are tested on ``datasets``
    train_data: Optional[str] = None
    #: another name for ``datasets`` (the datasets the table reports), beside ``train_data``
    test_data: Optional[list[str]] = None
    seed: int = 0
    #: what the suite is (an experiment's name): the first part of its MLflow run name
    name: Optional[str] = None
    device: str = "cpu"
    kitti_root: Optional[str] = None
    resume: Optional[str] = None
    rr_protocol: str = "paper"
    experiment_name: str = "bench"
    workdir: str = "."
    tracking_uri: Optional[str] = None
    progress: bool = True
    #: render the suite's report at its end and attach it to the parent run (``report/``)
    attach_report: bool = True
    method_overrides: dict = field(default_factory=dict)
    data_overrides: dict = field(default_factory=dict)
    #: methods that are another method with some settings changed (the ablation rows):
    #: ``{name: {base: <registered method>, <key>: <value>, ...}}``, then ``name`` is usable in ``methods``
    method_variants: dict = field(default_factory=dict)
    #: a list of table experiments run one after another (``experiment=paper``): each entry an experiment
    #: name, or ``{experiment: NAME, preset: quick|paper (only at that preset), overrides: [...], sweep: {key: [values]}}``
    tables: Optional[list] = None
    #: hydra overrides applied to every table of ``tables``, per preset: ``{quick: [...], paper: [...]}``
    table_overrides: dict = field(default_factory=dict)
    #: tables run at once (processes) by ``tables``; each gets cpu_count / jobs torch threads
    jobs: int = 1
    #: reuse a model another suite trained from the same config, data, seed and commit: auto (only from a
    #: clean git tree) | always (also from a dirty one: the commit is then not the whole code) | never
    share_models: str = "auto"
    #: each cell's seed: ``per_cell`` (derived from ``seed``, the method and the dataset) or ``suite`` (every cell
    #: takes ``seed`` itself, so learners compared at one seed see the same batch order: experiment=learner_vs_clrs)
    cell_seeds: str = "per_cell"
    #: train every learned method even where shipped weights match (bench.runner.weights)
    train: bool = False
    #: write every learned model the suite trains into ``weights_dir`` with its manifest entry (experiment=weights)
    ship_weights: bool = False
    #: the shipped weights' folder (null: $BENCH_WEIGHTS, else the repository's weights/)
    weights_dir: Optional[str] = None
    #: the ``tables`` run this suite is part of (tag ``bench.group``), set by the runner
    group_id: Optional[RunId] = None
    preset: PresetSchema = field(default_factory=PresetSchema)
    #: a multirun sweep's id (tag ``bench.sweep``), set by ``bench run -m``
    sweep_id: Optional[RunId] = None


_TYPE_WORDS = {int: "an integer", str: "a string", bool: "true or false", float: "a number", dict: "a mapping"}


def _names(value: Any) -> list[str] | None:
    """A list of names: a bare string is a one-element list (``methods=identity``)."""
    if isinstance(value, str):
        return [v.strip() for v in value.split(",") if v.strip()]
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        return list(value)
    return None


def _check(path: str, tp: Any, value: Any) -> Any:
    origin = get_origin(tp)
    if origin is Union:  # Optional[X]
        inner = [a for a in get_args(tp) if a is not type(None)][0]
        return None if value is None else _check(path, inner, value)
    if tp is list:  # a plain list (tables): its entries are checked where it is used
        if not isinstance(value, (list, tuple)):
            raise BenchError(f"config key {path!r}: expected a list, got {value!r}")
        return list(value)
    if origin is list:
        names = _names(value)
        if names is None:
            raise BenchError(f"config key {path!r}: expected a list of names, got {value!r}")
        return names
    if isinstance(tp, type) and hasattr(tp, "__dataclass_fields__"):
        if not isinstance(value, Mapping):
            raise BenchError(f"config key {path!r}: expected a mapping, got {value!r}")
        return _validate(tp, value, f"{path}.")
    if tp is RunId:
        if isinstance(value, bool) or not isinstance(value, (str, int)):
            raise BenchError(f"config key {path!r}: expected an id (letters and digits), got {value!r}")
        return str(value)
    if tp is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise BenchError(f"config key {path!r}: expected {_TYPE_WORDS[int]}, got {value!r}"
                         + (" (empty)" if value in ("", None) else ""))
    if tp is bool and not isinstance(value, bool):
        raise BenchError(f"config key {path!r}: expected {_TYPE_WORDS[bool]}, got {value!r}")
    if tp is str and not isinstance(value, str):
        raise BenchError(f"config key {path!r}: expected {_TYPE_WORDS[str]}, got {value!r}")
    if tp is dict and not isinstance(value, Mapping):
        raise BenchError(f"config key {path!r}: expected {_TYPE_WORDS[dict]}, got {value!r}")
    return value


def _validate(schema: type, cfg: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    hints = get_type_hints(schema)
    known = {f.name: f for f in fields(schema)}
    out: dict[str, Any] = {}
    for key, value in cfg.items():
        if key not in known:
            if prefix == "" and key == "hydra":
                continue
            close = difflib.get_close_matches(str(key), known, n=1, cutoff=0.6)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise BenchError(f"config key {prefix}{key!r} is not a suite setting.{hint} "
                             f"Known: {', '.join(sorted(known))}")
        out[key] = _check(f"{prefix}{key}", hints[key], value)
    for name, f in known.items():
        if name not in out:
            out[name] = (f.default_factory() if f.default_factory is not MISSING  # type: ignore[misc]
                         else f.default)
            if hasattr(out[name], "__dataclass_fields__"):
                out[name] = {g.name: getattr(out[name], g.name) for g in fields(out[name])}
    return out


def validate(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The suite config, type-checked (names lists normalised), or a :class:`BenchError`
    naming the first wrong key. Also checks ``rr_protocol`` and that ``device`` exists here."""
    from . import metrics as M

    try:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            cfg = OmegaConf.to_container(cfg, resolve=True)  # type: ignore[assignment]
    except ImportError:  # pragma: no cover
        pass
    cfg = dict(cfg)
    if isinstance(cfg.get("resume"), int) and not isinstance(cfg.get("resume"), bool):
        cfg["resume"] = str(cfg["resume"])  # a run id of digits only
    out = _validate(SuiteSchema, cfg)
    if out.get("test_data"):
        out["datasets"] = list(out["test_data"])
    if out["rr_protocol"] not in M.RR_PROTOCOLS:
        raise BenchError(f"config key 'rr_protocol': use one of {sorted(M.RR_PROTOCOLS)}, got {out['rr_protocol']!r}")
    if out["share_models"] not in ("auto", "always", "never"):
        raise BenchError(f"config key 'share_models': use auto, always or never, got {out['share_models']!r}")
    if out["cell_seeds"] not in ("per_cell", "suite"):
        raise BenchError(f"config key 'cell_seeds': use per_cell or suite, got {out['cell_seeds']!r}")
    if out["jobs"] < 1:
        raise BenchError(f"config key 'jobs': at least 1, got {out['jobs']}")
    check_device(out["device"])
    return out


def check_device(device: str) -> None:
    """``device`` must parse and be usable by this torch build, before any cell starts."""
    import torch

    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as e:
        raise BenchError(f"config key 'device': {device!r} is not a torch device ({e})") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        why = ("this torch build has no CUDA (torch " + torch.__version__ + ")" if torch.version.cuda is None
               else "no CUDA GPU is visible")
        raise BenchError(f"device={device}: {why}; run with device=cpu, or install a CUDA torch build "
                         "(TORCH_SPEC, see the README)")
    if dev.type == "mps" and not (getattr(torch.backends, "mps", None) and torch.backends.mps.is_available()):
        raise BenchError(f"device={device}: MPS is not available here; run with device=cpu")
