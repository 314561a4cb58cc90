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

Profiles (``profile``): ``legacy`` (the default) is the generator above
(:mod:`bench.data.street_world`), unchanged (same pairs for a seed, same cache key as
before profiles existed). The calibrated ones (:mod:`bench.data.street_profiles`):
``kitti00``, calibrated on SemanticKITTI sequence 00's geometry-only objects with
``bench data stats`` (objects per scan, centroid spacing and height, per-band relative
motion; ``reports/calibration.md`` section 4), and ``semantic4``, fitted to the semantic
objects of the four sequences 00, 02, 04, 06 (class mix, density, heights, the objects a
scan shares with its partner per band; ``reports/data_semantickitti_paper.md``). Their
variants are ``street_sim-<profile>@1.6`` etc. and their meta carries ``profile``.

``object_points: n`` (0 / null, the default: off, and the cache key as before): every observed object also
keeps ``n`` points of its class's surface as the scan sees it (:mod:`bench.data.street_points`), drawn from
generators of their own, so that the pairs are those without them.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..api import BenchError
from ..cache import cached, config_hash
from . import street_profiles, street_world
from .centroid_pairs import (CentroidPair, frame_protocol, hash_cfg, make_pairset, object_points_of, reframe_all,
                             variant_name)
from .options import builder_cfg
from .pair_rules import band_pairs, dgr_pairs
from .pairset import PairSet, Splits
from .street_points import StreetPoints
from .street_profiles import KITTI00, SEMANTIC4
from .street_world import CLASSES, NOISE, SENSOR_HEIGHT_M, World, make_world, observe

__all__ = ["CLASSES", "KITTI00", "NOISE", "PROFILES", "SEMANTIC4", "SENSOR_HEIGHT_M", "World", "build", "cache_key",
           "make_world", "observe", "profile_name"]

NAME = "street_sim"
SPLITS = ("train", "val", "test")

#: profile -> its knobs (None: the legacy generator, which has none) and what it was calibrated on
PROFILES: dict[str, tuple[dict[str, Any] | None, str]] = {
    "legacy": (None, ""),
    "kitti00": (KITTI00, "calibrated on SemanticKITTI 00"),
    "semantic4": (SEMANTIC4, "fitted to the semantic objects of SemanticKITTI 00, 02, 04, 06"),
}


def profile_name(cfg: dict[str, Any]) -> str:
    """The ``profile`` of a config (default ``legacy``: the generator as it always was), checked."""
    prof = cfg.get("profile", "legacy")
    if prof is None:
        prof = "legacy"
    if prof not in PROFILES:
        raise BenchError(f"data {NAME}: profile must be one of {', '.join(PROFILES)}, got {prof!r}")
    return prof


def _split_pairs(cfg: dict[str, Any], seed: int, split: str, size: int, band: tuple[float, float, float]) -> list[CentroidPair]:
    lo, hi, centre = band
    knobs = PROFILES[profile_name(cfg)][0]
    if knobs is None:
        world_fn, observe_fn = street_world.make_world, street_world.observe
    else:
        def world_fn(rng, length, width, spacing):
            return street_profiles.make_world(rng, length, width, spacing, knobs)

        def observe_fn(world, frame, rng, range_m, miss, points=None):
            return street_profiles.observe(world, frame, rng, range_m, miss, knobs, points)
    n_points = object_points_of(cfg, NAME)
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
        range_m = float(cfg.get("range_m", 50.0))
        seen = (StreetPoints(world, n_points, (seed, SPLITS.index(split), int(centre * 10), streets), range_m).seen
                if n_points else None)  # its own generator: the pairs are the same with points on or off
        for k in take:
            i, j, d = cand[k]
            src = observe_fn(world, i, rng, range_m, float(cfg.get("miss_prob", 0.1)), points=seen)
            tgt = observe_fn(world, j, rng, range_m, float(cfg.get("miss_prob", 0.1)), points=seen)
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
        hcfg["profile"] = {"name": prof, "knobs": PROFILES[prof][0]}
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
                    meta["description"] = f"street_sim profile {prof} ({PROFILES[prof][1]}); " + meta["description"]
                out[b][k] = make_pairset(ps, classes, n, mode, seed * 1000 + SPLITS.index(k), meta).to_dict()
        return out

    data = cached(Path(cache_dir) / NAME / f"splits-{key}.pt", key, make)
    return {variant_name(dataset, b, fproto): Splits(**{k: PairSet.from_dict(d[k]) for k in SPLITS}) for b, d in data.items()}
