"""The legacy simulated street (``street_sim``'s ``profile: legacy``, the default): a winding road lined with
objects of the SemanticKITTI classes, a sensor driven along it, what it sees from each scan
(:mod:`bench.data.street_sim` pairs the scans; :mod:`bench.data.street_profiles` holds the calibrated profiles).

Poles every 20-40 m, traffic signs on some poles, trees = trunk + vegetation every 6-15 m, parked cars,
truck/other-vehicle rarely, fences, building facades 10-18 m off the road. Each object is a handful of surface
samples (one for a pole, a line for a facade). A sensor 1.73 m above the road drives along it about 0.83 m per
scan (KITTI's mean spacing) and sees the samples that are within range and not behind a nearer building (any
object) or parked car (low objects); an object's observed centroid is the mean of its visible samples (so large
objects move with the viewpoint, as real clusters do) plus class-dependent noise; objects are missed at random,
more often far away.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .objects import LABEL_IDS, Objects

SENSOR_HEIGHT_M = 1.73

#: one-hot order, the same as ``kitti_objects``'s
CLASSES = ["car", "truck", "other-vehicle", "building", "fence", "vegetation", "trunk", "pole", "traffic-sign"]

#: centroid noise (m, 1 sigma per axis) by class
#: (sized so that matched centroids of a 1.6 m pair differ by ~0.1-0.2 m, as on real scans 0-2 of 00)
NOISE = {"pole": 0.03, "traffic-sign": 0.03, "trunk": 0.05, "car": 0.1, "truck": 0.15, "other-vehicle": 0.15,
         "fence": 0.15, "building": 0.2, "vegetation": 0.2}


@dataclass(frozen=True)
class World:
    """A street: object surface samples and the sensor's path.

    Attributes:
        samples: ``(S, 3)`` world points; owner: ``(S,)`` object index of each sample.
        classes: ``(O,)`` SemanticKITTI label id per object.
        poses: ``(F, 4, 4)`` ``T_world_sensor`` per scan.
    """

    samples: np.ndarray
    owner: np.ndarray
    classes: np.ndarray
    poses: np.ndarray


def _path(curv: np.ndarray, step: float):
    """A road from its curvature every ``step`` metres: positions ``xy (n, 2)``, ``heading (n,)``,
    and the unit ``normal`` and ``tangent (n, 2)`` at each position."""
    heading = np.cumsum(curv * step)
    tangent = np.stack([np.cos(heading), np.sin(heading)], 1)
    xy = np.cumsum(tangent * step, 0)
    normal = np.stack([-np.sin(heading), np.cos(heading)], 1)
    return xy, heading, normal, tangent


def _road(length_m: float, rng: np.random.Generator, step: float = 0.5):
    n = int(length_m / step)
    curv = np.repeat(rng.uniform(-1 / 60, 1 / 60, n // 100 + 1), 100)[:n] * (rng.random(n // 100 + 1) < 0.5).repeat(100)[:n]
    return _path(curv, step)


def make_world(rng: np.random.Generator, length_m: float = 600.0, half_width_m: float = 4.0,
               spacing_m: float = 0.83) -> World:
    """One street with objects and a sensor path (seeded by ``rng``)."""
    step = 0.5
    xy, heading, normal, tangent = _road(length_m, rng, step)
    samples, owner, classes = [], [], []

    def at(s, lat):
        k = min(int(s / step), len(xy) - 1)
        return xy[k] + lat * normal[k], tangent[k]

    def add(cls, pts):
        classes.append(LABEL_IDS[cls])
        samples.append(np.asarray(pts, float).reshape(-1, 3))
        owner.append(np.full(len(samples[-1]), len(classes) - 1))

    def line(s0, lat, length, z, every=1.0):
        pts = []
        for s in np.arange(s0, min(s0 + length, length_m), every):
            p, _ = at(s, lat)
            pts.append([p[0], p[1], z])
        return pts

    w = half_width_m
    for side in (1.0, -1.0):
        s = rng.uniform(0, 20)
        while s < length_m:  # poles, some with a sign
            p, _ = at(s, side * (w + 1.0))
            add("pole", [[p[0], p[1], 3.5]])
            if rng.random() < 0.35:
                q, _ = at(s + 0.3, side * (w + 1.2))
                add("traffic-sign", [[q[0], q[1], 2.6]])
            s += rng.uniform(20, 40)
        s = rng.uniform(0, 10)
        while s < length_m:  # trees: trunk + canopy, in stretches
            if rng.random() < 0.7:
                lat = side * (w + rng.uniform(2.5, 4.0))
                p, _ = at(s, lat)
                add("trunk", [[p[0], p[1], 1.0]])
                c = p + rng.normal(0, 0.3, 2)
                ang = np.linspace(0, 2 * np.pi, 6, endpoint=False)
                r = rng.uniform(1.5, 3.0)
                add("vegetation", np.stack([c[0] + r * np.cos(ang), c[1] + r * np.sin(ang), np.full(6, rng.uniform(4, 6))], 1))
            s += rng.uniform(6, 15)
        s = rng.uniform(0, 15)
        while s < length_m:  # parked vehicles
            cls = rng.choice(["car", "car", "car", "car", "car", "truck", "other-vehicle"])
            L = {"car": 4.5, "truck": 8.0, "other-vehicle": 6.0}[cls]
            add(cls, line(s, side * (w - 1.0), L, {"car": 0.75, "truck": 1.6, "other-vehicle": 1.3}[cls], L / 4))
            s += L + rng.uniform(2, 25)
        s = rng.uniform(0, 20)
        while s < length_m:  # facades and fences
            if rng.random() < 0.75:
                L = rng.uniform(10, 25)
                add("building", line(s, side * rng.uniform(10, 18), L, 4.0))
            else:
                L = rng.uniform(6, 15)
                add("fence", line(s, side * (w + 5.0), L, 0.6))
            s += L + rng.uniform(2, 12)
    # sensor path: the right-hand lane, small lateral and yaw wobble
    ss = np.arange(5.0, length_m - 5.0, spacing_m) + rng.normal(0, 0.05, int(np.ceil((length_m - 10.0) / spacing_m)))[: len(np.arange(5.0, length_m - 5.0, spacing_m))]
    poses = []
    for s in ss:
        p, t = at(s, -w / 2 + rng.normal(0, 0.1))
        yaw = math.atan2(t[1], t[0]) + rng.normal(0, 0.01)
        T = np.eye(4)
        T[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
        T[:3, 3] = [p[0], p[1], SENSOR_HEIGHT_M]
        poses.append(T)
    return World(np.concatenate(samples), np.concatenate(owner), np.asarray(classes, np.int32), np.stack(poses))


def observe(world: World, frame: int, rng: np.random.Generator, range_m: float = 50.0, miss_prob: float = 0.1,
            points: Callable[[np.ndarray, int], np.ndarray] | None = None) -> Objects:
    """Objects seen from scan ``frame``, in the sensor frame (centroid of visible samples + noise); with
    ``points`` (e.g. :meth:`bench.data.street_points.StreetPoints.seen`), each kept object's points from
    ``points(world object indices (K,), frame) -> (K, n, 3)`` (drawing nothing from ``rng``)."""
    T = world.poses[frame]
    local = (world.samples - T[:3, 3]) @ T[:3, :3]  # world -> sensor
    d = np.linalg.norm(local[:, :2], axis=1)
    near = np.flatnonzero(d <= range_m)
    if near.size == 0:
        return Objects.empty()
    az = np.arctan2(local[near, 1], local[near, 0])
    cls = world.classes[world.owner[near]]
    visible = np.ones(near.size, bool)
    occluders = np.isin(cls, [LABEL_IDS["building"], LABEL_IDS["car"], LABEL_IDS["truck"], LABEL_IDS["other-vehicle"]])
    low = np.isin(cls, [LABEL_IDS[c] for c in ("car", "truck", "other-vehicle", "fence", "trunk")])
    for k in np.flatnonzero(occluders):
        half = math.atan2(1.0 if cls[k] == LABEL_IDS["building"] else 1.2, d[near[k]])  # angular half-width
        behind = (d[near] > d[near[k]] + 0.5) & (np.abs(np.angle(np.exp(1j * (az - az[k])))) < half)
        behind &= world.owner[near] != world.owner[near[k]]
        if cls[k] != LABEL_IDS["building"]:
            behind &= low
        visible &= ~behind
    owners = world.owner[near][visible]
    pts = local[near][visible]
    if owners.size == 0:
        return Objects.empty()
    uo, inv, cnt = np.unique(owners, return_inverse=True, return_counts=True)
    total = np.bincount(world.owner)[uo]
    cen = np.stack([np.bincount(inv, pts[:, k]) for k in range(3)], 1) / cnt[:, None]
    ocls = world.classes[uo]
    dist = np.linalg.norm(cen[:, :2], axis=1)
    keep = (cnt >= np.maximum(1, np.ceil(0.3 * total))) & (rng.random(len(uo)) > miss_prob + 0.3 * (dist / range_m) ** 4)
    sigma = np.array([NOISE[{v: k for k, v in LABEL_IDS.items()}[int(c)]] for c in ocls])
    cen = cen + rng.normal(0, 1, cen.shape) * sigma[:, None]
    pts = None if points is None else points(uo[keep], frame)
    return Objects(cen[keep], ocls[keep].astype(np.int32), cnt[keep].astype(np.int32), pts)
