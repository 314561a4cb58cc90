"""Training checkpoints: written atomically, read without running any code.

A checkpoint is a :mod:`bench.cache` file (tensors and plain containers, with the
hash of the config that made it). :func:`load_checkpoint` reads it with
``torch.load(weights_only=True)``, so a file whose unpickling would call a function
(``os.system``, ``eval``, any class's ``__reduce__``) is refused before anything runs,
with a :class:`CheckpointError` naming the file.
"""
from __future__ import annotations

import os
import pickle
import warnings
from pathlib import Path
from typing import Any, Mapping

from . import cache
from .api import BenchError


class CheckpointError(BenchError):
    """A checkpoint that cannot be loaded (missing, truncated, unsafe, another config's)."""


def save_checkpoint(path: str | os.PathLike, state: Mapping[str, Any], key: str) -> Path:
    """Write ``state`` (model / optimiser state dicts, step, RNG tensors: anything
    ``torch.load(weights_only=True)`` can read back) atomically to ``path``, tagged with
    ``key`` (the config hash). A kill mid-write leaves the previous checkpoint."""
    if not isinstance(state, Mapping):
        raise TypeError(f"save_checkpoint: state must be a dict, got {type(state).__name__}")
    return cache.save(path, dict(state), key)


def load_checkpoint(path: str | os.PathLike, key: str | None = None) -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Raises :class:`CheckpointError` naming ``path`` when the file is missing,
    truncated or corrupt, was made for another ``key``, or holds pickled code
    (refused by ``weights_only=True``; nothing in it is executed)."""
    import torch

    path = Path(path)
    try:
        with warnings.catch_warnings():  # "pickle protocol N" notes on crafted files
            warnings.simplefilter("ignore", UserWarning)
            blob = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise CheckpointError(f"checkpoint {path} does not exist") from None
    except pickle.UnpicklingError as e:
        msg = str(e)
        if "weights_only" in msg or "Unsupported global" in msg or "Unsupported operand" in msg:
            raise CheckpointError(
                f"checkpoint {path} holds pickled code or objects that are not tensors and plain data; "
                f"refused without running it ({_reason(msg)})"
            ) from None
        raise CheckpointError(f"checkpoint {path} is corrupt ({_first_line(msg)})") from None
    except Exception as e:  # truncated zip, random bytes
        raise CheckpointError(
            f"checkpoint {path} is truncated or corrupt ({type(e).__name__}: {_first_line(str(e))})"
        ) from None
    if not isinstance(blob, dict) or blob.get("format") != cache.FORMAT or not isinstance(blob.get("payload"), dict):
        raise CheckpointError(f"checkpoint {path} is not a bench checkpoint (no bench header)")
    if key is not None and blob.get("key") != key:
        raise CheckpointError(
            f"checkpoint {path} was made by another config (key {blob.get('key')!r}, wanted {key!r})"
        )
    return blob["payload"]


def _reason(msg: str) -> str:
    """The line of torch's weights_only message that names what was refused."""
    for line in msg.splitlines():
        if "GLOBAL" in line or "Unsupported" in line:
            return line.strip()[:200]
    return "torch.load(weights_only=True) refused it"


def _first_line(msg: str, limit: int = 200) -> str:
    for line in msg.splitlines():
        line = line.strip()
        if line:
            return line[:limit]
    return ""
