"""Options every dataset has, applied after its builder ran (by :func:`bench.data.registry.build`),
so a builder and its cache never see them."""
from __future__ import annotations

from typing import Any

from ..api import BenchError
from .pairset import Splits

#: option -> default
OPTIONS: dict[str, Any] = {
    # permute every target cloud's point order once more (index-leak check; PairSet.shuffle_targets)
    "shuffle_targets": False,
}


def split_options(cfg: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``cfg`` without the shared options, and the options (defaults filled in)."""
    rest = {k: v for k, v in cfg.items() if k not in OPTIONS}
    return rest, {k: cfg.get(k, v) for k, v in OPTIONS.items()}


def builder_cfg(cfg: dict[str, Any], dataset: str) -> dict[str, Any]:
    """What a builder reads: ``cfg`` without the shared options, which only
    :func:`bench.data.registry.build` applies (a builder called directly refuses them)."""
    rest, opts = split_options(cfg)
    on = [k for k, v in opts.items() if v != OPTIONS[k]]
    if on:
        raise BenchError(f"data {dataset}: {', '.join(on)} is applied by bench.data.registry.build, not by the builder")
    return rest


def apply_options(splits: Splits, opts: dict[str, Any], seed: int) -> Splits:
    if opts.get("shuffle_targets"):
        splits = Splits(*(ps.shuffle_targets(int(seed) * 1000 + i) for i, (_, ps) in enumerate(splits.items())))
    return splits
