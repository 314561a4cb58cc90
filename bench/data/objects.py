"""Objects of a LiDAR scan: Euclidean clusters of one class, kept as centroids.

Two modes, both pure functions of arrays (no files):

* labelled (:func:`extract_labelled`): the points of each kept SemanticKITTI class
  are clustered by proximity with that class's tolerance and minimum/maximum size,
  as SGPR does (Kong et al. 2020, ``data_process/gen_label_graph.py``; SEM-GAT
  builds its graphs the same way). Moving classes (>= 252), outliers (1),
  unlabelled points (0) and the ground classes are never objects.
* geometry-only (:func:`extract_geometry`): for scans without labels; ground
  removed by a local lowest-point grid, the rest clustered with one tolerance,
  clusters too small or too wide (walls, hedges: their centroid moves with the
  viewpoint) dropped.

The centroid is the mean of all the cluster's points (not of voxels), kept with
its class id and point count.

Clustering (:func:`euclidean_clusters`) is single-linkage at ``tolerance`` (what
PCL's ``EuclideanClusterExtraction`` computes) run on voxel centroids of size
``voxel_fraction * tolerance`` rather than raw points: a scipy k-d tree finds the
voxel pairs within ``tolerance`` and ``connected_components`` labels them. With
``voxel_fraction=0`` it is exact on the raw points (slow for 2 m tolerances on
dense vegetation; ``python -m bench.perf.objects`` compares both and Open3D's
DBSCAN).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .object_points import sample_object_points

#: SemanticKITTI label ids by name (the raw ids stored in ``.label`` files).
LABEL_IDS: dict[str, int] = {
    "unlabeled": 0, "outlier": 1, "car": 10, "bicycle": 11, "bus": 13, "motorcycle": 15, "on-rails": 16,
    "truck": 18, "other-vehicle": 20, "person": 30, "bicyclist": 31, "motorcyclist": 32, "road": 40,
    "parking": 44, "sidewalk": 48, "other-ground": 49, "building": 50, "fence": 51, "other-structure": 52,
    "lane-marking": 60, "vegetation": 70, "trunk": 71, "terrain": 72, "pole": 80, "traffic-sign": 81,
    "other-object": 99,
}
LABEL_NAMES: dict[int, str] = {v: k for k, v in LABEL_IDS.items()}
GROUND = frozenset({40, 44, 48, 49, 60, 72})
MOVING_MIN = 252


@dataclass(frozen=True)
class ClassRule:
    """Clustering rule of one class: single-linkage ``tolerance_m``, kept sizes in points."""

    tolerance_m: float
    min_points: int
    max_points: int = 50_000


#: SGPR's rules (``gen_label_graph.py``): tolerance 0.5 m for vehicles and fence, 2 m
#: for building and vegetation, 0.2 m otherwise; minimum 50 points for trunk and
#: traffic sign, 200 for vegetation, 300 for building, 100 otherwise; at most 50,000.
#: Bus and on-rails are merged into other-vehicle, as SGPR's learning map does.
SGPR_RULES: dict[str, ClassRule] = {
    "car": ClassRule(0.5, 100), "truck": ClassRule(0.5, 100), "other-vehicle": ClassRule(0.5, 100),
    "building": ClassRule(2.0, 300), "fence": ClassRule(0.5, 100), "vegetation": ClassRule(2.0, 200),
    "trunk": ClassRule(0.2, 50), "pole": ClassRule(0.2, 100), "traffic-sign": ClassRule(0.2, 50),
}
SGPR_MERGE: dict[str, str] = {"bus": "other-vehicle", "on-rails": "other-vehicle"}


@dataclass(frozen=True)
class Objects:
    """Object centroids of one scan.

    Attributes:
        centroids: ``(K, 3)`` float64, metres, in the scan's Velodyne frame.
        classes: ``(K,)`` int32 SemanticKITTI label id (0 = "object" in geometry-only mode).
        counts: ``(K,)`` int32 points in each cluster.
        points: ``(K, n, 3)`` float32 each object's points sub-sampled to ``n``, relative to its centroid
            (:mod:`bench.data.object_points`), or None (the default: extracted without them).
    """

    centroids: np.ndarray
    classes: np.ndarray
    counts: np.ndarray
    points: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.centroids.shape[0])

    @staticmethod
    def empty() -> "Objects":
        return Objects(np.zeros((0, 3)), np.zeros(0, np.int32), np.zeros(0, np.int32))

    @staticmethod
    def concat(parts: list["Objects"]) -> "Objects":
        parts = [p for p in parts if len(p)]
        if not parts:
            return Objects.empty()
        points = None if any(p.points is None for p in parts) else np.concatenate([p.points for p in parts])
        return Objects(np.concatenate([p.centroids for p in parts]), np.concatenate([p.classes for p in parts]),
                       np.concatenate([p.counts for p in parts]), points)

    def to_dict(self) -> dict:
        out = {"centroids": self.centroids, "classes": self.classes, "counts": self.counts}
        if self.points is not None:
            out["points"] = self.points
        return out


@dataclass(frozen=True)
class ExtractConfig:
    """Everything object extraction depends on (its hash keys the per-scan cache)."""

    rules: Mapping[str, ClassRule] = field(default_factory=lambda: dict(SGPR_RULES))
    merge: Mapping[str, str] = field(default_factory=lambda: dict(SGPR_MERGE))
    voxel_fraction: float = 0.5
    use_instances: bool = False  # SGPR takes instance ids for "thing" classes where present
    instance_min_points: int = 20
    # geometry-only mode
    geometry_tolerance_m: float = 0.4
    geometry_min_points: int = 20
    geometry_max_points: int = 20_000
    geometry_max_extent_m: float = 4.0
    min_range_m: float = 2.5
    max_range_m: float = 50.0
    ground_cell_m: float = 2.0
    ground_height_m: float = 0.3

    @staticmethod
    def from_dict(d: Mapping | None) -> "ExtractConfig":
        d = dict(d or {})
        if "rules" in d:
            d["rules"] = {k: (v if isinstance(v, ClassRule) else ClassRule(**v)) for k, v in d["rules"].items()}
        return ExtractConfig(**d)

    def to_dict(self) -> dict:
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["rules"] = {k: {"tolerance_m": r.tolerance_m, "min_points": r.min_points, "max_points": r.max_points}
                        for k, r in self.rules.items()}
        out["merge"] = dict(self.merge)
        return out


def euclidean_clusters(points: np.ndarray, tolerance_m: float, min_points: int = 1,
                       max_points: int | None = None, voxel_fraction: float = 0.5) -> np.ndarray:
    """Single-linkage clusters of ``points (P, 3)`` at ``tolerance_m``.

    Returns a label ``(P,)`` int64 per point: the cluster id (0..C-1, ordered by
    first point), or -1 for points in clusters with fewer than ``min_points`` or
    more than ``max_points`` points.
    """
    P = points.shape[0]
    if P == 0:
        return np.zeros(0, np.int64)
    if voxel_fraction > 0:
        v = voxel_fraction * tolerance_m
        keys = np.floor(points / v).astype(np.int64)
        _, inv = np.unique(keys, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        nv = int(inv.max()) + 1
        cnt = np.bincount(inv, minlength=nv).astype(np.float64)
        nodes = np.stack([np.bincount(inv, points[:, k], nv) for k in range(3)], 1) / cnt[:, None]
    else:
        inv = np.arange(P)
        nodes = points
    pairs = cKDTree(nodes).query_pairs(tolerance_m, output_type="ndarray")
    n = nodes.shape[0]
    graph = coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    lab = comp[inv]
    size = np.bincount(lab)
    ok = size >= min_points
    if max_points is not None:
        ok &= size <= max_points
    # renumber kept clusters in order of their first point
    first = np.full(size.shape[0], P, np.int64)
    np.minimum.at(first, lab, np.arange(P))
    kept = np.flatnonzero(ok)
    kept = kept[np.argsort(first[kept], kind="stable")]
    remap = np.full(size.shape[0], -1, np.int64)
    remap[kept] = np.arange(kept.shape[0])
    return remap[lab]


def _centroids(points: np.ndarray, lab: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    keep = lab >= 0
    if not keep.any():
        return np.zeros((0, 3)), np.zeros(0, np.int32)
    lab, pts = lab[keep], points[keep].astype(np.float64)
    C = int(lab.max()) + 1
    cnt = np.bincount(lab, minlength=C)
    cen = np.stack([np.bincount(lab, pts[:, k], C) for k in range(3)], 1) / cnt[:, None]
    return cen, cnt.astype(np.int32)


def extract_labelled(points: np.ndarray, labels: np.ndarray, cfg: ExtractConfig = ExtractConfig(),
                     instances: np.ndarray | None = None, object_points: int = 0) -> Objects:
    """Objects of a labelled scan: ``points (P, 3+)``, ``labels (P,)`` SemanticKITTI ids; with
    ``object_points > 0`` each object keeps that many of its points (seeded by its class id)."""
    xyz = np.ascontiguousarray(points[:, :3])
    lab = labels.astype(np.int64)
    for src, dst in cfg.merge.items():
        lab[lab == LABEL_IDS[src]] = LABEL_IDS[dst]
    parts = []
    for name, rule in cfg.rules.items():
        cid = LABEL_IDS[name]
        if cid in GROUND or cid >= MOVING_MIN or cid in (0, 1):
            continue
        sel = np.flatnonzero(lab == cid)
        if sel.size < rule.min_points:
            continue
        p = xyz[sel]
        if cfg.use_instances and instances is not None and (instances[sel] != 0).any():
            _, cl = np.unique(instances[sel], return_inverse=True)
            cl = cl.reshape(-1).astype(np.int64)
            size = np.bincount(cl)
            cl = np.where(size[cl] > cfg.instance_min_points, cl, -1)
            _, cl2 = np.unique(cl, return_inverse=True)
            cl = np.where(cl >= 0, cl2.reshape(-1) - (1 if (cl < 0).any() else 0), -1)
        else:
            cl = euclidean_clusters(p, rule.tolerance_m, rule.min_points, rule.max_points, cfg.voxel_fraction)
        cen, cnt = _centroids(p, cl)
        pts = sample_object_points(p, cl, cen, object_points, seed=cid) if object_points > 0 else None
        parts.append(Objects(cen, np.full(len(cnt), cid, np.int32), cnt, pts))
    return Objects.concat(parts)


def ground_mask(points: np.ndarray, cell_m: float = 2.0, height_m: float = 0.3) -> np.ndarray:
    """``(P,)`` bool, True for ground: within ``height_m`` of the lowest point of the
    surrounding 3x3 cells of a ``cell_m`` grid (follows slopes; no plane assumed)."""
    from scipy.ndimage import minimum_filter

    xy = points[:, :2]
    ij = np.floor((xy - xy.min(0)) / cell_m).astype(np.int64)
    shape = tuple(ij.max(0) + 1)
    flat = ij[:, 0] * shape[1] + ij[:, 1]
    zmin = np.full(shape[0] * shape[1], np.inf)
    np.minimum.at(zmin, flat, points[:, 2])
    zmin = minimum_filter(zmin.reshape(shape), size=3, mode="nearest").reshape(-1)
    return points[:, 2] < zmin[flat] + height_m


def extract_geometry(points: np.ndarray, cfg: ExtractConfig = ExtractConfig(), object_points: int = 0) -> Objects:
    """Objects of an unlabelled scan ``points (P, 3+)``: ground removed, Euclidean
    clusters of what stands on it; class 0 ("object"); ``object_points`` as :func:`extract_labelled`'s."""
    xyz = np.ascontiguousarray(points[:, :3]).astype(np.float64)
    r = np.linalg.norm(xyz[:, :2], axis=1)
    xyz = xyz[(r >= cfg.min_range_m) & (r <= cfg.max_range_m)]
    if xyz.shape[0] == 0:
        return Objects.empty()
    xyz = xyz[~ground_mask(xyz, cfg.ground_cell_m, cfg.ground_height_m)]
    cl = euclidean_clusters(xyz, cfg.geometry_tolerance_m, cfg.geometry_min_points, cfg.geometry_max_points,
                            cfg.voxel_fraction)
    keep = cl >= 0
    if not keep.any():
        return Objects.empty()
    C = int(cl.max()) + 1
    lo = np.full((C, 2), np.inf)
    hi = np.full((C, 2), -np.inf)
    for k in range(2):
        np.minimum.at(lo[:, k], cl[keep], xyz[keep, k])
        np.maximum.at(hi[:, k], cl[keep], xyz[keep, k])
    wide = np.linalg.norm(hi - lo, axis=1) > cfg.geometry_max_extent_m
    cl = np.where(keep & ~wide[np.maximum(cl, 0)], cl, -1)
    _, cl2 = np.unique(cl, return_inverse=True)
    cl = np.where(cl >= 0, cl2.reshape(-1) - (1 if (cl < 0).any() else 0), -1)
    cen, cnt = _centroids(xyz, cl)
    pts = sample_object_points(xyz, cl, cen, object_points) if object_points > 0 else None
    return Objects(cen, np.zeros(len(cnt), np.int32), cnt, pts)


def extract(points: np.ndarray, labels: np.ndarray | None, cfg: ExtractConfig = ExtractConfig(),
            geometry_only: bool = False, instances: np.ndarray | None = None, object_points: int = 0) -> Objects:
    """Labelled extraction where labels are given (and wanted), geometry-only otherwise."""
    if geometry_only or labels is None:
        return extract_geometry(points, cfg, object_points)
    return extract_labelled(points, labels, cfg, instances, object_points)
