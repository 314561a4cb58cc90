"""``street_sim``'s calibrated profiles: streets whose objects are vertical extents of samples cut by the
HDL-64's field of view, seen with height-aware occlusion, one knob table per profile.

* ``kitti00`` (:data:`KITTI00`): calibrated on SemanticKITTI sequence 00's **geometry-only** objects
  (``reports/calibration.md`` section 4): 2-4 m fragments of facades and hedges, trunks with crowns, cars,
  poles, a road turning 0.08-0.16 deg per metre.
* ``semantic4`` (:data:`SEMANTIC4`): fitted to the **semantic** objects (SGPR's clustering rules) of the paper's
  four sequences 00, 02, 04, 06 (``reports/data_semantickitti_paper.md``): whole facades, hedges and crowns as
  one object each (2 m tolerance), each car, trunk and pole its own, classes reaching as far as SGPR's minimum
  cluster sizes let them, a straighter road and the four sequences' frame steps.

:func:`make_world` and :func:`observe` read a profile's knobs and nothing else; a knob that ``kitti00`` lacks
draws nothing from the generator, so ``kitti00``'s streets stay what they were.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Mapping

import numpy as np

from .objects import LABEL_IDS, Objects
from .street_world import NOISE, SENSOR_HEIGHT_M, World, _path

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


#: the generative knobs of ``profile: semantic4`` (fitted with ``bench data stats kitti_objects --root
#: ../shared/data/semantickitti_paper --preset paper --against 'street_sim:{profile: semantic4}'``, the page in
#: ``reports/data_semantickitti_paper.md``): the objects SGPR's rules make of a labelled scan. Buildings, hedges and
#: crowns are clustered at 2 m, so a facade or a hedge is one long object whose centroid moves with the viewpoint;
#: cars, trunks and poles are each their own. ``class_range_m``: how far a class still has SGPR's minimum points.
#: ``spacing_m``: the four sequences' mean frame steps (00, 02, 04, 06), one drawn per street.
SEMANTIC4: dict[str, Any] = {
    "turn_rate_deg_per_m": (0.0, 0.05),     # nearly straight roads (0.11 / 0.29 deg at 1.6 / 11.3 m on the real pairs)
    "turn_segment_m": 150.0,
    "attitude_noise_deg": 0.05,
    "fov_up_deg": 2.0,
    "fov_down_deg": -24.8,
    "ground_cut_m": 0.3,
    "ground_offset_sd_m": 0.3,
    "min_range_m": 2.5,
    "sample_dz_m": 0.4,
    "sample_ds_m": 0.8,
    "spacing_m": (0.74, 1.51, 1.31, 1.20),
    "occlusion": "rays",                     # long objects hide what is behind them along each ray only
    "min_visible": 0.1,                      # SGPR keeps a cluster however much of the object it covers
    "class_range_m": {"pole": 20.0, "traffic-sign": 16.0, "trunk": 28.0, "car": 40.0, "truck": 40.0,
                      "other-vehicle": 40.0, "fence": 40.0},
    # kind: class, runs per metre of road and side, objects per run, lateral offset from the road edge (m), z range
    # above the ground (m), length along the road (m); a tree is a trunk with, for crown "prob" of them, a crown
    "kinds": {
        "car": {"cls": "car", "density": 0.046, "run": (1, 3), "lat": (-1.0, 20.0), "z": (0.3, 1.5), "len": (3.5, 4.5)},
        "truck": {"cls": "truck", "density": 0.006, "run": (1, 1), "lat": (-1.0, 20.0), "z": (0.3, 3.0), "len": (7.0, 10.0)},
        "other": {"cls": "other-vehicle", "density": 0.012, "run": (1, 1), "lat": (-1.0, 20.0), "z": (0.3, 2.0),
                  "len": (5.0, 8.0)},
        "tree": {"cls": "trunk", "density": 0.13, "run": (1, 1), "lat": (1.0, 20.0), "z": (0.3, 3.0), "len": (0.0, 0.0),
                 "crown": {"cls": "vegetation", "top_m": (3.5, 6.0), "len": (2.0, 5.0), "prob": 0.3}},
        "hedge": {"cls": "vegetation", "density": 0.12, "run": (1, 1), "lat": (0.5, 20.0), "z": (0.3, 2.8), "len": (3.0, 20.0)},
        "pole": {"cls": "pole", "density": 0.025, "run": (1, 1), "lat": (0.8, 1.5), "z": (0.3, 6.0), "len": (0.0, 0.0)},
        "sign": {"cls": "traffic-sign", "density": 0.013, "run": (1, 1), "lat": (0.8, 1.5), "z": (0.6, 1.4), "len": (0.0, 0.6)},
        "fence": {"cls": "fence", "density": 0.046, "run": (1, 1), "lat": (1.0, 14.0), "z": (0.3, 2.0), "len": (5.0, 25.0)},
        "building": {"cls": "building", "density": 0.04, "run": (1, 1), "lat": (6.0, 25.0), "z": (0.3, 10.0),
                     "len": (15.0, 60.0)},
    },
}


def _road(length_m: float, rng: np.random.Generator, p: Mapping[str, Any], step: float = 0.5):
    """A road of constant-turn segments: each ``turn_segment_m`` turns at a rate uniform in ``turn_rate_deg_per_m``,
    left or right."""
    seg = max(1, int(p["turn_segment_m"] / step))
    n = int(length_m / step)
    k = n // seg + 1
    lo, hi = (math.radians(v) for v in p["turn_rate_deg_per_m"])
    curv = np.repeat(rng.uniform(lo, hi, k) * rng.choice([-1.0, 1.0], k), seg)[:n]
    return _path(curv, step)


def make_world(rng: np.random.Generator, length_m: float = 600.0, half_width_m: float = 4.0,
               spacing_m: float = 0.83, p: Mapping[str, Any] = KITTI00) -> World:
    """One street of a calibrated profile (knobs ``p``, e.g. :data:`KITTI00`): objects as vertical extents of
    samples (ground at z = 0), placed along both sides by a Poisson process per kind. A profile with its own
    ``spacing_m`` (a list: one drawn per street) drives at that spacing instead of ``spacing_m``."""
    step = 0.5
    xy, heading, normal, _ = _road(length_m, rng, p, step)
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
                    # above the trunk's top, centred on it (a profile's crown "prob": only some trees; kitti00: all)
                    if "crown" in c and ("prob" not in c["crown"] or rng.random() < c["crown"]["prob"]):
                        cr = c["crown"]
                        Lc = rng.uniform(*cr["len"])
                        zc = np.arange(zs[-1] + dz, rng.uniform(*cr["top_m"]) + g + 1e-9, dz)
                        ac = np.arange(-Lc / 2, Lc / 2 + 1e-9, float(p["sample_ds_m"]))
                        add(cr["cls"], np.array([[*at(s + L / 2 + a, lat), z] for a in ac for z in zc]))
                    s += L + rng.uniform(0.3, 1.0)
    if "spacing_m" in p:  # the profile's own frame steps, one per street (draws nothing for kitti00)
        spacing_m = float(rng.choice(np.asarray(p["spacing_m"], float)))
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


def observe(world: World, frame: int, rng: np.random.Generator, range_m: float = 50.0,
            miss_prob: float = 0.1, p: Mapping[str, Any] = KITTI00,
            points: Callable[[np.ndarray, int], np.ndarray] | None = None) -> Objects:
    """What scan ``frame`` sees of a calibrated profile's street (knobs ``p``): only samples inside the vertical
    field of view, within range (min_range_m .. range_m) are seen; a sample is hidden by a nearer occluding
    object (:data:`OCCLUDERS`) if it lies within that object's azimuth span and below its top (elevation). A
    profile's ``class_range_m`` drops the objects of a class whose centroid lies farther (too few points for
    SGPR's minimum cluster size); ``occluders`` replaces :data:`OCCLUDERS`; ``occlusion: rays`` hides a sample
    behind the occluding samples along its own ray instead (:func:`ray_hidden`: a facade 40 m long hides what
    lies behind it, not everything farther than its nearest point within its whole azimuth span). An object is
    kept where at least ``min_visible`` (default 0.3) of its samples in view are visible. ``points``: as
    :func:`bench.data.street_world.observe`'s."""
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
    tan_el = zn / dn
    occluding = np.isin(cls, [LABEL_IDS[c] for c in p.get("occluders", OCCLUDERS)])
    if p.get("occlusion") == "rays":
        visible = ~ray_hidden(az, dn, tan_el, occluding, float(p["sample_ds_m"]), float(p["sample_dz_m"]))
    else:
        # each occluding object: its azimuth span, nearest distance and top elevation as seen from here
        occ_obj = np.zeros(O, bool)
        occ_obj[np.unique(own[occluding])] = True
        c_az = np.arctan2(np.bincount(own, np.sin(az), O), np.bincount(own, np.cos(az), O))
        span = np.zeros(O)
        np.maximum.at(span, own, np.abs((az - c_az[own] + math.pi) % (2 * math.pi) - math.pi))
        dmin = np.full(O, np.inf)
        np.minimum.at(dmin, own, dn)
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
    keep = ((cnt >= np.maximum(1, np.ceil(p.get("min_visible", 0.3) * inview[uo])))
            & (rng.random(len(uo)) > miss_prob + 0.3 * (dist / range_m) ** 4))
    names = {v: k for k, v in LABEL_IDS.items()}
    if "class_range_m" in p:  # after every draw: the same generator stream as without it
        reach = np.array([p["class_range_m"].get(names[int(c)], range_m) for c in ocls])
        keep &= dist <= reach
    sigma = np.array([NOISE[names[int(c)]] for c in ocls])
    cen = cen + rng.normal(0, 1, cen.shape) * sigma[:, None]
    pts = None if points is None else points(uo[keep], frame)
    return Objects(cen[keep], ocls[keep].astype(np.int32), cnt[keep].astype(np.int32), pts)


