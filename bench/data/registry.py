"""Dataset registry: name -> ``"module:function"``, imported only when used.

A builder is ``build(cfg: dict, seed: int, cache_dir: Path, progress: bool = True)
-> dict[str, Splits]``: one entry per dataset *variant* (e.g. one per distance
band, ``"kitti_objects@11.3"``); a plain dataset returns ``{name: splits}``. Its
config is ``bench/conf/data/<name>.yaml``.
"""
from __future__ import annotations

import difflib
import importlib
from typing import Callable

from ..api import BenchError

BUILTIN: dict[str, str] = {
    "synthetic": "bench.data.synthetic:build",
    "kitti_objects": "bench.data.kitti_objects:build",
    "street_sim": "bench.data.street_sim:build",
}


def resolve(name: str) -> Callable:
    if name not in BUILTIN:
        close = difflib.get_close_matches(name, BUILTIN, n=3, cutoff=0.5)
        hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        raise BenchError(f"unknown dataset {name!r}.{hint} Known: {', '.join(sorted(BUILTIN))}")
    module, _, attr = BUILTIN[name].partition(":")
    return getattr(importlib.import_module(module), attr)


def list_datasets() -> list[str]:
    return sorted(BUILTIN)
