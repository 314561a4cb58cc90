"""Trained models shared across suites: a model trained once serves every suite (every table of
``experiment=paper``) that would train the same thing again.

A model's identity is everything its training saw: the registered method and its complete config,
the train and validation splits (their data hashes), the cell's seed, the device and the code (the
git commit). A suite run from a working tree with uncommitted changes shares nothing (its code is
not a commit). Models live under ``<workdir>/.bench/models/<key>/model.pt`` (atomic
:mod:`bench.checkpoint` files, read with ``weights_only=True``), with the run that trained each;
a file lock per key makes a second process that wants the same model wait for the first, then
load it, instead of training it twice.
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Any, Iterator, Mapping

from ..cache import config_hash
from ..checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from ..data import PairSet

#: bump when what a stored model means changes
FORMAT = 2  # 2: a split's digest names its split and band
#: the ``share_models`` settings
SHARE = ("auto", "always", "never")


def data_digest(ps: PairSet) -> str:
    """One split's identity: its dataset build's hash with the split and band it is (a build's ``hash`` is the
    same for every split and band of it: street_sim's three bands share one)."""
    meta = ps.meta
    digest = str(meta.get("hash") or meta.get("config_hash") or "")
    if not digest:
        return config_hash({k: v for k, v in meta.items() if k != "cache_path"})
    return config_hash({"build": digest, "split": meta.get("split"), "band": meta.get("band")})


def training_config(method: Any, cfg: Mapping[str, Any]) -> dict[str, Any]:
    """``cfg`` less the ``inference_keys`` of ``method`` (an instance or its class) (keys that change only how a trained model is used, e.g.
    NAR-*ICP's ``readout``): variants that differ only in those share one trained model."""
    skip = set(getattr(method, "inference_keys", ()) or ())
    return {k: v for k, v in dict(cfg).items() if k not in skip}


def model_key(base: str, cfg: Mapping[str, Any], train: PairSet, val: PairSet, seed: int, device: str,
              tags: Mapping[str, str], share: str = "auto") -> str | None:
    """The shared model's key, or None where models are not shared: ``share`` ``never``, or
    ``auto`` without a commit or in a dirty tree (``always`` shares within the same commit, dirty or not)."""
    if share not in SHARE:
        raise ValueError(f"share_models={share!r}: use one of {', '.join(SHARE)}")
    commit = tags.get("bench.git_commit", "")
    if share == "never" or (share == "auto" and (not commit or tags.get("bench.git_dirty", "true") != "false")):
        return None
    return config_hash({"format": FORMAT, "method": base, "cfg": dict(cfg), "train": data_digest(train),
                        "train_pairs": len(train), "val": data_digest(val), "val_pairs": len(val), "seed": int(seed),
                        "device": str(device), "commit": commit}, length=24)


def model_path(workdir: Path, key: str) -> Path:
    return Path(workdir) / ".bench" / "models" / key / "model.pt"


def locked(workdir: Path, key: str) -> contextlib.AbstractContextManager[None]:
    """Hold the key's file lock (waits while another process trains that model)."""
    return file_lock(Path(workdir) / ".bench" / "models" / f"{key}.lock")


@contextlib.contextmanager
def file_lock(path: Path) -> Iterator[None]:
    """Hold an exclusive lock on file ``path`` (created with its folder), waiting while another process holds it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as f:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no cross-process wait, the atomic files stay safe
            yield
            return
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def load_shared(workdir: Path, key: str) -> dict[str, Any] | None:
    """The stored model of ``key`` (``{"state", "summary", "fit_s", "run_id", "suite_id"}``), or None."""
    path = model_path(workdir, key)
    if not path.exists():
        return None
    try:
        return load_checkpoint(path, key=key)
    except CheckpointError as e:  # a broken file is rebuilt, never trusted
        from .log import log

        log(f"shared model {path} not usable ({e}); training again")
        with contextlib.suppress(OSError):
            os.remove(path)
        return None


def store_shared(workdir: Path, key: str, state: Mapping[str, Any]) -> Path:
    return save_checkpoint(model_path(workdir, key), state, key=key)
