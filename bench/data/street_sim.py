"""A simulated street (labelled ``simulated`` everywhere): CPU-scale stand-in for SemanticKITTI.

A winding road is lined with objects of the SemanticKITTI classes at plausible
spacings (poles every 20-40 m, traffic signs on some poles, trees = trunk +
vegetation every 6-15 m, parked cars, truck/other-vehicle rarely, fences, building
facades 10-18 m off the road). Each object is a handful of surface samples (one
for a pole, a line for a facade). A sensor 1.73 m above the road drives along it
about 0.83 m per scan (KITTI's mean spacing) and sees the samples that are within
range and not behind a nearer building (any object) or parked car (low objects);
an object's observed centroid is the mean of its visible samples (so large
objects move with the viewpoint, as real clusters do) plus class-dependent noise;
objects are missed at random, more often far away. Pairs are chosen in the same
distance bands as ``kitti_objects`` (``band_pairs``: ``protocol: paper``, variants
``@1.6``, ``@11.3``, ``@24``), or by the DGR / Predator / GeoTransformer rule of pairs
about 10 m apart (``dgr_pairs``: ``protocol: geotransformer``, variant ``@10``, the
learned baselines' benchmark); src = earlier scan, tgt = later scan,
``T_gt = T_tgt_src``. Train / val / test come from different streets (seeded), so no
scan is shared. Frame protocols (``frame``, ``perturb``, ``frame_protocol``) as
``kitti_objects``'s (:func:`bench.data.centroid_pairs.frame_protocol`).

Profiles (``profile``): ``legacy`` (the default) is the generator above, unchanged
(same pairs for a seed, same cache key as before profiles existed). ``kitti00`` is
calibrated on SemanticKITTI sequence 00 with ``bench data stats`` (objects per scan,
centroid spacing and height, per-band relative motion; ``reports/calibration.md``
section 4): objects as the geometry-only extractor sees them (2-4 m fragments of
facades and hedges, trunks with crowns, cars, poles), each a vertical extent cut by
the HDL-64's field of view, a road turning 0.08-0.16 deg per metre, attitude jitter
(:data:`KITTI00`). Its variants are ``street_sim-kitti00@1.6`` etc. and its meta
carries ``profile: kitti00``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..api import BenchError
from ..cache import cached, config_hash
from .centroid_pairs import CentroidPair, frame_protocol, hash_cfg, make_pairset, reframe_all, variant_name
from .pair_rules import band_pairs, dgr_pairs
from .objects import LABEL_IDS, Objects
from .options import builder_cfg
from .pairset import PairSet, Splits

NAME = "street_sim"
SPLITS = ("train", "val", "test")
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


def observe(world: World, frame: int, rng: np.random.Generator, range_m: float = 50.0, miss_prob: float = 0.1) -> Objects:
    """Objects seen from scan ``frame``, in the sensor frame (centroid of visible samples + noise)."""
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
    return Objects(cen[keep], ocls[keep].astype(np.int32), cnt[keep].astype(np.int32))


# --- profile ``kitti00``: calibrated on SemanticKITTI sequence 00 (reports/calibration.md, section 4) -----------------

PROFILES = ("legacy", "kitti00")

#: the generative knobs of ``profile: kitti00`` (chosen so that ``bench data stats street_sim
#: --set profile=kitti00`` matches ``bench data stats kitti_objects --geometry-only --sequences 00``):
#: objects are what the geometry-only extractor keeps (clusters <= 4 m wide, ground removed), so
#: facades and hedges come as 2-4 m fragments; every object is a vertical extent of samples, and the
#: HDL-64's vertical field of view (+2 / -24.8 deg) and the ground cut decide which part is seen
KITTI00: dict[str, Any] = {
    "turn_rate_deg_per_m": (0.08, 0.16),   # |heading change| per metre, uniform, random sign, per road segment
    "turn_segment_m": 150.0,                # road segment with one turn rate
    "attitude_noise_deg": 0.12,             # per-scan yaw / pitch / roll jitter (1 sigma)
    "fov_up_deg": 2.0,                      # HDL-64 vertical field of view
    "fov_down_deg": -24.8,
    "ground_cut_m": 0.3,                    # no object sample below this height (the extractor's ground_height_m removes them)
    "ground_offset_sd_m": 0.3,              # each object's ground lies this much (1 sigma) above / below the road's
    "min_range_m": 2.5,                     # the extractor's min_range_m
    "sample_dz_m": 0.4,                     # vertical sample spacing
    "sample_ds_m": 0.8,                     # sample spacing along the road
    # object kinds: SemanticKITTI class, runs per metre of road and side (Poisson), fragments per run
    # (consecutive pieces of one facade / hedge / fence, 0.3-1 m apart, as the extractor splits them), lateral offset from the road edge (m), z range above the ground (m; the top is uniform
    # in its upper half), length along the road (m)
    "kinds": {
        "car": {"cls": "car", "density": 0.022, "run": (1, 3), "lat": (-1.0, -1.0), "z": (0.3, 1.5), "len": (3.5, 4.0)},
        # a tree: a trunk and, above its top, a crown (a second object, vegetation) up to top_m
        "tree": {"cls": "trunk", "density": 0.06, "run": (1, 1), "lat": (1.0, 12.0), "z": (0.3, 3.0), "len": (0.0, 0.0),
                 "crown": {"cls": "vegetation", "top_m": (5.0, 8.0), "len": (2.0, 4.0)}},
        "bush": {"cls": "vegetation", "density": 0.05, "run": (1, 3), "lat": (0.5, 8.0), "z": (0.5, 2.5), "len": (1.0, 2.5)},
        "pole": {"cls": "pole", "density": 0.03, "run": (1, 1), "lat": (0.8, 1.5), "z": (0.3, 6.0), "len": (0.0, 0.0)},
        "sign": {"cls": "traffic-sign", "density": 0.01, "run": (1, 1), "lat": (0.8, 1.5), "z": (2.0, 2.8), "len": (0.0, 0.6)},
        "fence": {"cls": "fence", "density": 0.012, "run": (1, 3), "lat": (2.0, 8.0), "z": (0.3, 1.2), "len": (2.0, 4.0)},
        "building": {"cls": "building", "density": 0.04, "run": (3, 8), "lat": (6.0, 20.0), "z": (0.3, 10.0), "len": (1.5, 3.0)},
    },
}


#: classes whose objects hide what lies behind them and below their top (profile kitti00)
OCCLUDERS = ("building", "car", "truck", "other-vehicle", "fence", "vegetation")


def profile_name(cfg: dict[str, Any]) -> str:
    """The ``profile`` of a config (default ``legacy``: the generator as it always was), checked."""
    prof = cfg.get("profile", "legacy")
    if prof is None:
        prof = "legacy"
    if prof not in PROFILES:
        raise BenchError(f"data {NAME}: profile must be one of {', '.join(PROFILES)}, got {prof!r}")
    return prof


def _road_kitti00(length_m: float, rng: np.random.Generator, step: float = 0.5):
    p = KITTI00
    seg = max(1, int(p["turn_segment_m"] / step))
    n = int(length_m / step)
    k = n // seg + 1
    lo, hi = (math.radians(v) for v in p["turn_rate_deg_per_m"])
    curv = np.repeat(rng.uniform(lo, hi, k) * rng.choice([-1.0, 1.0], k), seg)[:n]
    return _path(curv, step)


def make_world_kitti00(rng: np.random.Generator, length_m: float = 600.0, half_width_m: float = 4.0,
                       spacing_m: float = 0.83) -> World:
    """One street of ``profile: kitti00`` (:data:`KITTI00`): objects as vertical extents of
    samples (ground at z = 0), placed along both sides by a Poisson process per class."""
    p = KITTI00
    step = 0.5
    xy, heading, normal, _ = _road_kitti00(length_m, rng, step)
    samples, owner, classes = [], [], []
    w = half_width_m
    dz = float(p["sample_dz_m"])

    def at(s, lat):
        k = min(max(int(s / step), 0), len(xy) - 1)
        return xy[k] + lat * normal[k]

    def add(cls, pts):
        classes.append(LABEL_IDS[cls])
        samples.append(pts)
        owner.append(np.full(len(pts), len(classes) - 1))

    for c in p["kinds"].values():
        for side in (1.0, -1.0):
            for k in range(rng.poisson(c["density"] * length_m)):
                s = rng.uniform(0, length_m)
                lat = side * (w + rng.uniform(*c["lat"]))
                g = rng.normal(0, float(p["ground_offset_sd_m"]))
                for _ in range(rng.integers(c["run"][0], c["run"][1] + 1)):
                    L = rng.uniform(*c["len"])
                    z1 = rng.uniform(0.5 * (c["z"][0] + c["z"][1]), c["z"][1])
                    along = np.arange(-L / 2, L / 2 + 1e-9, float(p["sample_ds_m"])) if L > 0 else np.zeros(1)
                    zs = np.arange(max(c["z"][0], float(p["ground_cut_m"])), z1 + 1e-9, dz) + g
                    add(c["cls"], np.array([[*at(s + L / 2 + a, lat), z] for a in along for z in zs]))
                    if "crown" in c:  # above the trunk's top, centred on it
                        cr = c["crown"]
                        Lc = rng.uniform(*cr["len"])
                        zc = np.arange(zs[-1] + dz, rng.uniform(*cr["top_m"]) + g + 1e-9, dz)
                        ac = np.arange(-Lc / 2, Lc / 2 + 1e-9, float(p["sample_ds_m"]))
                        add(cr["cls"], np.array([[*at(s + L / 2 + a, lat), z] for a in ac for z in zc]))
                    s += L + rng.uniform(0.3, 1.0)
    ss = np.arange(5.0, length_m - 5.0, spacing_m)
    ss = ss + rng.normal(0, 0.05, len(ss))
    att = np.radians(float(p["attitude_noise_deg"]))
    poses = []
    for s in ss:
        k = min(int(s / step), len(xy) - 1)
        q = xy[k] + (-w / 2 + rng.normal(0, 0.1)) * normal[k]
        yaw, pitch, roll = heading[k] + rng.normal(0, att), rng.normal(0, att), rng.normal(0, att)
        cz, sz, cy, sy, cx, sx = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch), math.cos(roll), math.sin(roll)
        T = np.eye(4)
        T[:3, :3] = (np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]]) @ np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
                     @ np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]]))
        T[:3, 3] = [q[0], q[1], SENSOR_HEIGHT_M]
        poses.append(T)
    return World(np.concatenate(samples), np.concatenate(owner), np.asarray(classes, np.int32), np.stack(poses))


def observe_kitti00(world: World, frame: int, rng: np.random.Generator, range_m: float = 50.0,
                    miss_prob: float = 0.1) -> Objects:
    """:func:`observe` for ``profile: kitti00``: only samples inside the vertical field of view,
    within range (min_range_m .. range_m) are seen; a sample is hidden by a nearer occluding object
    (:data:`OCCLUDERS`) if it lies within that object's azimuth span and below its top (elevation)."""
    p = KITTI00
    T = world.poses[frame]
    local = (world.samples - T[:3, 3]) @ T[:3, :3]
    d = np.linalg.norm(local[:, :2], axis=1)
    elev = np.arctan2(local[:, 2], np.maximum(d, 1e-6))
    ok = ((d <= range_m) & (d >= float(p["min_range_m"]))
          & (elev <= math.radians(p["fov_up_deg"])) & (elev >= math.radians(p["fov_down_deg"])))
    near = np.flatnonzero(ok)
    if near.size == 0:
        return Objects.empty()
    own = world.owner[near]
    dn, zn = d[near], local[near, 2]
    az = np.arctan2(local[near, 1], local[near, 0])
    cls = world.classes[own]
    O = len(world.classes)
    # each occluding object: its azimuth span, nearest distance and top elevation as seen from here
    occ_obj = np.zeros(O, bool)
    occ_obj[np.unique(own[np.isin(cls, [LABEL_IDS[c] for c in OCCLUDERS])])] = True
    c_az = np.arctan2(np.bincount(own, np.sin(az), O), np.bincount(own, np.cos(az), O))
    span = np.zeros(O)
    np.maximum.at(span, own, np.abs((az - c_az[own] + math.pi) % (2 * math.pi) - math.pi))
    dmin = np.full(O, np.inf)
    np.minimum.at(dmin, own, dn)
    tan_el = zn / dn
    top = np.full(O, -np.inf)
    np.maximum.at(top, own, tan_el)
    occ = np.flatnonzero(occ_obj)
    visible = np.ones(near.size, bool)
    for chunk in np.array_split(occ, max(1, len(occ) // 32)):
        if chunk.size == 0:
            continue
        dang = np.abs((az[None, :] - c_az[chunk, None] + math.pi) % (2 * math.pi) - math.pi)
        hid = ((dang < span[chunk, None]) & (dn[None, :] > dmin[chunk, None] + 0.5) & (tan_el[None, :] < top[chunk, None])
               & (own[None, :] != chunk[:, None]))
        visible &= ~hid.any(0)
    inview = np.bincount(own, minlength=len(world.classes))
    owners, pts = own[visible], local[near][visible]
    if owners.size == 0:
        return Objects.empty()
    uo, inv, cnt = np.unique(owners, return_inverse=True, return_counts=True)
    cen = np.stack([np.bincount(inv, pts[:, k]) for k in range(3)], 1) / cnt[:, None]
    ocls = world.classes[uo]
    dist = np.linalg.norm(cen[:, :2], axis=1)
    keep = (cnt >= np.maximum(1, np.ceil(0.3 * inview[uo]))) & (rng.random(len(uo)) > miss_prob + 0.3 * (dist / range_m) ** 4)
    names = {v: k for k, v in LABEL_IDS.items()}
    sigma = np.array([NOISE[names[int(c)]] for c in ocls])
    cen = cen + rng.normal(0, 1, cen.shape) * sigma[:, None]
    return Objects(cen[keep], ocls[keep].astype(np.int32), cnt[keep].astype(np.int32))


def _split_pairs(cfg: dict[str, Any], seed: int, split: str, size: int, band: tuple[float, float, float]) -> list[CentroidPair]:
    lo, hi, centre = band
    legacy = profile_name(cfg) == "legacy"
    world_fn, observe_fn = (make_world, observe) if legacy else (make_world_kitti00, observe_kitti00)
    rng = np.random.default_rng([seed, SPLITS.index(split), int(centre * 10)])
    out: list[CentroidPair] = []
    streets = 0
    while len(out) < size:
        streets += 1
        if streets > 1000:
            raise BenchError(f"data {NAME}: could not make {size} pairs in band {band}")
        world = world_fn(rng, float(cfg.get("street_length_m", 600.0)), float(cfg.get("half_width_m", 4.0)),
                           float(cfg.get("spacing_m", 0.83)))
        if cfg.get("protocol", "paper") == "geotransformer":
            cand = dgr_pairs(world.poses[:, :3, 3], float(cfg.get("pair_distance_m", 10.0)))
        else:
            cand = band_pairs(world.poses[:, :3, 3], lo, hi, centre, int(cfg.get("window", 200)), 1)
        take = rng.permutation(len(cand))[: int(cfg.get("pairs_per_street", 40))]
        for k in take:
            i, j, d = cand[k]
            src = observe_fn(world, i, rng, float(cfg.get("range_m", 50.0)), float(cfg.get("miss_prob", 0.1)))
            tgt = observe_fn(world, j, rng, float(cfg.get("range_m", 50.0)), float(cfg.get("miss_prob", 0.1)))
            if len(src) < 3 or len(tgt) < 3:
                continue
            T = np.linalg.inv(world.poses[j]) @ world.poses[i]  # T_tgt_src: scan i into scan j
            out.append(CentroidPair(src, tgt, T, f"{split}/street{streets}/{i:05d}-{j:05d}", d))
            if len(out) == size:
                break
    return out


def cache_key(cfg: dict[str, Any], seed: int) -> str:
    """The dataset's cache key. ``profile: legacy`` (or none) hashes as before profiles existed,
    so old caches stay valid; another profile adds its name and knobs."""
    hcfg = {k: v for k, v in hash_cfg(cfg, frame_protocol(cfg, NAME)).items() if k != "profile"}
    prof = profile_name(cfg)
    if prof != "legacy":
        hcfg["profile"] = {"name": prof, "knobs": KITTI00}
    return config_hash({"cfg": hcfg, "seed": seed, "v": 2})  # v2: shuffled target nodes


def build(cfg: dict[str, Any], seed: int, cache_dir: Path, progress: bool = True) -> dict[str, Splits]:
    """Variants ``street_sim@1.6``, ``@11.3``, ``@24`` (``protocol: paper``; a band whose
    value is null is left out) or ``street_sim@10`` (``protocol: geotransformer``); meta
    ``simulated: True``."""
    cfg = builder_cfg(dict(cfg), NAME)
    proto = cfg.get("protocol", "paper")
    if proto not in ("paper", "geotransformer"):
        raise BenchError(f"data {NAME}: protocol must be 'paper' or 'geotransformer', got {proto!r}")
    if proto == "geotransformer":  # one variant, pairs about pair_distance_m apart; the bands do not apply
        d = float(cfg.get("pair_distance_m", 10.0))
        cfg["bands"] = {f"{d:g}": [0.0, d]}
    fproto = frame_protocol(cfg, NAME)
    prof = profile_name(cfg)
    key = cache_key(cfg, seed)
    dataset = NAME if prof == "legacy" else f"{NAME}-{prof}"
    # a band set to null is dropped (``+data_overrides.street_sim.bands={"1.6": null}``: config merges cannot delete keys)
    bands = {str(k): v for k, v in cfg.get("bands", {"1.6": [1.0, 2.2], "11.3": [9.0, 13.6], "24": [21.0, 27.0]}).items()
             if v is not None}
    if not bands:
        raise BenchError(f"data {NAME}: every band is null")
    sizes = cfg.get("sizes", {"train": 200, "val": 32, "test": 64})
    classes = list(cfg.get("classes", CLASSES))
    fixed = cfg.get("fixed_nodes", {})
    n, mode = int(fixed.get("n", 64)), fixed.get("mode", "repeat")

    def make() -> dict:
        out = {}
        for b, (lo, hi) in bands.items():
            out[b] = {}
            for k in SPLITS:
                ps = _split_pairs(cfg, seed, k, int(sizes[k]), (float(lo), float(hi), float(b)))
                ps = reframe_all(ps, fproto, (seed, SPLITS.index(k), int(round(float(b) * 10)), 17))
                meta = {**fproto.to_dict(), "dataset": NAME, "band": b, "split": k, "gt": "simulated", "simulated": True, "hash": key,
                        "protocol": proto}
                if prof != "legacy":
                    meta["profile"] = prof
                    meta["description"] = f"street_sim profile {prof} (calibrated on SemanticKITTI 00); " + meta["description"]
                out[b][k] = make_pairset(ps, classes, n, mode, seed * 1000 + SPLITS.index(k), meta).to_dict()
        return out

    data = cached(Path(cache_dir) / NAME / f"splits-{key}.pt", key, make)
    return {variant_name(dataset, b, fproto): Splits(**{k: PairSet.from_dict(d[k]) for k in SPLITS}) for b, d in data.items()}
