"""Crash-safe, self-checking cache files.

Every cache file (datasets, trajectories, checkpoints, per-pair tables) is written
to a temporary file in the same folder, flushed, and renamed into place, so a kill
leaves either the old file or the new one, never half of one. Each carries the hash
of the config that made it; :func:`load` refuses a file that is truncated, corrupt
or made by another config, naming the path, and callers rebuild.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable

import torch

from .api import BenchError

FORMAT = 1


class CacheError(BenchError):
    """A cache file that cannot be used (truncated, corrupt, stale)."""


def config_hash(cfg: Any, length: int = 16) -> str:
    """Stable short hash of a JSON-able config (keys sorted)."""
    blob = json.dumps(cfg, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:length]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temp file beside it (no half-written file is ever
    seen there), with the mode a plain ``open`` would give (mkstemp's own is 0600)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    _sweep_stale_temps(path)
    return path


#: a temp file this old beside its target was left by a killed writer (SIGKILL, power cut)
STALE_TEMP_S = 3600.0


def _sweep_stale_temps(path: Path) -> None:
    """Remove temp files of ``path`` left by writers killed mid-write (an exception
    cleans up after itself; a SIGKILL cannot). Young ones may be a concurrent writer's."""
    import glob
    import time

    now = time.time()
    for old in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
        try:
            if now - old.stat().st_mtime > STALE_TEMP_S:
                old.unlink()
        except OSError:
            pass


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def save(path: str | os.PathLike, payload: Any, key: str) -> Path:
    """Write ``payload`` (tensors and plain containers) with its ``key`` (a config
    hash) atomically to ``path``."""
    import io

    buf = io.BytesIO()
    torch.save({"format": FORMAT, "key": key, "payload": payload}, buf)
    return atomic_write_bytes(path, buf.getvalue())


def load(path: str | os.PathLike, key: str | None = None) -> Any:
    """Read a file written by :func:`save`; raise :class:`CacheError` naming the
    path if it is unreadable, not ours, or was made for another ``key``."""
    path = Path(path)
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as e:  # truncated zip, random bytes, pickled code (refused)
        raise CacheError(f"cache file {path} is unreadable ({type(e).__name__}: {str(e)[:200]})") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT or "payload" not in blob:
        raise CacheError(f"cache file {path} is not a bench cache file")
    if key is not None and blob.get("key") != key:
        raise CacheError(f"cache file {path} was made by another config (key {blob.get('key')!r}, wanted {key!r})")
    return blob["payload"]


def cached(path: str | os.PathLike, key: str, build: Callable[[], Any],
           warn: Callable[[str], None] | None = None) -> Any:
    """Load ``path`` if it holds ``key``; otherwise (missing, truncated, stale) build,
    save atomically and return. A bad file is reported through ``warn``."""
    path = Path(path)
    if path.exists():
        try:
            return load(path, key)
        except CacheError as e:
            (warn or _warn)(f"{e}; rebuilding it")
    payload = build()
    save(path, payload, key)
    return payload


def _warn(msg: str) -> None:
    import sys

    print(f"bench: warning: {msg}", file=sys.stderr)
