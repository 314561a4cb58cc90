"""What a trained model was fed, and the same for a user's clouds (``bench register --checkpoint``).

A learned model trained on tens of nodes is not given a 35,000-point scan: the runner saves with every model
what its training clouds were (:func:`training_record`, the ``trained_on`` entry of ``model.pt``), and
:func:`prepare` makes a user's cloud like them:

* a model trained on object centroids (``street_sim``, ``kitti_objects``) is given a scan's objects: a cloud of
  more than :data:`SCAN_ABOVE` points is a scan, reduced to object centroids as ``kitti_objects`` does without
  labels (:func:`bench.data.objects.extract_geometry`: ground removed, Euclidean clusters); a smaller cloud is
  taken as the centroids themselves;
* a model trained on points (``synthetic``) is given as many points as it trained on;

then the training sets' node rule (:func:`bench.data.centroid_pairs.fix_nodes`, the synthetic set's too: a
seeded random subset of more nodes, the rest repeated or masked out of fewer) gives exactly its node count.
Pure functions of arrays; the caller says what was done.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..errors import BenchError

#: a cloud with more points than this is a scan, not object-level (the Open3D peers' ``downsample_above``)
SCAN_ABOVE = 5000


def training_record(name: str, ps) -> dict[str, Any]:
    """What the clouds of training split ``ps`` (a :class:`bench.data.PairSet`, dataset variant ``name``) were:
    ``clouds`` (``objects``: a centroid set, whose builder names its ``classes``; else ``points``), ``nodes``
    and ``mode`` (its fixed node count and rule), ``classes`` and ``features`` (the one-hot width, 0: none),
    the real nodes a cloud held on average, and how its objects were found (``extraction``)."""
    meta = dict(ps.meta)
    objects = "classes" in meta
    fixed = dict(meta.get("fixed_nodes") or {})
    mask_all = bool(ps.src_mask.all()) and bool(ps.tgt_mask.all())
    feat = getattr(ps, "src_feat", None)
    return {"dataset": str(name), "clouds": "objects" if objects else "points",
            "nodes": int(fixed.get("n", ps.num_src)),
            "mode": str(fixed.get("mode", "repeat" if mask_all else "mask")),
            "classes": [str(c) for c in meta.get("classes", [])],
            "features": 0 if feat is None else int(feat.shape[-1]),
            "nodes_per_scan": float(meta.get("nodes_per_scan") or ps.src_mask.float().sum(1).mean()),
            "simulated": bool(meta.get("simulated", False)),
            "extraction": ("simulated" if meta.get("simulated") else str(meta.get("mode", "labelled"))) if objects else ""}


@dataclass(frozen=True)
class Prepared:
    """One cloud as a model takes it: ``points (n, 3)``, ``mask (n,)`` (True: a real node), ``feat (n, F)`` or
    None, and ``said``: what was done to it, in words."""

    points: np.ndarray
    mask: np.ndarray
    feat: np.ndarray | None
    said: str


def prepare(record: Mapping[str, Any], points: np.ndarray, name: str = "cloud", features: bool = False,
            seed: int = 0) -> Prepared:
    """``points (P, 3)`` (a user's cloud, called ``name`` in messages) as the model of ``record``
    (:func:`training_record`) was trained on: object centroids of a scan or a subset of points, then its node
    count. ``features``: the model reads node features (then only the class-free ``object`` one-hot of a
    geometry-only set can be given). Seeded: the same cloud gives the same nodes."""
    from .centroid_pairs import fix_nodes

    n, mode = int(record["nodes"]), str(record.get("mode", "repeat"))
    classes = list(record.get("classes") or [])
    if features and int(record.get("features") or 0) and classes != ["object"]:
        raise BenchError(f"{name}: this model reads the semantic classes {', '.join(classes)} as node features "
                         f"(trained on {record.get('dataset')}); a raw cloud has no labels to give it")
    rng = np.random.default_rng(seed)
    P = int(points.shape[0])
    if record.get("clouds") == "objects" and P > SCAN_ABOVE:
        from .objects import ExtractConfig, extract_geometry

        cfg = ExtractConfig()
        objs = extract_geometry(points, cfg)
        if len(objs) < 3:
            raise BenchError(f"{name}: {len(objs)} object(s) found in its {P:,} points (geometry-only extraction: "
                             f"ground removed, Euclidean clusters at {cfg.geometry_tolerance_m} m of at least "
                             f"{cfg.geometry_min_points} points, {cfg.min_range_m}-{cfg.max_range_m} m from the "
                             "sensor); the model registers object centroids and needs at least 3")
        said = (f"{P:,} points -> {len(objs)} object centroids (geometry-only: ground removed, Euclidean clusters "
                f"at {cfg.geometry_tolerance_m} m; bench/data/objects.py)")
    else:
        from .objects import Objects

        objs = Objects(np.asarray(points, np.float64), np.zeros(P, np.int32), np.ones(P, np.int32))
        what = "centroids" if record.get("clouds") == "objects" else "points"
        said = f"{P:,} {what} taken as given"
    K = len(objs)
    pts, mask, feat, _ = fix_nodes(objs, n, mode, rng, {0: 0}, 1)
    said += (f" -> a random {n} of them" if K > n else f" -> {n} nodes ({mode}: {n - K} more)" if K < n
             else f" -> its {n} nodes")
    return Prepared(pts, mask, feat if features and int(record.get("features") or 0) else None, said)


def describe(record: Mapping[str, Any]) -> str:
    """What a model was trained on, in words: ``street_sim@10 (object centroids, simulated; 64 nodes a cloud)``."""
    what = "object centroids" if record.get("clouds") == "objects" else "points"
    if record.get("extraction") and record.get("extraction") != "labelled":
        what += f", {record['extraction']}"
    return f"{record.get('dataset', '?')} ({what}; {int(record['nodes'])} nodes a cloud)"
