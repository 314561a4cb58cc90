"""Dataset registry: name -> ``"module:function"``, imported only when used.

A builder is ``build(cfg: dict, seed: int, cache_dir: Path, progress: bool = True)
-> dict[str, Splits]``: one entry per dataset *variant* (e.g. one per distance
band, ``"kitti_objects@11.3"``); a plain dataset returns ``{name: splits}``. Its
config is ``bench/conf/data/<name>.yaml``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

from ..registry import Registry
from .pairset import Splits

BUILTIN: dict[str, str] = {
    "synthetic": "bench.data.synthetic:build",
    "kitti_objects": "bench.data.kitti_objects:build",
    "street_sim": "bench.data.street_sim:build",
}


DATASETS = Registry("dataset", BUILTIN)


def resolve(name: str) -> Callable:
    return DATASETS.resolve(name)


def build(name: str, cfg: dict[str, Any], seed: int, cache_dir: Path, progress: bool = True) -> dict[str, Splits]:
    """Dataset ``name``'s variants: its builder on ``cfg`` less the options every dataset
    has (:mod:`bench.data.options`), which are applied to what it built."""
    from .options import apply_options, split_options

    rest, opts = split_options(dict(cfg))
    built = resolve(name)(rest, seed, cache_dir, progress=progress)
    return {v: apply_options(sp, opts, seed) for v, sp in built.items()}
