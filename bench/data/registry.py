"""Dataset registry: name -> ``"module:function"``, imported only when used.

A builder is ``build(cfg: dict, seed: int, cache_dir: Path, progress: bool = True)
-> dict[str, Splits]``: one entry per dataset *variant* (e.g. one per distance
band, ``"kitti_objects@11.3"``); a plain dataset returns ``{name: splits}``. Its
config is ``bench/conf/data/<name>.yaml``.
"""
from __future__ import annotations

from typing import Callable

from ..registry import Registry

BUILTIN: dict[str, str] = {
    "synthetic": "bench.data.synthetic:build",
    "kitti_objects": "bench.data.kitti_objects:build",
    "street_sim": "bench.data.street_sim:build",
}


DATASETS = Registry("dataset", BUILTIN)


def resolve(name: str) -> Callable:
    return DATASETS.resolve(name)


def list_datasets() -> list[str]:
    return DATASETS.names()
