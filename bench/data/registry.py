"""Dataset registry: name -> ``"module:function"``, imported only when used.

A builder is ``build(cfg: dict, seed: int, cache_dir: Path, progress: bool = True)
-> dict[str, Splits]``: one entry per dataset *variant* (e.g. one per distance
band, ``"kitti_objects@11.3"``); a plain dataset returns ``{name: splits}``. Its
config is ``bench/conf/data/<name>.yaml``.
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Callable

from ..api import BenchError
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


def build(name: str, cfg: dict[str, Any], seed: int, cache_dir: Path, progress: bool = True,
          keep_empty: bool = False, report: Callable[[str], None] | None = None) -> dict[str, Splits]:
    """Dataset ``name``'s variants: its builder on ``cfg`` less the options every dataset
    has (:mod:`bench.data.options`), which are applied to what it built.

    A variant with no pair in any split (a band a small test set lacks: ``kitti_objects``
    with ``split: all``) is left out, each one said through ``report`` (default: a line on
    stderr) with the reason from its meta; ``keep_empty`` keeps them (``bench data stats``
    shows them as rows). Where every variant is empty it is an error naming them."""
    from .options import apply_options, split_options

    rest, opts = split_options(dict(cfg))
    built = resolve(name)(rest, seed, cache_dir, progress=progress)
    out = {v: apply_options(sp, opts, seed) for v, sp in built.items()}
    if keep_empty:
        return out
    empty = {v: why_empty(sp) for v, sp in out.items() if is_empty(sp)}
    if empty and len(empty) == len(out):
        raise BenchError(f"data {name}: no variant has a pair: " + "; ".join(f"{v}: {w}" for v, w in empty.items()))
    for v, why in empty.items():
        (report or _stderr)(f"data {v}: {why}; left out, the other variants go on")
    return {v: sp for v, sp in out.items() if v not in empty}


def is_empty(splits: Splits) -> bool:
    """No pair in any split."""
    return all(len(ps) == 0 for _, ps in splits.items())


def why_empty(splits: Splits) -> str:
    return str(splits.test.meta.get("empty") or "no pairs")


def _stderr(msg: str) -> None:
    print(f"bench: {msg}", file=sys.stderr, flush=True)