#: azimuth bin of :func:`ray_hidden` (radians)
RAY_BIN = math.radians(0.25)


def ray_hidden(az: np.ndarray, d: np.ndarray, tan_el: np.ndarray, occluding: np.ndarray, ds_m: float,
               dz_m: float, margin_m: float = 0.5) -> np.ndarray:
    """``(S,)`` bool: samples (azimuth ``az``, horizontal distance ``d``, elevation tangent ``tan_el``, each
    ``(S,)``) hidden behind an occluding sample (``occluding (S,)``) that is nearer by ``margin_m`` along their
    ray and reaches above them. An occluding sample covers the azimuth of its ``ds_m`` wide patch and the
    elevation up to its top (``dz_m / 2`` above it): a depth buffer per azimuth bin of :data:`RAY_BIN`."""
    nb = int(round(2 * math.pi / RAY_BIN))
    bins = np.floor((az + math.pi) / RAY_BIN).astype(np.int64) % nb
    o = np.flatnonzero(occluding)
    if o.size == 0:
        return np.zeros(az.shape[0], bool)
    half = np.ceil(0.5 * ds_m / np.maximum(d[o], 1e-6) / RAY_BIN).astype(np.int64)
    rep = np.repeat(o, 2 * half + 1)
    offs = np.concatenate([np.arange(-h, h + 1) for h in half])
    ob = (bins[rep] + offs) % nb
    od, otop = d[rep], (tan_el[rep] * d[rep] + 0.5 * dz_m) / d[rep]
    order = np.lexsort((od, ob))
    ob, od, otop = ob[order], od[order], otop[order]
    # per bin, the highest occluder top among the occluders up to each distance (a running max that restarts per bin)
    span = float(otop.max() - otop.min()) + 1.0
    runmax = np.maximum.accumulate(otop + ob * span) - ob * span
    key = ob * 1e5 + od
    at = np.searchsorted(key, bins * 1e5 + d - margin_m, side="left") - 1
    ok = at >= 0
    ok[ok] &= ob[at[ok]] == bins[ok]
    hidden = np.zeros(az.shape[0], bool)
    hidden[ok] = runmax[at[ok]] > tan_el[ok]
    return hidden
