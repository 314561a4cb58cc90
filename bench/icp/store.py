"""Trajectories on disk: generated in batches, concatenated, cached compactly next to the
dataset (``bench.cache``: atomic, hash-checked), and read back by a training dataset.

This is the I/O edge of ``bench.icp``; the teachers themselves (``teacher.py``) are pure.
"""
from __future__ import annotations

import hashlib
from dataclasses import fields
from pathlib import Path
from typing import Any

import torch

from .. import cache
from .config import TeacherConfig
from .specs import INDEX_FIELDS
from .teacher import run_icp
from .trajectory import Trajectory, concat, trim_steps

Tensor = torch.Tensor
STORE_FORMAT = 1


def pairs_fingerprint(pairs: Any) -> str:
    """Content hash of a PairSet's geometry (src, tgt, masks, T_gt) plus its meta."""
    h = hashlib.sha256()
    for name in ("src", "tgt", "src_mask", "tgt_mask", "T_gt"):
        v = getattr(pairs, name, None)
        if v is not None:
            h.update(name.encode())
            h.update(str(tuple(v.shape)).encode())
            h.update(v.detach().cpu().contiguous().numpy().tobytes())
    h.update(cache.config_hash(getattr(pairs, "meta", {})).encode())
    return h.hexdigest()[:16]


def _compact(traj: Trajectory) -> dict[str, Any]:
    d = traj.to_dict()
    for name in INDEX_FIELDS:
        v = d.get(name)
        if v is not None:
            d[name] = v.to(torch.int16) if (v.numel() == 0 or int(v.abs().max()) < 32767) else v.to(torch.int32)
    for name in ("degenerate", "degenerate_h", "src_mask", "tgt_mask"):
        if d.get(name) is not None:
            d[name] = d[name].bool()
    return {"store_format": STORE_FORMAT, "traj": d}


def _expand(blob: dict[str, Any]) -> Trajectory:
    d = dict(blob["traj"])
    for name in INDEX_FIELDS:
        if d.get(name) is not None:
            d[name] = d[name].long()
    return Trajectory.from_dict(d)


def trajectories_for(
    pairs: Any,
    cfg: TeacherConfig,
    cache_dir: Path | str | None,
    batch_size: int = 256,
    progress: bool = True,
    device: torch.device | str | None = None,
) -> Trajectory:
    """The teacher's trajectories of every pair of ``pairs`` (a :class:`bench.data.PairSet`).

    Runs :func:`run_icp` in batches of ``batch_size`` (on ``device``, default the pairs'),
    concatenates (steps padded to the longest) and, when ``cache_dir`` is given, caches the
    result as ``traj-<algorithm>-<hints>-<key>.pt`` there; ``key`` hashes the teacher config
    and the pairs' content and meta, so a changed dataset or config rebuilds. Returned on CPU.
    """
    cfg_d = cfg.to_dict()
    key = cache.config_hash({"teacher": cfg_d, "pairs": pairs_fingerprint(pairs), "format": STORE_FORMAT})

    def build() -> dict[str, Any]:
        from tqdm.auto import tqdm

        parts = []
        n = len(pairs)
        with tqdm(total=n, desc=f"{cfg.algorithm} trajectories", unit="pair", disable=not progress, leave=False) as bar:
            for s in range(0, n, batch_size):
                batch = pairs.batch(slice(s, min(n, s + batch_size)))
                if device is not None:
                    batch = batch.to(device)
                parts.append(_to_cpu(run_icp(batch, cfg)))
                bar.update(batch.batch_size)
        return _compact(trim_steps(concat(parts)))

    if cache_dir is None:
        return _expand(build())
    path = Path(cache_dir) / f"traj-{cfg.algorithm}-{cfg.hints}-{key}.pt"
    return _expand(cache.cached(path, key, build))


def _to_cpu(traj: Trajectory) -> Trajectory:
    return Trajectory(**{f.name: (v.cpu() if isinstance(v := getattr(traj, f.name), Tensor) else v)
                         for f in fields(traj)})
