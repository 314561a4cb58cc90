"""Statistics of a centroid dataset (``bench data stats``): what a simulator must match to
stand in for real scans.

Per variant (distance band), from the pairs' **target** scans (the target never moves
under any frame protocol, so it is always in its own sensor frame) and every pair's
ground truth:

* ``objects_per_scan``: real (mask True, distinct) nodes per scan: median, min, max;
* ``nn_spacing_m``: median distance from a centroid to the nearest other centroid of its scan;
* ``height_m``: median centroid height (z) in the sensor frame;
* ``motion_m`` / ``motion_deg``: median relative translation and rotation of the pairs
  (= the identity's RTE / RRE), and the pairs' count;
* ``floor_m`` / ``floor_deg``: mean RTE / RRE of the best transform a method can read off
  point correspondences on these nodes: each real source node moved by the ground truth,
  paired with its nearest real target node (the ground-truth step's correspondences), one
  Procrustes fit. Where scans do not share their objects (node subsets, occlusion) it is not
  zero; a pointer read-out (``out_positions: pointer``) cannot do better, the identity can.
* ``robust_floor_m`` / ``robust_floor_deg``: the same correspondences fitted with NAR-*ICP's robust
  read-out (``readout: geman_mcclure``, sigma 1 m, :func:`bench.geometry.robust_procrustes`):
  what a pointer read-out can reach when the unmatched nodes stop pulling the fit.

* ``shared``: the fraction of a target scan's objects that its source scan shares: real target
  nodes that are the mutual nearest neighbour, of the same class, of a source node moved by the
  ground truth, within :data:`SHARED_GATE_M` (mean over pairs; what a correspondence can be right on);
* ``classes``: mean objects per scan of each class (the one-hot node feature, ``meta["classes"]``).

Count statistics need every object as a node: build the dataset with
``fixed_nodes: {n: <large>, mode: mask}`` (the CLI does); under ``mode: repeat``
repeated nodes are counted once, and a scan over ``n`` objects counts ``n``.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np
import torch

from .. import geometry as G
from .pairset import PairSet

KEYS = ("pairs", "objects_per_scan", "objects_min", "objects_max", "nn_spacing_m", "height_m", "motion_m", "motion_deg",
        "floor_m", "floor_deg", "robust_floor_m", "robust_floor_deg", "shared")
#: the robust read-out's scale (metres) in ``robust_floor_*``: NAR-*ICP's ``readout_sigma_m`` default
ROBUST_SIGMA_M = 1.0
#: how close (metres) a moved source object must come to a target object of its class to count as shared
SHARED_GATE_M = 1.0


def scan_stats(clouds: list[np.ndarray], classes: list[np.ndarray] | None = None,
               names: list[str] | None = None) -> dict[str, Any]:
    """Per-scan statistics of centroid clouds ``[(K_i, 3)]`` (distinct real nodes); with ``classes``
    (``[(K_i,)]`` indices into ``names``) also ``classes``: mean objects per scan of each name."""
    counts = np.array([len(c) for c in clouds], float)
    nn, z = [], []
    for c in clouds:
        z += list(c[:, 2])
        if len(c) >= 2:
            d2, _ = G.knn(torch.as_tensor(c, dtype=torch.float64)[None], 2)
            nn += list(d2[0, :, 1].clamp_min(0).sqrt().numpy())
    out: dict[str, Any] = {"scans": float(len(clouds)),
                           "objects_per_scan": float(np.median(counts)) if len(counts) else math.nan,
                           "objects_min": float(counts.min()) if len(counts) else math.nan,
                           "objects_max": float(counts.max()) if len(counts) else math.nan,
                           "nn_spacing_m": float(np.median(nn)) if nn else math.nan,
                           "height_m": float(np.median(z)) if z else math.nan}
    if classes is not None and names is not None and clouds:
        per = np.stack([np.bincount(c.astype(np.int64), minlength=len(names)) for c in classes]).mean(0)
        out["classes"] = {n: float(v) for n, v in zip(names, per)}
    return out


def _distinct(x: torch.Tensor, m: torch.Tensor, f: torch.Tensor | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Distinct real nodes ``(K, 3)`` and each one's class index ``(K,)`` (argmax of its one-hot; 0 without)."""
    pts = x[m].double().numpy()
    cls = f[m].argmax(-1).numpy() if f is not None and f.shape[-1] else np.zeros(len(pts), np.int64)
    if not len(pts):
        return pts.reshape(0, 3), cls
    _, first = np.unique(pts, axis=0, return_index=True)
    first = np.sort(first)
    return pts[first], cls[first]


