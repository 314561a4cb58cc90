"""Planning: everything that can be a user's mistake (unknown method or dataset, bad
config key, missing data) is checked, and every dataset built, before the tracking
store is touched."""
from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .. import registry
from ..api import BenchError, Method, Trainable
from ..config import data_config, method_config
from ..data import Splits
from ..data import registry as data_registry
from ..schema import validate
from .models import training_config


@dataclass(frozen=True)
class MethodSpec:
    """A method of the suite: its name in the suite, class and complete config. ``base`` is the
    registered method it builds (the name itself, or a ``method_variants`` entry's ``base``)."""

    name: str
    cls: type[Method]
    cfg: dict[str, Any]
    base: str = ""
    #: the dataset this method trains on when it is not the suite's (a variant's ``train_data``)
    train_data: str | None = None
    #: the suite method whose trained model this one uses (a variant's ``model_of``): same base and config but
    #: for the base's ``inference_keys``; its cells take that method's seeds, so the shared model is the same
    model_of: str | None = None

    def __post_init__(self) -> None:
        if not self.base:
            object.__setattr__(self, "base", self.name)


def method_spec(name: str, preset: str, variants: Mapping[str, Any] | None,
                overrides: Mapping[str, Any] | None) -> MethodSpec:
    """The suite's method ``name``: a registered method with its config file at ``preset``, or a
    variant (``method_variants[name] = {base: <registered>, <key>: value, ...}``: the base's config
    with those keys changed); ``method_overrides[name]`` goes on top of either."""
    variants = variants or {}
    if name in variants:
        entry = dict(variants[name] or {})
        base = entry.pop("base", None)
        train_data = entry.pop("train_data", None)
        model_of = entry.pop("model_of", None)
        if not isinstance(base, str) or not base:
            raise BenchError(f"method_variants.{name}: needs `base: <registered method>` (bench list), got {base!r}")
        if name in registry.available():
            raise BenchError(f"method_variants.{name}: {name!r} is already a registered method; give the variant "
                             "another name")
        if base in variants:
            raise BenchError(f"method_variants.{name}: base {base!r} is itself a variant; name a registered method")
        cls = registry.resolve(base)
        mcfg = method_config(base, preset, {**entry, **dict(overrides or {})})
        check_method_config(base, cls, mcfg, f"method_variants.{name}")
        if train_data is not None and (not isinstance(train_data, str) or not issubclass(cls, Trainable)):
            raise BenchError(f"method_variants.{name}.train_data: a dataset name, for a method that trains "
                             f"({base} {'trains' if issubclass(cls, Trainable) else 'does not train'}), got {train_data!r}")
        if model_of is not None and not isinstance(model_of, str):
            raise BenchError(f"method_variants.{name}.model_of: the name of a method of the suite, got {model_of!r}")
        return MethodSpec(name, cls, mcfg, base, train_data, model_of)
    cls = registry.resolve(name)
    mcfg = method_config(name, preset, overrides)
    check_method_config(name, cls, mcfg)
    return MethodSpec(name, cls, mcfg)


@dataclass
class Plan:
    """Everything checked and built before the store is touched. ``train_variants``: the
    variants of ``train_data`` when learned methods train on another dataset than they
    are tested on (None: each variant trains on its own train split)."""

    methods: list[MethodSpec]
    variants: dict[str, Splits]
    data_cfgs: dict[str, dict[str, Any]]
    train_variants: dict[str, Splits] | None = None
    #: per dataset named by a method variant's ``train_data``: its variants
    train_sets: dict[str, dict[str, Splits]] = field(default_factory=dict)

    def training_for(self, vname: str, spec: MethodSpec | None = None) -> tuple[str, Splits]:
        """The variant a learned method trains on before it is tested on ``vname``: the test
        variant itself, or the ``train_data`` variant of the same band (``@11.3``), else its first.
        ``train_data`` is the method's own (a variant's) where it has one, else the suite's."""
        pool = self.train_sets[spec.train_data] if spec is not None and spec.train_data else self.train_variants
        if pool is None:
            return vname, self.variants[vname]
        band = vname.partition("@")[2]
        for name, splits in pool.items():
            if band and name.partition("@")[2] == band:
                return name, splits
        name = next(iter(pool))
        return name, pool[name]


def as_dict(cfg: Any) -> dict[str, Any]:
    try:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    except ImportError:  # pragma: no cover
        pass
    return dict(cfg)


