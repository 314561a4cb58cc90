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
        "floor_m", "floor_deg", "robust_floor_m", "robust_floor_deg")
#: the robust read-out's scale (metres) in ``robust_floor_*``: NAR-*ICP's ``readout_sigma_m`` default
ROBUST_SIGMA_M = 1.0


def scan_stats(clouds: list[np.ndarray]) -> dict[str, float]:
    """Per-scan statistics of centroid clouds ``[(K_i, 3)]`` (distinct real nodes)."""
    counts = np.array([len(c) for c in clouds], float)
    nn, z = [], []
    for c in clouds:
        z += list(c[:, 2])
        if len(c) >= 2:
            d2, _ = G.knn(torch.as_tensor(c, dtype=torch.float64)[None], 2)
            nn += list(d2[0, :, 1].clamp_min(0).sqrt().numpy())
    return {"objects_per_scan": float(np.median(counts)) if len(counts) else math.nan,
            "objects_min": float(counts.min()) if len(counts) else math.nan,
            "objects_max": float(counts.max()) if len(counts) else math.nan,
            "nn_spacing_m": float(np.median(nn)) if nn else math.nan,
            "height_m": float(np.median(z)) if z else math.nan}


def _distinct(x: torch.Tensor, m: torch.Tensor) -> np.ndarray:
    pts = x[m].double().numpy()
    return np.unique(pts, axis=0) if len(pts) else pts.reshape(0, 3)


def pairset_stats(ps: PairSet) -> dict[str, float]:
    """:data:`KEYS` of one split."""
    clouds = [_distinct(ps.tgt[k], ps.tgt_mask[k]) for k in range(len(ps))]
    out = {"pairs": float(len(ps)), **scan_stats(clouds)}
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


def compare(sim: Mapping[str, float], real: Mapping[str, float], tol: float = 0.2) -> dict[str, Any]:
    """Relative difference ``|sim - real| / |real|`` per statistic (heights: over
    ``max(|real|, 0.5 m)``, a height near 0 has no useful relative scale) and whether
    each is within ``tol``."""
    out = {}
    for k in ("objects_per_scan", "nn_spacing_m", "height_m", "motion_deg"):
        if k in sim and k in real and np.isfinite(sim[k]) and np.isfinite(real[k]):
            scale = max(abs(real[k]), 0.5) if k == "height_m" else abs(real[k])
            rel = abs(sim[k] - real[k]) / scale
            out[k] = {"sim": sim[k], "real": real[k], "rel": rel, "ok": bool(rel <= tol)}
    return out


def format_table(rows: Mapping[str, Mapping[str, float]]) -> str:
    """Markdown table: one row per variant."""
    head = ("| variant | pairs | objects/scan (min-max) | NN spacing m | height m | motion m | motion deg "
            "| correspondence floor m / deg | robust floor m / deg |")
    lines = [head, "|---|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        lines.append(f"| {name} | {r['pairs']:.0f} | {r['objects_per_scan']:.0f} ({r['objects_min']:.0f}-{r['objects_max']:.0f}) "
                     f"| {r['nn_spacing_m']:.2f} | {r['height_m']:+.2f} | {r['motion_m']:.2f} | {r['motion_deg']:.2f} "
                     f"| {r['floor_m']:.3f} / {r['floor_deg']:.3f} "
                     f"| {r['robust_floor_m']:.3f} / {r['robust_floor_deg']:.3f} |")
    return "\n".join(lines)
