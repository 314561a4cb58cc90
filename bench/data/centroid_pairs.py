"""Centroid pairs -> fixed-size :class:`PairSet` (shared by SemanticKITTI and the street simulator).

* Nodes: each scan's object centroids; node feature = one-hot of the class in a
  fixed class list (geometry-only: one class, "object").
* Fixed node count ``n``: more nodes than ``n`` -> a seeded random subsample; fewer ->
  ``mode="repeat"`` pads with seeded random repetitions of real nodes (mask True,
  as the paper's "random repetition"), ``mode="mask"`` pads with zeros (mask False).
* Ground-truth correspondences as the paper's GetGT: move the source by ``T_gt`` and
  give each real target node its nearest moved source node
  (``bench.geometry.correspondences(..., direction="tgt_to_src")``).
* Frame protocols (:class:`FrameProtocol`, config keys ``frame``, ``perturb``,
  ``frame_protocol``; :func:`reframe`): ``frame: sensor`` keeps each scan in its own
  sensor frame with ``T_gt`` from the poses (the realistic protocol, the default);
  ``frame: aligned`` moves the source into the target's frame through the poses, so
  that the ground truth is the identity (any common world frame gives the same ICP
  results: P2P, point-to-plane and GICP are invariant to one rigid motion of both
  clouds; the target's sensor frame keeps z up). ``perturb`` adds a bounded random
  rigid motion of the source on top of either frame (``T_gt`` follows). The named
  protocols: ``realistic`` (= sensor, no perturbation) and ``paper`` (the one
  calibrated against the paper's teacher rows, ``reports/calibration.md``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np
import torch

from .. import geometry as geo
from ..api import BenchError, InputError
from .object_points import turned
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


FRAMES = ("sensor", "aligned")
#: keys of ``perturb:``
PERTURB_KEYS = ("rotation_deg", "translation_m", "yaw_only")


@dataclass(frozen=True)
class FrameProtocol:
    """How a centroid pair is presented: the frame of the two scans and a bounded random
    rigid perturbation of the source on top (rotation angle uniform in ``[0,
    rotation_deg]`` about a uniform random axis, or about z with ``yaw_only``; translation
    uniform in the ball of radius ``translation_m``). ``name``: the named protocol it
    came from (``realistic``, ``paper``), None for one written out by hand."""

    frame: str = "sensor"
    rotation_deg: float = 0.0
    translation_m: float = 0.0
    yaw_only: bool = False
    name: str | None = None

    @property
    def perturbed(self) -> bool:
        return self.rotation_deg > 0 or self.translation_m > 0

    @property
    def is_realistic(self) -> bool:
        """Today's behaviour: sensor frames, no perturbation (datasets keep their old names and caches)."""
        return self.frame == "sensor" and not self.perturbed

    def label(self) -> str:
        """Short name for variant names and tables: ``realistic``, ``paper``, ``aligned``,
        ``aligned+perturb``, ``sensor+perturb``."""
        if self.name:
            return self.name
        if self.is_realistic:
            return "realistic"
        return self.frame + ("+perturb" if self.perturbed else "")

    def describe(self) -> str:
        """One line naming everything: ``aligned frame, source perturbed <= 10 deg, <= 2 m``."""
        s = f"{self.frame} frame"
        if self.perturbed:
            s += (f", source perturbed <= {self.rotation_deg:g} deg{' (yaw)' if self.yaw_only else ''}"
                  f", <= {self.translation_m:g} m")
        return (f"{self.name}: " if self.name else "") + s

    def to_dict(self) -> dict[str, Any]:
        return {"frame": self.frame, "perturb": ({"rotation_deg": self.rotation_deg, "translation_m": self.translation_m,
                                                  "yaw_only": self.yaw_only} if self.perturbed else None),
                "frame_protocol": self.label(), "description": self.describe()}


#: the named protocols (``frame_protocol: <name>``). ``paper`` is the configuration
#: closest to the paper's teacher rows found by ``experiment=calibrate_teachers``
#: (``reports/calibration.md``; the same for kitti_objects and street_sim).
NAMED_PROTOCOLS: dict[str, FrameProtocol] = {
    "realistic": FrameProtocol("sensor", name="realistic"),
    "paper": FrameProtocol("aligned", 5.0, 1.0, False, name="paper"),
}


def _number(dataset: str, field: str, v: Any, lo: float, hi: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)) or not lo <= float(v) <= hi:
        raise BenchError(f"data {dataset}: {field} must be a number in [{lo:g}, {hi:g}], got {v!r}")
    return float(v)


