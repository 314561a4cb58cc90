"""Centroid pairs -> fixed-size :class:`PairSet` (shared by SemanticKITTI and the street simulator).

* Nodes: each scan's object centroids; node feature = one-hot of the class in a
  fixed class list (geometry-only: one class, "object").
* Fixed node count ``n``: more nodes than ``n`` -> a seeded random subsample; fewer ->
  ``mode="repeat"`` pads with seeded random repetitions of real nodes (mask True,
  as the paper's "random repetition"), ``mode="mask"`` pads with zeros (mask False).
* Ground-truth correspondences as the paper's GetGT: move the source by ``T_gt`` and
  give each real target node its nearest moved source node
  (``bench.geometry.correspondences(..., direction="tgt_to_src")``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import torch

from .. import geometry as geo
from ..api import InputError
from .objects import LABEL_IDS, Objects
from .pairset import PairSet


@dataclass(frozen=True)
class CentroidPair:
    """One registration problem: ``T_tgt_src (4, 4)`` maps ``src`` centroids into ``tgt``'s frame."""

    src: Objects
    tgt: Objects
    T_tgt_src: np.ndarray
    id: str
    distance_m: float = float("nan")


def class_index(classes: Sequence[str]) -> dict[int, int]:
    """SemanticKITTI label id -> feature column, for the class names of the one-hot."""
    out = {}
    for k, name in enumerate(classes):
        if name == "object":
            out[0] = k
        elif name not in LABEL_IDS:
            raise InputError(f"unknown SemanticKITTI class {name!r} in the class list")
        else:
            out[LABEL_IDS[name]] = k
    return out


def _fix(obj: Objects, n: int, mode: str, rng: np.random.Generator, cols: dict[int, int], F: int):
    K = len(obj)
    if K == 0:
        raise InputError("a scan with no objects cannot be a registration pair")
    if K > n:
        sel = np.sort(rng.choice(K, n, replace=False))
        mask = np.ones(n, bool)
    elif mode == "repeat":
        sel = np.concatenate([np.arange(K), rng.choice(K, n - K, replace=True)])
        mask = np.ones(n, bool)
    elif mode == "mask":
        sel = np.concatenate([np.arange(K), np.full(n - K, -1)])
        mask = np.arange(n) < K
    else:
        raise InputError(f"fixed_nodes.mode must be 'repeat' or 'mask', got {mode!r}")
    pts = np.zeros((n, 3))
    feat = np.zeros((n, F), np.float32)
    real = sel >= 0
    pts[real] = obj.centroids[sel[real]]
    col = np.array([cols.get(int(c), -1) for c in obj.classes[sel[real]]], np.int64)
    if (col < 0).any():
        bad = sorted({int(c) for c, k in zip(obj.classes[sel[real]], col) if k < 0})
        raise InputError(f"object classes {bad} are not in the feature class list")
    feat[np.flatnonzero(real), col] = 1.0
    return pts, mask, feat


def make_pairset(pairs: Sequence[CentroidPair], classes: Sequence[str], n: int = 64, mode: str = "repeat",
                 seed: int = 0, meta: dict[str, Any] | None = None) -> PairSet:
    """``P`` pairs padded to ``n`` nodes each side (seeded), with ``adj_gt`` and one-hot features.
    The target's nodes are shuffled: scans of one street list their objects in the same order."""
    cols = class_index(classes)
    F = len(classes)
    rng = np.random.default_rng(seed)
    P = len(pairs)
    src = np.zeros((P, n, 3)); tgt = np.zeros((P, n, 3))
    sm = np.zeros((P, n), bool); tm = np.zeros((P, n), bool)
    sf = np.zeros((P, n, F), np.float32); tf = np.zeros((P, n, F), np.float32)
    T = np.zeros((P, 4, 4))
    for k, p in enumerate(pairs):
        src[k], sm[k], sf[k] = _fix(p.src, n, mode, rng, cols, F)
        tgt[k], tm[k], tf[k] = _fix(p.tgt, n, mode, rng, cols, F)
        order = rng.permutation(n)  # node order must not hint at correspondences (both scans list objects alike)
        tgt[k], tm[k], tf[k] = tgt[k][order], tm[k][order], tf[k][order]
        T[k] = p.T_tgt_src
    src_t = torch.as_tensor(src, dtype=torch.float32)
    tgt_t = torch.as_tensor(tgt, dtype=torch.float32)
    T_t = torch.as_tensor(T, dtype=torch.float32)
    sm_t, tm_t = torch.as_tensor(sm), torch.as_tensor(tm)
    if P:
        _, _, adj = geo.correspondences(geo.apply_transform(T_t, src_t), tgt_t, sm_t, tm_t, direction="tgt_to_src")
    else:
        adj = torch.zeros(0, n, n, dtype=torch.bool)
    m = dict(meta or {})
    m.setdefault("fixed_nodes", {"n": n, "mode": mode})
    m.setdefault("classes", list(classes))
    if P:
        d = [p.distance_m for p in pairs]
        m.setdefault("mean_distance_m", float(np.nanmean(d)) if np.isfinite(d).any() else None)
        m.setdefault("nodes_per_scan", float(np.mean([len(p.src) for p in pairs] + [len(p.tgt) for p in pairs])))
    return PairSet(src=src_t, tgt=tgt_t, src_mask=sm_t, tgt_mask=tm_t, T_gt=T_t, adj_gt=adj,
                   src_feat=torch.as_tensor(sf), tgt_feat=torch.as_tensor(tf),
                   ids=tuple(p.id for p in pairs), meta=m)
