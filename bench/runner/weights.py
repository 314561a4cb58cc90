"""Shipped weights: trained models committed with the project, so that the first ``bench run`` evaluates the
learned methods without training them (issue 30).

A folder (``weights/`` at the repository root; ``weights_dir=`` or ``$BENCH_WEIGHTS`` point elsewhere) holds
one :mod:`bench.checkpoint` file per model (read with ``torch.load(weights_only=True)``) and
``manifest.json``: for each model its name (``<method>@<dataset>``), the method, the preset, the resolved
training config and its hash, the training data (split hashes and sizes), the cell's seed, the commit and
device it was trained on, its training seconds, the file's SHA-256, and the metrics it reached on its test
split.

A cell loads a shipped model only where the whole training identity matches: the same method, the same
config (less the keys that only change inference), the same train and validation data, the same seed and
device. Anything else trains, and the run says which key differed. A file whose checksum is not the
manifest's is refused, naming the file: a model is never loaded silently. ``bench run experiment=weights``
retrains them all and rewrites the manifest (``train=true ship_weights=true``: each model the suite trains is
written into the folder with its entry; with ``train=false`` only those without a matching entry train).
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
from pathlib import Path
from typing import Any, Mapping

from ..cache import atomic_write_bytes, config_hash
from ..checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from ..data import PairSet
from .models import data_digest, file_lock

#: bump when what an entry means changes (an entry of another format is not matched)
FORMAT = 1
MANIFEST = "manifest.json"

#: the test metrics a shipped model's manifest entry records (tests/test_shipped_weights.py scores them again)
SHIPPED_METRICS = ("gt/rte_m", "gt/rre_deg", "gt/rr", "gt/corr_acc", "teacher/rte_m", "teacher/rre_deg",
                   "teacher/corr_acc", "steps/mean")


def shipped_metrics(metrics: Mapping[str, float]) -> dict[str, float]:
    return {k: float(metrics[k]) for k in SHIPPED_METRICS if k in metrics}


def weights_dir(cfg: Mapping[str, Any] | None = None) -> Path:
    """The shipped weights' folder: ``cfg["weights_dir"]``, else ``$BENCH_WEIGHTS``, else ``weights/`` beside the
    ``bench`` package (the repository's)."""
    given = (cfg or {}).get("weights_dir") or os.environ.get("BENCH_WEIGHTS")
    return Path(given) if given else Path(__file__).resolve().parents[2] / "weights"


def entry_name(method: str, dataset: str) -> str:
    return f"{method}@{dataset}"


def file_name(name: str) -> str:
    return name.replace("@", "_at_") + ".pt"


def read_manifest(folder: Path) -> dict[str, dict[str, Any]]:
    """``{name: entry}`` (empty where the folder has no manifest); a manifest that is not JSON is an error naming it."""
    path = Path(folder) / MANIFEST
    if not path.exists():
        return {}
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise CheckpointError(f"weights manifest {path} is not readable JSON ({e})") from None
    models = doc.get("models") if isinstance(doc, dict) else None
    if not isinstance(models, dict):
        raise CheckpointError(f"weights manifest {path}: expected {{\"models\": {{name: entry}}}}")
    return models


def _locked(folder: Path) -> contextlib.AbstractContextManager[None]:
    return file_lock(Path(folder) / f".{MANIFEST}.lock")


def identity(base: str, preset: str, cfg: Mapping[str, Any], train: PairSet, val: PairSet, seed: int,
             device: str) -> dict[str, Any]:
    """What a model's training saw (the fields an entry must match to be loaded)."""
    return {"format": FORMAT, "base": base, "preset": preset, "config": json.loads(json.dumps(dict(cfg), default=str)),
            "data": {"train": data_digest(train), "train_pairs": len(train), "val": data_digest(val),
                     "val_pairs": len(val)},
            "seed": int(seed), "device": str(device)}


def differences(entry: Mapping[str, Any], want: Mapping[str, Any]) -> list[str]:
    """Why ``entry`` is not the model ``want`` (an :func:`identity`) describes: one phrase per difference
    (config keys by name, with both values); empty where it is."""
    out = []
    for key in ("format", "base", "preset", "seed", "device"):
        if entry.get(key) != want[key]:
            out.append(f"{key} {want[key]!r} (shipped: {entry.get(key)!r})")
    have, need = dict(entry.get("config") or {}), want["config"]
    for key in sorted(set(have) | set(need)):
        if have.get(key, "<unset>") != need.get(key, "<unset>"):
            out.append(f"{key}={need.get(key, '<unset>')!r} (shipped: {have.get(key, '<unset>')!r})")
    data, need_data = dict(entry.get("data") or {}), want["data"]
    for split in ("train", "val"):
        if data.get(split) != need_data[split] or data.get(f"{split}_pairs") != need_data[f"{split}_pairs"]:
            out.append(f"the {split} split ({need_data[f'{split}_pairs']} pairs, hash {need_data[split]}; shipped: "
                       f"{data.get(f'{split}_pairs')} pairs, hash {data.get(split)})")
    return out


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def find(folder: Path, name: str, want: Mapping[str, Any]) -> tuple[dict[str, Any] | None, str]:
    """The entry to load for model ``name`` and why: ``(entry, "")`` where it matches ``want``, else
    ``(None, the reason it trains)``."""
    models = read_manifest(folder)
    if not models:
        return None, f"no shipped weights in {folder}"
    entry = models.get(name)
    if entry is None:
        return None, f"no shipped weights for {name} in {Path(folder) / MANIFEST}"
    diff = differences(entry, want)
    if diff:
        return None, f"the shipped {name} was trained with another setting: {'; '.join(diff)}"
    return entry, ""


def load(folder: Path, entry: Mapping[str, Any]) -> dict[str, Any]:
    """The state of a shipped model, its file checked against the manifest's checksum first (a mismatch is a
    :class:`CheckpointError` naming the file; nothing is loaded)."""
    path = Path(folder) / str(entry["file"])
    if not path.exists():
        raise CheckpointError(f"shipped weights {path} (manifest entry {entry.get('name')}) do not exist")
    digest = sha256(path)
    if digest != entry.get("sha256"):
        raise CheckpointError(f"shipped weights {path}: checksum {digest[:16]}... is not the manifest's "
                              f"{str(entry.get('sha256'))[:16]}...; refused (retrain: bench run experiment=weights)")
    return load_checkpoint(path, key=str(entry["config_hash"]))


def ship(folder: Path, name: str, want: Mapping[str, Any], state: Mapping[str, Any], *, method: str, dataset: str,
         commit: str, train_seconds: float, metrics: Mapping[str, float], test: PairSet,
         data_seed: int) -> dict[str, Any]:
    """Write model ``name`` (its ``state``: what ``model.pt`` holds) and its manifest entry (replacing the old one);
    ``metrics`` are what it reached on ``test`` (recorded with the split, so that they can be checked again)."""
    folder = Path(folder)
    key = config_hash(want, length=24)
    with _locked(folder):
        path = save_checkpoint(folder / file_name(name), dict(state), key=key)
        entry = {**want, "name": name, "method": method, "dataset": dataset, "config_hash": key, "commit": commit,
                 "train_seconds": round(float(train_seconds), 3), "file": path.name, "sha256": sha256(path),
                 "bytes": path.stat().st_size, "data_name": str(test.meta.get("dataset", dataset.partition("@")[0])),
                 "data_seed": int(data_seed), "test": {"digest": data_digest(test), "pairs": len(test)},
                 "metrics": {k: float(v) for k, v in sorted(metrics.items())}}
        models = read_manifest(folder)
        models[name] = entry
        doc = {"format": FORMAT, "about": "bench's shipped weights (bench.runner.weights); retrain: "
               "bench run experiment=weights", "models": dict(sorted(models.items()))}
        atomic_write_bytes(folder / MANIFEST, (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode())
    return entry