def frame_protocol(cfg: Mapping[str, Any], dataset: str) -> FrameProtocol:
    """The frame protocol of a centroid dataset's config (keys ``frame``, ``perturb``,
    ``frame_protocol``), checked; a bad value is a :class:`BenchError` naming the field.

    ``frame_protocol: <name>`` picks a named protocol (:data:`NAMED_PROTOCOLS`) and then
    ``frame`` / ``perturb`` must be left at their defaults (sensor, null); null (the
    default) uses ``frame`` and ``perturb`` as written."""
    frame = cfg.get("frame", "sensor")
    if frame not in FRAMES:
        raise BenchError(f"data {dataset}: frame must be one of {', '.join(FRAMES)}, got {frame!r}")
    p = cfg.get("perturb")
    rot = trans = 0.0
    yaw = False
    if p is not None:
        if not isinstance(p, Mapping):
            raise BenchError(f"data {dataset}: perturb must be null or a mapping with {', '.join(PERTURB_KEYS)}, got {p!r}")
        bad = sorted(set(p) - set(PERTURB_KEYS))
        if bad:
            raise BenchError(f"data {dataset}: perturb.{bad[0]} is not a perturbation setting; known: {', '.join(PERTURB_KEYS)}")
        rot = _number(dataset, "perturb.rotation_deg", p.get("rotation_deg", 0.0), 0.0, 180.0)
        trans = _number(dataset, "perturb.translation_m", p.get("translation_m", 0.0), 0.0, 1e4)
        yaw = p.get("yaw_only", False)
        if not isinstance(yaw, bool):
            raise BenchError(f"data {dataset}: perturb.yaw_only must be true or false, got {yaw!r}")
    name = cfg.get("frame_protocol")
    if name is None:
        return FrameProtocol(frame, rot, trans, yaw)
    if name not in NAMED_PROTOCOLS:
        raise BenchError(f"data {dataset}: frame_protocol must be one of {', '.join(NAMED_PROTOCOLS)} or null, got {name!r}")
    if frame != "sensor" or p is not None:
        raise BenchError(f"data {dataset}: frame_protocol: {name} sets the frame and the perturbation itself; "
                         f"leave frame (sensor) and perturb (null) at their defaults, or set frame_protocol: null")
    return NAMED_PROTOCOLS[name]


def random_perturbation(rng: np.random.Generator, rotation_deg: float, translation_m: float,
                        yaw_only: bool = False) -> np.ndarray:
    """A ``(4, 4)`` rigid motion: angle uniform in ``[0, rotation_deg]`` about a uniform
    random axis (z with ``yaw_only``), translation uniform in the ball of radius
    ``translation_m``. Always draws the same number of values (seeded streams line up)."""
    axis = rng.normal(size=3)
    angle = math.radians(rotation_deg) * rng.random()
    tdir = rng.normal(size=3)
    radius = translation_m * rng.random() ** (1.0 / 3.0)
    if yaw_only:
        axis = np.array([0.0, 0.0, 1.0])
    T = np.eye(4)
    T[:3, :3] = geo.axis_angle_to_matrix(torch.as_tensor(axis, dtype=torch.float64)[None],
                                         torch.tensor([angle], dtype=torch.float64))[0].numpy()
    T[:3, 3] = tdir / max(np.linalg.norm(tdir), 1e-12) * radius
    return T


def _moved(T: np.ndarray, obj: Objects) -> Objects:
    return Objects(obj.centroids @ T[:3, :3].T + T[:3, 3], obj.classes, obj.counts, turned(obj.points, T[:3, :3]))


def reframe(pair: CentroidPair, proto: FrameProtocol, rng: np.random.Generator | None = None) -> CentroidPair:
    """``pair`` under ``proto``: ``aligned`` moves the source by ``T_gt`` into the target's
    frame (``T_gt`` becomes the identity); a perturbation ``D`` then moves the source
    (``src <- D src``, ``T_gt <- T_gt D^-1``). The target never moves."""
    src, T = pair.src, np.asarray(pair.T_tgt_src, dtype=np.float64)
    if proto.frame == "aligned":
        src, T = _moved(T, src), np.eye(4)
    if proto.perturbed:
        if rng is None:
            raise InputError("a perturbed frame protocol needs a random generator")
        D = random_perturbation(rng, proto.rotation_deg, proto.translation_m, proto.yaw_only)
        src, T = _moved(D, src), T @ np.linalg.inv(D)
    return replace(pair, src=src, T_tgt_src=T)


def reframe_all(pairs: Sequence[CentroidPair], proto: FrameProtocol, seed: Sequence[int]) -> list[CentroidPair]:
    """:func:`reframe` on every pair, perturbations from one generator seeded by ``seed``."""
    if proto.is_realistic:
        return list(pairs)
    rng = np.random.default_rng(list(seed))
    return [reframe(p, proto, rng) for p in pairs]


