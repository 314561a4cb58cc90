"""Config files are data: ``bench/conf/``.

* ``config.yaml``: the suite (``methods``, ``datasets``, ``seed``, ``preset``, ...).
* ``preset/<quick|paper>.yaml``: global sizes (evaluation batch, ...).
* ``method/<name>.yaml``: the keyword arguments of method ``<name>``'s constructor,
  plus an optional ``presets:`` mapping ``{quick: {...}, paper: {...}}`` whose
  entry for the active preset is merged on top. A preset file (``preset/quick.yaml``,
  ``preset/paper.yaml``) is a selector: it names which ``presets:`` entry every
  method and data file applies, and holds the few suite-wide sizes (evaluation batch).
* ``data/<name>.yaml``: the builder config of dataset ``<name>``, same ``presets:``
  rule.
* ``include: <path>`` (relative to ``bench/conf``, e.g. ``base/naricp.yaml``): a file
  that shares most of its keys with others holds only what differs; the included file
  is merged first, ``presets:`` entries included, and the including file's keys win.
* A method registered by another package (entry point ``bench.methods``) needs no
  file here: ``<name>.yaml`` beside the module that defines its class is used, else
  the constructor's defaults.
* ``describe: {label, group, order}`` in a method file says how tables show the method
  (:class:`Description`, :func:`method_description`); it is never a constructor argument.

* ``experiment/<name>.yaml``: one suite (or, with ``tables:``, a list of suites); an experiment says only what
  differs from the experiment it names first in its defaults list (``defaults: [naricp_claim, ...]``).
* ``protocol/<role>/<paper|realistic>.yaml``: the paper regime, written once, placed by an experiment's defaults
  list where it applies: ``teacher`` (a teacher's or a NAR model's cut-off) and ``g_icp`` (that and G-ICP's
  regulariser) on a method, ``- /protocol/teacher@method_overrides.p2p_icp: paper``; ``centroids`` (street_sim,
  kitti_objects) and ``synthetic`` on a dataset, ``- /protocol/centroids@data_overrides.street_sim: paper``.
  ``realistic`` is what the method and data files do without a protocol (tests/test_protocols.py).
* ``bands/<kept>.yaml``: which distance bands a centroid dataset keeps,
  ``- /bands@data_overrides.street_sim.bands: "11.3"`` (a twin swaps it with ``override``).

User overrides on the command line: ``+method_overrides.<name>.<key>=value`` and
``+data_overrides.<name>.<key>=value``, merged last.

The suite itself is composed by hydra (:func:`compose`, what ``bench run`` does with its overrides);
:func:`experiment_tables` answers which table experiments a tables experiment (``experiment=paper``) lists.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping, Sequence

from omegaconf import DictConfig, OmegaConf

from . import registry
from .api import BenchError
from .schema import validate


def conf_dir() -> Path:
    return Path(__file__).resolve().parent / "conf"


def compose(overrides: Sequence[str]) -> DictConfig:
    """The suite config with hydra ``overrides`` applied (errors as BenchError)."""
    from hydra import compose as h_compose  # hydra is heavy: imported when a suite is composed
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            return h_compose("config", overrides=list(overrides))
    except Exception as e:  # hydra's override / composition errors
        raise BenchError(f"bad override: {str(e).splitlines()[0]}") from None


def experiment_tables(name: str) -> list[str]:
    """The table experiments that experiment ``name`` (``bench/conf/experiment/<name>.yaml``) lists under
    ``tables:``, in order, each once; empty when it lists none (an ordinary experiment) or has no file."""
    if not (conf_dir() / "experiment" / f"{name}.yaml").exists():
        return []
    out: list[str] = []
    for entry in validate(compose([f"experiment={name}"])).get("tables") or []:
        t = entry if isinstance(entry, str) else entry.get("experiment")
        if t and t not in out:
            out.append(t)
    return out


def _read(path: Path, seen: tuple[Path, ...] = ()) -> Any:
    """A config file with its ``include:`` chain merged in (included first; a list of files is merged in its
    order, each with its own chain, then the file itself)."""
    if path in seen:
        raise BenchError(f"config {path}: include cycle through {', '.join(str(p) for p in seen)}")
    cfg = OmegaConf.load(path)
    inc = cfg.pop("include", None) if "include" in cfg else None
    if inc is None:
        return cfg
    bases = []
    for one in ([inc] if isinstance(inc, str) else list(inc)):
        base_path = conf_dir() / str(one)
        if not base_path.exists():
            raise BenchError(f"config {path}: include {one!r} not found (looked for {base_path})")
        bases.append(_read(base_path, (*seen, path)))
    return OmegaConf.merge(*bases, cfg)


def _plugin_config(name: str) -> Path | None:
    """``<name>.yaml`` beside the module of an outside method's class (None: built-in or none)."""
    import inspect

    table = registry.available()
    if name not in table or name in registry.BUILTIN:
        return None
    path = Path(inspect.getfile(registry.resolve(name))).with_name(f"{name}.yaml")
    return path if path.exists() else None


