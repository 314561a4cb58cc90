"""Method registry: name -> ``"module:Class"``, imported only when asked for.

A new method is one package under ``bench/methods/`` plus one line in ``BUILTIN``.
Packages outside bench add methods through the entry-point group ``bench.methods``
(``[project.entry-points."bench.methods"] mymethod = "mypkg.module:MyMethod"``).
"""
from __future__ import annotations

import difflib
import importlib
from functools import lru_cache
from typing import TYPE_CHECKING, Any, Mapping

from .errors import BenchError

if TYPE_CHECKING:
    from importlib import metadata

    from .api import Method

ENTRY_POINT_GROUP = "bench.methods"

#: name -> "module:Class". Keys equal the method's package / config file name.
BUILTIN: dict[str, str] = {
    "identity": "bench.methods.floors.identity:Identity",
    "constant_motion": "bench.methods.floors.constant_motion:ConstantMotion",
    "descriptor_match": "bench.methods.floors.descriptor_match:DescriptorMatch",
    "icp_one_step": "bench.methods.floors.icp_one_step:ICPOneStep",
    "o3d_p2p": "bench.methods.classical.o3d:Open3DPointToPoint",
    "o3d_p2l": "bench.methods.classical.o3d:Open3DPointToPlane",
    "o3d_gicp": "bench.methods.classical.o3d:Open3DGeneralized",
    "kiss_icp": "bench.methods.classical.kiss_icp:KissICP",
    "p2p_icp": "bench.methods.teachers:P2PICP",
    "p2l_icp": "bench.methods.teachers:P2LICP",
    "g_icp": "bench.methods.teachers:GICP",
    # one class, nine variants: each variant is its config file (algorithm, hints, plus, termination)
    "naricp_p2pv1": "bench.methods.naricp:NARICP",
    "naricp_p2pv2": "bench.methods.naricp:NARICP",
    "naricp_p2l": "bench.methods.naricp:NARICP",
    "naricp_gicp": "bench.methods.naricp:NARICP",
    "naricp_p2pv1_plus": "bench.methods.naricp:NARICP",
    "naricp_p2pv2_plus": "bench.methods.naricp:NARICP",
    "naricp_p2l_plus": "bench.methods.naricp:NARICP",
    "naricp_gicp_plus": "bench.methods.naricp:NARICP",
    "nar_clrs": "bench.methods.naricp:NARICP",
    # the same eight on contrastive object embeddings (the paper's integration experiment): one class, eight files
    **{f"naricp_{v}_contrastive": "bench.methods.naricp.contrastive:NARICPContrastive"
       for v in ("p2pv1", "p2pv2", "p2l", "gicp", "p2pv1_plus", "p2pv2_plus", "p2l_plus", "gicp_plus")},
    # CLRS's own learner (dm-clrs's BaselineModel) on the same trajectories: the reference learner (the clrs extra)
    "nar_clrs_reference": "bench.methods.nar_clrs_reference:NARCLRSReference",
    # the learned baselines of the paper's "Learned Baselines" section, adapted to object centroids
    "dcp": "bench.methods.dcp:DCP",
    "difficp": "bench.methods.difficp:DiffICP",
    "dgr": "bench.methods.dgr:DGR",
    "geotransformer_lite": "bench.methods.geotransformer_lite:GeoTransformerLite",
    "predator_lite": "bench.methods.predator_lite:PredatorLite",
}


class UnknownMethodError(BenchError, KeyError):
    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class Registry:
    """Names -> ``"module:attr"`` targets, imported only when one is asked for; an unknown
    name fails with the closest known ones. One class for methods (here) and datasets
    (:mod:`bench.data.registry`).

    Args:
        what: the kind of thing, for messages ("method", "dataset").
        builtin: the built-in table (kept by reference: adding to it registers).
        plugins: returns the table of outside plugins (entry points); built-ins win.
        error: the exception type for an unknown name.
        listing: the word before the list of names in that error.
    """

    def __init__(self, what: str, builtin: dict[str, str], plugins: Any = dict, error: type = BenchError,
                 listing: str = "Known"):
        self.what, self.builtin, self.plugins, self.error, self.listing = what, builtin, plugins, error, listing

    def available(self) -> dict[str, str]:
        """Every registered name -> target, built-ins first, then plugins."""
        out = dict(self.builtin)
        for name, target in self.plugins().items():
            out.setdefault(name, target)
        return out

    def names(self) -> list[str]:
        return sorted(self.available())

    def resolve(self, name: str) -> Any:
        # a built-in name wins over plugins (available()): no need to read every installed entry point for it
        table = self.builtin if name in self.builtin else self.available()
        if name not in table:
            close = difflib.get_close_matches(name, table, n=3, cutoff=0.5)
            hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
            raise self.error(f"unknown {self.what} {name!r}.{hint} {self.listing}: {', '.join(sorted(table))}")
        module, _, attr = table[name].partition(":")
        return getattr(importlib.import_module(module), attr)


