"""Object extraction speed on one real ~124k-point scan (goal: <= 2 s a scan).

Side by side, on frame 0 of ../shared/data/semantickitti sequence 00 (labelled) and
frame 14 (geometry-only):

* ``ours``: per-class clustering of voxel centroids (voxel = 0.5 x tolerance) with a
  scipy k-d tree + connected components (the default);
* ``exact``: the same single-linkage clustering on the raw points (voxel_fraction=0);
* ``open3d``: Open3D ``cluster_dbscan(eps=tolerance, min_points=1)`` per class (also
  exact single linkage), sizes filtered the same way.

Agreement: the fraction of ``exact`` centroids with an ``ours`` centroid of the same
class within 0.2 m. Times include reading the files. Ends with one JSON line.

    python -m bench.perf.objects [--root PATH] [--repeat 3]
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from bench.data import semantickitti as sk
from bench.data.objects import LABEL_IDS, ExtractConfig, Objects, _centroids, extract_geometry, extract_labelled

DEFAULT_ROOT = Path(__file__).resolve().parents[3] / "shared" / "data" / "semantickitti"


def open3d_labelled(points: np.ndarray, labels: np.ndarray, cfg: ExtractConfig) -> Objects:
    import open3d as o3d

    lab = labels.astype(np.int64)
    for a, b in cfg.merge.items():
        lab[lab == LABEL_IDS[a]] = LABEL_IDS[b]
    parts = []
    for name, rule in cfg.rules.items():
        sel = np.flatnonzero(lab == LABEL_IDS[name])
        if sel.size < rule.min_points:
            continue
        p = points[sel, :3].astype(np.float64)
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
        cl = np.asarray(pc.cluster_dbscan(eps=rule.tolerance_m, min_points=1))
        size = np.bincount(cl[cl >= 0]) if (cl >= 0).any() else np.zeros(0, int)
        ok = (size >= rule.min_points) & (size <= rule.max_points)
        remap = np.full(size.shape[0], -1)
        remap[ok] = np.arange(ok.sum())
        cen, cnt = _centroids(p, np.where(cl >= 0, remap[np.maximum(cl, 0)], -1))
        parts.append(Objects(cen, np.full(len(cnt), LABEL_IDS[name], np.int32), cnt))
    return Objects.concat(parts)


def agreement(ref: Objects, got: Objects, tol: float = 0.2) -> float:
    if len(ref) == 0:
        return 1.0
    hit = 0
    for c in np.unique(ref.classes):
        A, B = ref.centroids[ref.classes == c], got.centroids[got.classes == c]
        if len(B):
            hit += int((cKDTree(B).query(A)[0] <= tol).sum())
    return hit / len(ref)


def timed(fn, repeat: int):
    ts, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts)), out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--root", default=str(DEFAULT_ROOT))
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    seq = sk.Sequence(a.root, "00")
    cfg = ExtractConfig()
    exact_cfg = replace(cfg, voxel_fraction=0.0)

    def lab(c, fn=extract_labelled):
        s = seq.read(0)
        return fn(s.points, s.labels, c)

    def geo(c):
        return extract_geometry(seq.read(14, labels=False).points, c)

    npts = seq.read(0).points.shape[0]
    res = {}
    res["labelled_ours_s"], ours = timed(lambda: lab(cfg), a.repeat)
    res["labelled_exact_s"], exact = timed(lambda: lab(exact_cfg), 1)
    res["labelled_open3d_s"], o3 = timed(lambda: lab(cfg, open3d_labelled), 1)
    res["geometry_ours_s"], gours = timed(lambda: geo(cfg), a.repeat)
    res["geometry_exact_s"], gexact = timed(lambda: geo(exact_cfg), 1)
    res["read_s"], _ = timed(lambda: seq.read(0), a.repeat)
    res.update(points=npts, objects_ours=len(ours), objects_exact=len(exact), objects_open3d=len(o3),
               agreement_ours_vs_exact=round(agreement(exact, ours), 3),
               agreement_open3d_vs_exact=round(agreement(exact, o3), 3),
               geometry_objects_ours=len(gours), geometry_objects_exact=len(gexact),
               geometry_agreement_ours_vs_exact=round(agreement(gexact, gours), 3))
    for k, v in res.items():
        print(f"{k:36s} {v:.4f}" if isinstance(v, float) else f"{k:36s} {v}")
    print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in res.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