def _method_file(name: str) -> Path | None:
    """Method ``name``'s config file: ``bench/conf/method/<name>.yaml``, else a plugin's own file
    (None: a plugin without one, or no such file)."""
    path = conf_dir() / "method" / f"{name}.yaml"
    if not path.exists() and name in registry.available() and name not in registry.BUILTIN:
        return _plugin_config(name)
    return path if path.exists() else None


def _load_group(group: str, name: str, preset: str, overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    path = conf_dir() / group / f"{name}.yaml"
    if group == "method" and not path.exists() and name in registry.available() and name not in registry.BUILTIN:
        found = _plugin_config(name)  # a plugin: its own file, or its constructor's defaults
        if found is None:
            return dict(overrides or {})
        path = found
    if not path.exists():
        known = sorted(p.stem for p in (conf_dir() / group).glob("*.yaml"))
        raise BenchError(f"no config {path} for {group} {name!r}; known: {', '.join(known)}")
    cfg = _read(path)
    if group == "method" and DESCRIBE in cfg:  # how tables show it: not a constructor argument
        cfg.pop(DESCRIBE)
    presets = cfg.pop("presets", None) if "presets" in cfg else None
    if presets is not None and preset in presets:
        cfg = OmegaConf.merge(cfg, presets[preset])
    if overrides:
        cfg = OmegaConf.merge(cfg, OmegaConf.create(dict(overrides)))
    out = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(out, dict)
    return out


def method_config(name: str, preset: str = "quick", overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    return _load_group("method", name, preset, overrides)


def data_config(name: str, preset: str = "quick", overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    return _load_group("data", name, preset, overrides)


#: the key of a method file that says how tables show the method (never a constructor argument)
DESCRIBE = "describe"
#: what a method is to the tables: a floor (the references every method must beat, never marked best), a peer
#: (another implementation of a classical algorithm), a teacher (an algorithm NAR models imitate), a NAR model, a
#: learned baseline, or a reference learner
GROUPS = ("floor", "peer", "teacher", "nar", "learned", "reference")


@dataclass(frozen=True)
class Description:
    """How tables show a method: its ``describe:`` block (``label``: as the paper writes it, empty: its name;
    ``group``: one of :data:`GROUPS`, empty: not said; ``order``: its place in a table, lower first, None:
    after every method that has one)."""

    label: str = ""
    group: str = ""
    order: float | None = None


def method_description(name: str) -> Description:
    """The ``describe:`` block of method ``name``'s config file, its ``include:`` chain merged (an unknown
    name, or a file without the block, describes nothing: ``Description()``)."""
    path = _method_file(name)
    return Description() if path is None else _describe_file(path, path.stat().st_mtime_ns)


@lru_cache(maxsize=None)
def _describe_file(path: Path, stamp: int) -> Description:
    """:func:`method_description` of one file (cached per file and modification time: a table asks
    for every row's method)."""
    block = _read(path).get(DESCRIBE)
    if block is None:
        return Description()
    d = OmegaConf.to_container(block, resolve=True) if OmegaConf.is_config(block) else block
    if not isinstance(d, dict) or set(d) - {"label", "group", "order"}:
        raise BenchError(f"config {path}: {DESCRIBE}: expected a mapping of label, group and order, got {d!r}")
    group = str(d.get("group") or "")
    if group and group not in GROUPS:
        raise BenchError(f"config {path}: {DESCRIBE}.group {group!r}: expected one of {', '.join(GROUPS)}")
    order = d.get("order")
    return Description(str(d.get("label") or ""), group, None if order is None else float(order))


def described(group: str | None = None) -> list[str]:
    """The registered methods (in ``group``: one of :data:`GROUPS`), in their described order (methods
    without an order last, by name)."""
    found = [(n, method_description(n)) for n in registry.list_methods()]
    found = [(n, d) for n, d in found if group is None or d.group == group]
    return [n for n, d in sorted(found, key=lambda nd: (nd[1].order is None, nd[1].order or 0.0, nd[0]))]