METHODS = Registry("method", BUILTIN, lambda: _entry_points(), UnknownMethodError, "Registered")


@lru_cache(maxsize=1)
def _entry_point_objects() -> dict[str, metadata.EntryPoint]:
    from importlib import metadata  # 60 ms: read only where a name is not built in, or for listings

    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def _entry_points() -> dict[str, str]:
    return {name: ep.value for name, ep in _entry_point_objects().items()}


def origin(name: str) -> dict[str, str]:
    """Where a method that is not bench's own comes from (a plugin): ``module`` and ``target`` of its registry
    entry, and the ``distribution`` and ``version`` installed that provides it (its entry point's, else the
    one that installed its top-level package; '' where none is installed). Empty for bench's own methods."""
    table = available()
    if name not in table:
        return {}
    module = table[name].partition(":")[0]
    if module == "bench" or module.startswith("bench."):
        return {}
    dist = getattr(_entry_point_objects().get(name), "dist", None) if name not in BUILTIN else None
    if dist is not None:
        dist_name, version = str(dist.metadata["Name"] or ""), str(dist.version or "")
    else:
        from importlib import metadata

        found = metadata.packages_distributions().get(module.split(".")[0]) or [""]
        dist_name = found[0]
        try:
            version = metadata.version(dist_name) if dist_name else ""
        except metadata.PackageNotFoundError:
            version = ""
    return {"module": module, "target": table[name], "distribution": dist_name, "version": version}


def available() -> dict[str, str]:
    """Every registered name -> target, built-ins first, then plugins."""
    return METHODS.available()


def list_methods() -> list[str]:
    return METHODS.names()


def resolve(name: str) -> type[Method]:
    """The class registered under ``name``; unknown names fail with the closest ones."""
    from .api import Method  # torch: listing and config reading never resolve a class

    cls = METHODS.resolve(name)
    if not (isinstance(cls, type) and issubclass(cls, Method)):
        raise BenchError(f"registry entry {name!r} -> {available()[name]!r} is not a bench.api.Method")
    return cls


class MethodConfigError(BenchError):
    """A config that does not construct method ``name``; ``reason`` says what was wrong (the key and its
    value where they can be told), without the method's name, for callers that add where the config came from."""

    def __init__(self, name: str, reason: str):
        super().__init__(f"method {name!r}: bad config: {reason}")
        self.reason = reason


#: what a constructor's simple annotations accept, and how a message names them
_KINDS = {int: ("an integer", lambda v: isinstance(v, int) and not isinstance(v, bool)),
          float: ("a number", lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)),
          bool: ("true or false", lambda v: isinstance(v, bool)),
          str: ("a string", lambda v: isinstance(v, str))}


def _wrong_keys(cls: type, cfg: Mapping[str, Any]) -> list[str]:
    """``key: expected <kind>, got <value>`` for each key whose value its constructor's annotation (int, float,
    bool, str, optionally None) does not accept; empty where none can be told."""
    import typing

    try:
        hints = typing.get_type_hints(cls.__init__)
    except Exception:  # noqa: BLE001 - annotations that do not evaluate: nothing can be told
        return []
    out = []
    for key, value in cfg.items():
        args = typing.get_args(hints.get(key)) or (hints.get(key),)
        kinds = [a for a in args if a in _KINDS]
        if not kinds or (value is None and type(None) in args) or any(_KINDS[k][1](value) for k in kinds):
            continue
        out.append(f"{key}: expected {' or '.join(_KINDS[k][0] for k in kinds)}"
                   f"{' or null' if type(None) in args else ''}, got {value!r}")
    return out


def build(name: str, cfg: Mapping[str, Any]) -> Method:
    """Method ``name`` from its complete config ``cfg`` (what :func:`bench.config.method_config` gives;
    :func:`bench.factory.create` reads it and calls this). A config that does not construct it raises
    :class:`MethodConfigError` naming the key where its annotation tells which."""
    cls = resolve(name)
    try:
        method = cls(**cfg)
    except (TypeError, ValueError) as e:
        wrong = _wrong_keys(cls, cfg)
        raise MethodConfigError(name, "; ".join(wrong) if wrong else str(e)) from None
    method.name = name
    return method
