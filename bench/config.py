"""Config files are data: ``bench/conf/``.

* ``config.yaml``: the suite (``methods``, ``datasets``, ``seed``, ``preset``, ...).
* ``preset/<quick|paper>.yaml``: global sizes (evaluation batch, ...).
* ``method/<name>.yaml``: the keyword arguments of method ``<name>``'s constructor,
  plus an optional ``presets:`` mapping ``{quick: {...}, paper: {...}}`` whose
  entry for the active preset is merged on top.
* ``data/<name>.yaml``: the builder config of dataset ``<name>``, same ``presets:``
  rule.

User overrides on the command line: ``+method_overrides.<name>.<key>=value`` and
``+data_overrides.<name>.<key>=value``, merged last.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from omegaconf import OmegaConf

from .api import BenchError


def conf_dir() -> Path:
    return Path(__file__).resolve().parent / "conf"


def _load_group(group: str, name: str, preset: str, overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    path = conf_dir() / group / f"{name}.yaml"
    if not path.exists():
        known = sorted(p.stem for p in (conf_dir() / group).glob("*.yaml"))
        raise BenchError(f"no config {path} for {group} {name!r}; known: {', '.join(known)}")
    cfg = OmegaConf.load(path)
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
