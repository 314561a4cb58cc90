"""Trajectories on disk: generated in batches, concatenated, cached compactly next to the
dataset (``bench.cache``: atomic, hash-checked), and read back by a training dataset.

This is the I/O edge of ``bench.icp``; the teachers themselves (``teacher.py``) are pure.
"""
from __future__ import annotations

import hashlib
from dataclasses import fields
from pathlib import Path
from typing import Any, Sequence

import torch

from .. import cache
from .teacher import TeacherConfig, run_icp
from .trajectory import Trajectory

Tensor = torch.Tensor

#: per-step fields (axis 1 is the step axis)
STEP_FIELDS = ("src_h", "corr", "dist", "error", "iter", "phase", "stop", "T_h", "degenerate_h")
#: integer fields stored narrow on disk and widened to long on load
_INDEX_FIELDS = ("corr", "corr_final", "corr_final_gt", "iter", "phase", "stop", "lengths", "iterations")
STORE_FORMAT = 1


def pad_steps(traj: Trajectory, H: int) -> Trajectory:
    """``traj`` with its step axis padded to ``H`` by repeating each pair's last valid step
    (``stop = 0`` on the padding). Column ``H_old - 1`` already holds every pair's last
    valid step, since shorter pairs are padded that way too."""
    H0 = traj.num_steps
    if H == H0:
        return traj
    if H < H0:
        raise ValueError(f"cannot pad {H0} steps down to {H}")
    out = {}
    for f in fields(traj):
        v = getattr(traj, f.name)
        if f.name in STEP_FIELDS and v is not None:
            rep = v[:, H0 - 1 : H0].expand(v.shape[0], H - H0, *v.shape[2:])
            if f.name == "stop":
                rep = torch.zeros_like(rep)
            v = torch.cat([v, rep], 1)
        out[f.name] = v
    return Trajectory(**out)


def trim_steps(traj: Trajectory) -> Trajectory:
    """Drop trailing steps that no pair uses (``H = max(lengths)``)."""
    H = int(traj.lengths.max()) if len(traj) else 0
    out = {f.name: getattr(traj, f.name) for f in fields(traj)}
    for name in STEP_FIELDS:
        if out[name] is not None:
            out[name] = out[name][:, :H]
    return Trajectory(**out)


def concat(parts: Sequence[Trajectory]) -> Trajectory:
    """Concatenate along the pair axis, padding the step axis to the longest part.
    All parts must share direction, hints and point counts."""
    if not parts:
        raise ValueError("concat needs at least one trajectory")
    H = max(p.num_steps for p in parts)
    parts = [pad_steps(p, H) for p in parts]
    first = parts[0]
    out: dict[str, Any] = {}
    for f in fields(first):
        vals = [getattr(p, f.name) for p in parts]
        if isinstance(vals[0], Tensor):
            out[f.name] = torch.cat(vals, 0)
        elif vals[0] is None:
            out[f.name] = None
        else:
            out[f.name] = vals[0]
    return Trajectory(**out)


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
    for name in _INDEX_FIELDS:
        v = d.get(name)
        if v is not None:
            d[name] = v.to(torch.int16) if (v.numel() == 0 or int(v.abs().max()) < 32767) else v.to(torch.int32)
    for name in ("degenerate", "degenerate_h", "src_mask", "tgt_mask"):
        if d.get(name) is not None:
            d[name] = d[name].bool()
    return {"store_format": STORE_FORMAT, "traj": d}


def _expand(blob: dict[str, Any]) -> Trajectory:
    d = dict(blob["traj"])
    for name in _INDEX_FIELDS:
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


class TrajectoryDataset(torch.utils.data.Dataset):
    """Pairs of a :class:`Trajectory` for training: items are pair indices and
    :meth:`collate` turns a list of them into a sub-trajectory trimmed to its longest
    pair. ``DataLoader(ds, batch_size=8, shuffle=True, collate_fn=ds.collate)``."""

    def __init__(self, traj: Trajectory) -> None:
        self.traj = traj

    def __len__(self) -> int:
        return len(self.traj)

    def __getitem__(self, i: int) -> int:
        if not -len(self) <= i < len(self):
            raise IndexError(i)
        return int(i) % len(self)

    def collate(self, indices: list[int]) -> Trajectory:
        return trim_steps(self.traj.subset(torch.as_tensor(indices, dtype=torch.long)))