def mutual_matches(src: np.ndarray, src_cls: np.ndarray, tgt: np.ndarray, tgt_cls: np.ndarray, T: np.ndarray,
                   gate_m: float = SHARED_GATE_M) -> np.ndarray:
    """``(K, 2)`` index pairs ``(i, j)``: ``tgt[j] (M, 3)`` and ``src[i] (N, 3)`` moved by ``T (4, 4)`` are each
    other's nearest neighbour among the objects of their class, within ``gate_m`` (the same physical object in
    both scans; classes kept apart by a large offset per class), in target order."""
    if not len(tgt) or not len(src):
        return np.zeros((0, 2), np.int64)
    moved = src @ T[:3, :3].T + T[:3, 3]
    a = torch.as_tensor(np.concatenate([moved, 1e6 * src_cls[:, None]], 1), dtype=torch.float64)[None]
    b = torch.as_tensor(np.concatenate([tgt, 1e6 * tgt_cls[:, None]], 1), dtype=torch.float64)[None]
    d2, to_src = G.nearest_neighbor(b, a)
    _, to_tgt = G.nearest_neighbor(a, b)
    ok = (to_tgt[0, to_src[0]] == torch.arange(len(tgt))) & (d2[0] <= gate_m ** 2)
    j = torch.nonzero(ok).flatten()
    return torch.stack([to_src[0, j], j], 1).numpy().astype(np.int64)


def shared_fraction(src: np.ndarray, src_cls: np.ndarray, tgt: np.ndarray, tgt_cls: np.ndarray, T: np.ndarray,
                    gate_m: float = SHARED_GATE_M) -> float:
    """Fraction of the ``tgt (M, 3)`` objects that are the mutual nearest neighbour of a ``src (N, 3)`` object of
    the same class moved by ``T (4, 4)``, within ``gate_m`` (:func:`mutual_matches`)."""
    if not len(tgt) or not len(src):
        return 0.0
    return len(mutual_matches(src, src_cls, tgt, tgt_cls, T, gate_m)) / len(tgt)


def pairset_stats(ps: PairSet) -> dict[str, Any]:
    """:data:`KEYS` of one split (and ``classes`` where its nodes carry a class feature)."""
    tg = [_distinct(ps.tgt[k], ps.tgt_mask[k], ps.tgt_feat[k] if ps.tgt_feat is not None else None) for k in range(len(ps))]
    names = ps.meta.get("classes") if ps.tgt_feat is not None else None
    out = {"pairs": float(len(ps)), **scan_stats([c for c, _ in tg], [k for _, k in tg], names)}
    out.pop("scans")
    sr = [_distinct(ps.src[k], ps.src_mask[k], ps.src_feat[k] if ps.src_feat is not None else None) for k in range(len(ps))]
    T64 = ps.T_gt.double().numpy()
    out["shared"] = (float(np.mean([shared_fraction(s, sc, t, tc, T64[k]) for k, ((s, sc), (t, tc)) in enumerate(zip(sr, tg))]))
                     if len(ps) else math.nan)
    T = ps.T_gt.double()
    out["motion_m"] = float(T[:, :3, 3].norm(dim=1).median()) if len(ps) else math.nan
    out["motion_deg"] = float(G.rotation_angle_deg(T[:, :3, :3]).median()) if len(ps) else math.nan
    out.update(correspondence_floor(ps))
    return out


def correspondence_floor(ps: PairSet) -> dict[str, float]:
    """``floor_m`` / ``floor_deg`` (module docstring): the mean RTE / RRE of the Procrustes fit
    of every real source node to the real target node nearest to it under the ground truth."""
    from ..metrics import rre_deg, rte_m

    if not len(ps):
        return {k: math.nan for k in ("floor_m", "floor_deg", "robust_floor_m", "robust_floor_deg")}
    T = ps.T_gt.double()
    src, tgt = ps.src.double(), ps.tgt.double()
    _, idx = G.nearest_neighbor(G.apply_transform(T, src), tgt, ps.tgt_mask)
    corr, w = G.gather_points(tgt, idx), ps.src_mask.double()
    T_fit = G.procrustes(src, corr, w)[0]
    T_rob = G.robust_procrustes(src, corr, w, sigma=ROBUST_SIGMA_M)[0]
    return {"floor_m": float(rte_m(T_fit, T).mean()), "floor_deg": float(rre_deg(T_fit, T).mean()),
            "robust_floor_m": float(rte_m(T_rob, T).mean()), "robust_floor_deg": float(rre_deg(T_rob, T).mean())}


#: the statistics :func:`compare` relates, and whether each is a height (compared over at least 0.5 m)
COMPARED = ("objects_per_scan", "nn_spacing_m", "height_m", "motion_m", "motion_deg", "shared")


def compare(sim: Mapping[str, float], real: Mapping[str, float], tol: float = 0.2,
            keys: tuple[str, ...] = ("objects_per_scan", "nn_spacing_m", "height_m", "motion_deg")) -> dict[str, Any]:
    """Relative difference ``|sim - real| / |real|`` per statistic of ``keys`` (heights: over
    ``max(|real|, 0.5 m)``, a height near 0 has no useful relative scale) and whether
    each is within ``tol``."""
    out = {}
    for k in keys:
        if k in sim and k in real and np.isfinite(sim[k]) and np.isfinite(real[k]):
            scale = max(abs(real[k]), 0.5) if k == "height_m" else abs(real[k])
            rel = abs(sim[k] - real[k]) / scale
            out[k] = {"sim": sim[k], "real": real[k], "rel": rel, "ok": bool(rel <= tol)}
    return out


def class_shares(classes: Mapping[str, float]) -> dict[str, float]:
    """Objects per scan of each class as fractions of all (the class mix)."""
    total = sum(classes.values())
    return {k: (v / total if total else math.nan) for k, v in classes.items()}