def hash_cfg(cfg: Mapping[str, Any], proto: FrameProtocol) -> dict[str, Any]:
    """What a centroid dataset hashes into its cache key: the config without the frame keys
    when the protocol is the realistic one (old caches stay valid), else with the
    resolved protocol (a named one hashes what it stands for); ``object_points`` only where on."""
    out = {k: v for k, v in cfg.items() if k not in ("frame", "perturb", "frame_protocol")}
    if not out.get("object_points"):  # off (0 or null): the key as before the option existed
        out.pop("object_points", None)
    if not proto.is_realistic:
        out["frame_protocol"] = proto.to_dict()
    return out


def object_points_of(cfg: Mapping[str, Any], dataset: str) -> int:
    """A centroid dataset's ``object_points`` (points kept per object; 0 or null: off), checked."""
    n = cfg.get("object_points") or 0
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise BenchError(f"data {dataset}: object_points must be a whole number of points per object (0 or null: "
                         f"off), got {n!r}")
    return n


def variant_name(dataset: str, band: str, proto: FrameProtocol) -> str:
    """``kitti_objects@11.3`` under the realistic protocol (the names as before), else
    ``kitti_objects-<protocol>@11.3`` so that every table names the protocol."""
    return f"{dataset}@{band}" if proto.is_realistic else f"{dataset}-{proto.label()}@{band}"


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


def fix_nodes(obj: Objects, n: int, mode: str, rng: np.random.Generator, cols: dict[int, int], F: int):
    """The centroid sets' node rule: ``obj``'s centroids as ``n`` nodes (a seeded random subset of more, the
    rest repeated or masked out of fewer). Returns points ``(n, 3)``, mask ``(n,)``, one-hot features
    ``(n, F)`` (columns ``cols`` of the class ids) and each node's object points (``(n, k, 3)``, zeros on padding;
    None where ``obj`` keeps none)."""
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
    opts = None
    if obj.points is not None:  # each node's object points follow it (zeros on padding)
        opts = np.zeros((n, *obj.points.shape[1:]), np.float32)
        opts[real] = obj.points[sel[real]]
    col = np.array([cols.get(int(c), -1) for c in obj.classes[sel[real]]], np.int64)
    if (col < 0).any():
        bad = sorted({int(c) for c, k in zip(obj.classes[sel[real]], col) if k < 0})
        raise InputError(f"object classes {bad} are not in the feature class list")
    feat[np.flatnonzero(real), col] = 1.0
    return pts, mask, feat, opts


def make_pairset(pairs: Sequence[CentroidPair], classes: Sequence[str], n: int = 64, mode: str = "repeat",
                 seed: int = 0, meta: dict[str, Any] | None = None) -> PairSet:
    """``P`` pairs padded to ``n`` nodes each side (seeded), with ``adj_gt`` and one-hot features, and the
    object points of every node where the objects carry them (no random draw more: the same pairs).
    The target's nodes are shuffled: scans of one street list their objects in the same order."""
    cols = class_index(classes)
    F = len(classes)
    rng = np.random.default_rng(seed)
    P = len(pairs)
    src = np.zeros((P, n, 3)); tgt = np.zeros((P, n, 3))
    sm = np.zeros((P, n), bool); tm = np.zeros((P, n), bool)
    sf = np.zeros((P, n, F), np.float32); tf = np.zeros((P, n, F), np.float32)
    T = np.zeros((P, 4, 4))
    with_points = bool(pairs) and all(o.points is not None for p in pairs for o in (p.src, p.tgt))
    sp, tp = [], []
    for k, p in enumerate(pairs):
        src[k], sm[k], sf[k], s_pts = fix_nodes(p.src, n, mode, rng, cols, F)
        tgt[k], tm[k], tf[k], t_pts = fix_nodes(p.tgt, n, mode, rng, cols, F)
        order = rng.permutation(n)  # node order must not hint at correspondences (both scans list objects alike)
        tgt[k], tm[k], tf[k] = tgt[k][order], tm[k][order], tf[k][order]
        if with_points:
            sp.append(s_pts)
            tp.append(t_pts[order])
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
    points = {}
    if with_points:
        points = {"src_points": torch.as_tensor(np.stack(sp)), "tgt_points": torch.as_tensor(np.stack(tp))}
        m.setdefault("object_points", int(sp[0].shape[1]))
    return PairSet(src=src_t, tgt=tgt_t, src_mask=sm_t, tgt_mask=tm_t, T_gt=T_t, adj_gt=adj,
                   src_feat=torch.as_tensor(sf), tgt_feat=torch.as_tensor(tf),
                   ids=tuple(p.id for p in pairs), meta=m, **points)