def check_method_config(name: str, cls: type, kwargs: Mapping[str, Any], where: str | None = None) -> None:
    """The config must bind to the constructor and construct (no model is built yet)."""
    where = where or f"bench/conf/method/{name}.yaml"
    params = inspect.signature(cls).parameters
    unknown = sorted(set(kwargs) - set(params))
    if unknown and not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        raise BenchError(f"method {name!r}: bad config in {where} or overrides: unknown key(s) {', '.join(unknown)}; "
                         f"known: {', '.join(params)}")
    try:
        registry.build(name, kwargs)
    except (TypeError, BenchError) as e:
        reason = e.reason if isinstance(e, registry.MethodConfigError) else str(e)  # said once, with where it came from
        raise BenchError(f"method {name!r}: bad config in {where} or overrides: {reason}") from None


def check_model_of(methods: list[MethodSpec]) -> None:
    """A variant's ``model_of`` names a learned method of the suite that trains the same thing: the same base, the
    same training data and the same config up to the base's ``inference_keys``."""
    by_name = {m.name: m for m in methods}
    for m in methods:
        if m.model_of is None:
            continue
        where = f"method_variants.{m.name}.model_of"
        other = by_name.get(m.model_of)
        if other is None or other.model_of is not None:
            raise BenchError(f"{where}: {m.model_of!r} is not a method of this suite that trains its own model "
                             f"(methods: {', '.join(by_name)})")
        skip = set(getattr(m.cls, "inference_keys", ()) or ())
        if not skip or not issubclass(m.cls, Trainable):
            raise BenchError(f"{where}: {m.base} has no inference-only keys; its variants train their own models")
        a, b = training_config(m.cls, m.cfg), training_config(other.cls, other.cfg)
        diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        if other.base != m.base or diff or other.train_data != m.train_data:
            raise BenchError(f"{where}: {m.name} would not use {other.name}'s trained model: "
                             + (f"base {m.base} vs {other.base}" if other.base != m.base else
                                f"keys {', '.join(diff)} differ" if diff else "train_data differs")
                             + f" (only {', '.join(sorted(skip))} may)")


def plan(cfg: Mapping[str, Any]) -> Plan:
    cfg = validate(cfg)  # typed, name lists normalised (a bare name is one name)
    preset = cfg["preset"]["name"]
    method_over = cfg.get("method_overrides") or {}
    data_over = cfg.get("data_overrides") or {}
    names = list(cfg["methods"])
    if not names:
        raise BenchError("methods=[] is empty: name at least one method (bench list)")
    methods = [method_spec(name, preset, cfg.get("method_variants"), method_over.get(name)) for name in names]
    check_model_of(methods)
    for t in {getattr(m.cls, "teacher", None) for m in methods} - {None}:
        registry.resolve(t)
    datasets = list(cfg["datasets"])
    if not datasets:
        raise BenchError("datasets=[] is empty: name at least one dataset")
    cache_dir = Path(cfg["workdir"]) / ".bench" / "cache"
    variants: dict[str, Splits] = {}
    data_cfgs: dict[str, dict[str, Any]] = {}

    def build(dname: str) -> dict[str, tuple[Splits, dict[str, Any]]]:
        data_registry.resolve(dname)
        dcfg = data_config(dname, preset, data_over.get(dname))
        if cfg.get("kitti_root") and dname.startswith("kitti"):
            dcfg["root"] = cfg["kitti_root"]
        built = data_registry.build(dname, dcfg, int(cfg["seed"]), cache_dir, progress=bool(cfg.get("progress", True)))
        return {v: (sp, dcfg) for v, sp in built.items()}

    for dname in datasets:
        for vname, (splits, dcfg) in build(dname).items():
            variants[vname] = splits
            data_cfgs[vname] = dcfg
    train_variants = None
    if cfg.get("train_data"):
        train_variants = {v: sp for v, (sp, _) in build(str(cfg["train_data"])).items()}
    train_sets = {}
    for d in dict.fromkeys(m.train_data for m in methods if m.train_data):
        train_sets[d] = {v: sp for v, (sp, _) in build(d).items()}
    the_plan = Plan(methods, variants, data_cfgs, train_variants, train_sets)
    for vname in variants:
        for m in methods:
            if not issubclass(m.cls, Trainable):
                continue
            tname, tsplits = the_plan.training_for(vname, m)
            if len(tsplits.train) == 0:
                raise BenchError(f"dataset {tname} has no training pairs (split: all?), and {m.name} must train: pass "
                                 "train_data=<dataset> (or a variant's train_data) to train on another dataset and "
                                 "test on this one")
    return the_plan
