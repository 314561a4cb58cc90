"""A method as configured: its registered class (:mod:`bench.registry`) built from its config file
(:mod:`bench.config`). Kept apart from both so that neither imports the other's caller: the config
reads the registry (a plugin's config file sits beside its class), the registry knows no configs."""
from __future__ import annotations

from typing import Any

from .api import Method
from .config import method_config
from .registry import build


def create(name: str, preset: str = "quick", **overrides: Any) -> Method:
    """Method ``name`` as configured: its config file (``bench/conf/method/<name>.yaml``
    at ``preset``) with ``overrides`` on top. Its ``name`` is the registered name, so
    one class may serve several names (the NAR-*ICP variants are one class and nine files)."""
    return build(name, method_config(name, preset, overrides))
