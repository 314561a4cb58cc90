"""SemanticKITTI object-centroid pairs: the paper's real-world dataset.

Pipeline (config: ``bench/conf/data/kitti_objects.yaml``):

1. pair selection from ``poses.txt`` alone (cheap): for each distance band
   (centred on 1.6, 11.3 and 24 m) every ``stride``-th frame pairs with the later
   frame within ``window`` frames whose distance is closest to the band's centre;
   the GeoTransformer protocol instead uses the DGR/Predator rule
   (:func:`dgr_pairs`, 10 m);
2. object extraction (:mod:`bench.data.objects`) of only the frames those pairs
   need, one cached centroid file per scan (keyed by the extraction config);
3. ground truth ``T_tgt_src = T_j_i`` from poses and ``Tr`` (src = the earlier
   scan i, tgt = the later scan j, the reference), optionally ICP-refined on the
   full scans (as GeoTransformer and Predator refine KITTI's poses; ``meta["gt"]``
   says which);
4. splits: ``protocol: paper`` = 60/20/20 over sequences 00, 02, 04, 06
   (``split: random`` pools the pairs and splits them seeded; ``split: frames``
   cuts each sequence's frames into contiguous 60/20/20 blocks so that no scan is
   in two splits); ``protocol: geotransformer`` = train 00-05, val 06-07,
   test 08-10 with the 10 m pair rule (variant ``kitti_objects@10``);
5. frame protocol (``frame``, ``perturb``, ``frame_protocol``;
   :func:`bench.data.centroid_pairs.frame_protocol`): ``sensor`` (default, realistic:
   both scans in their sensor frames) or ``aligned`` (the source moved into the target's
   frame through the poses, ground truth the identity), optionally with a bounded random
   perturbation of the source; a non-realistic protocol is named in the variant
   (``kitti_objects-paper@11.3``) and in ``meta["frame_protocol"]``;
6. ``object_points: n`` (0 / null, the default: off, and the cache keys as before): every object keeps
   ``n`` of its points relative to its centroid (:mod:`bench.data.object_points`), the nodes' object
   points ``PairSet.src_points`` / ``tgt_points`` (the contrastive encoder's input).
"""
from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..api import BenchError, InputError
from ..cache import cached, config_hash
from . import semantickitti as sk
from .centroid_pairs import (CentroidPair, frame_protocol, hash_cfg, make_pairset, object_points_of, reframe_all,
                             variant_name)
from .kitti_scans import icp_refine, progress as _progress, root_of, scan_objects
from .objects import LABEL_NAMES, ExtractConfig, Objects
from .options import builder_cfg
from .pair_rules import band_pairs, dgr_pairs, split_frames, split_random
from .pairset import Splits

__all__ = ["NAME", "SPLITS", "band_pairs", "build", "dgr_pairs", "icp_refine", "scan_objects", "select",
           "split_frames", "split_random"]

NAME = "kitti_objects"
SPLITS = ("train", "val", "test")


def select(cfg: dict[str, Any], root: Path) -> tuple[dict[str, dict[str, list]], dict[str, Any]]:
    """Pairs per variant and split, from poses alone: ``{variant: {split: [(seq, i, j, d)]}}``."""
    proto = cfg.get("protocol", "paper")
    geometry_only = bool(cfg.get("geometry_only", False))
    info: dict[str, Any] = {"protocol": proto, "sequences_used": [], "sequences_missing": []}
    if proto == "paper":
        seq_split = {s: None for s in cfg.get("sequences", ["00", "02", "04", "06"])}
    elif proto == "geotransformer":
        g = cfg.get("geotransformer", {})
        seq_split = {}
        for split in SPLITS:
            for s in g.get(split, {"train": ["00", "01", "02", "03", "04", "05"], "val": ["06", "07"],
                                    "test": ["08", "09", "10"]}[split]):
                seq_split[s] = split
    else:
        raise BenchError(f"data {NAME}: protocol must be 'paper' or 'geotransformer', got {proto!r}")

    found: dict[str, tuple[sk.Sequence, list[int], np.ndarray]] = {}
    for s in seq_split:
        s = f"{int(s):02d}"
        try:
            seq = sk.Sequence(root, s)
        except InputError:
            info["sequences_missing"].append(s)
            continue
        frames = seq.frames if geometry_only else [f for f in seq.frames if seq.has_labels(f)]
        pos = seq.positions(frames)  # a missing pose line fails here, naming poses.txt
        if len(frames) < 2:
            info["sequences_missing"].append(s)
            continue
        found[s] = (seq, frames, pos)
        info["sequences_used"].append(s)
        if proto == "geotransformer":  # a split pools only the sequences the protocol gives it
            info.setdefault("sequences_of_split", {}).setdefault(seq_split[s], []).append(s)
    if not found:
        raise BenchError(f"data {NAME}: none of the sequences {sorted(seq_split)} is usable under {root}"
                         + ("" if geometry_only else " with labels (try geometry_only: true)"))

    if proto == "paper":
        # a band set to null is dropped (a config merge cannot delete a key), as street_sim does
        bands = {str(k): v for k, v in cfg.get("bands", {"1.6": [1.0, 2.2], "11.3": [9.0, 13.6], "24": [21.0, 27.0]}).items()
                 if v is not None}
        if not bands:
            raise BenchError(f"data {NAME}.bands: every band is null; keep at least one")
        rule = lambda pos, lo, hi, c: band_pairs(pos, lo, hi, c, int(cfg.get("window", 200)), int(cfg.get("stride", 1)))
        variants = {b: (lo, hi, float(b)) for b, (lo, hi) in bands.items()}
    else:
        g = cfg.get("geotransformer", {})
        md = float(g.get("min_dist_m", 10.0))
        rule = lambda pos, lo, hi, c: dgr_pairs(pos, md, int(g.get("window", 100)))
        variants = {f"{md:g}": (0.0, md, md)}

    split_mode = cfg.get("split", "random")
    info["empty"] = {}
    out: dict[str, dict[str, list]] = {}
    for v, (lo, hi, c) in variants.items():
        per = {k: [] for k in SPLITS}
        pooled = []
        for s, (seq, frames, pos) in found.items():
            pairs = [(s, frames[a], frames[b], d) for a, b, d in rule(pos, lo, hi, c)]
            if proto == "geotransformer":
                per[seq_split[s]] += pairs
            elif split_mode == "frames":
                blocks = split_frames(frames)
                for p in pairs:
                    for k in SPLITS:
                        if p[1] in blocks[k] and p[2] in blocks[k]:
                            per[k].append(p)
            elif split_mode in ("random", "all"):
                pooled += pairs
            else:
                raise BenchError(f"data {NAME}: split must be 'random', 'frames' or 'all', got {split_mode!r}")
        if pooled and split_mode == "all":  # a set nothing is trained on: every pair tests
            per = {"train": [], "val": [], "test": pooled}
        elif pooled:
            idx = split_random(len(pooled), seed=int(cfg.get("split_seed", 0)))
            per = {k: [pooled[i] for i in idx[k]] for k in SPLITS}
        cap = cfg.get("max_pairs")
        if cap:
            per = {k: v_[: int(cap.get(k, len(v_)) if isinstance(cap, dict) else int(cap))] for k, v_ in per.items()}
        empty = [k for k in SPLITS if not per[k] and not (split_mode == "all" and k != "test")]
        if empty and split_mode == "all" and proto == "paper":  # a test set may lack a band: reported, not an error
            info["empty"][v] = (f"no pair {lo:g}-{hi:g} m apart in sequence(s) {', '.join(found)} under {root} "
                                "(split: all, a test set)")
        elif empty:
            n_pairs = sum(len(x) for x in per.values())
            raise BenchError(
                f"data {NAME}@{v}: split(s) {', '.join(empty)} are empty with the sequences found under {root} "
                f"(used {info['sequences_used']}, missing {info['sequences_missing']}; {n_pairs} pair(s) in this band); "
                + ("a copy this small can be a test set only: split: all tests every pair, and learned methods train "
                   "elsewhere with train_data=<dataset> (e.g. train_data=street_sim)" if proto == "paper"
                   else "the GeoTransformer protocol needs sequences 00-10"))
        out[v] = per
    info["_sequences"] = {s: v[0] for s, v in found.items()}
    return out, info


def build(cfg: dict[str, Any], seed: int, cache_dir: Path, progress: bool = True) -> dict[str, Splits]:
    """Variants ``kitti_objects@<band>`` (paper) or ``kitti_objects@10`` (geotransformer)."""
    cfg = builder_cfg(dict(cfg), NAME)
    root = root_of(cfg)
    cfg["root"] = str(root.resolve())
    proto = frame_protocol(cfg, NAME)  # checked before anything is read
    cache_dir = Path(cache_dir)
    per_sequence = bool(cfg.pop("per_sequence", False))  # subsets of the pooled variants: not in the cache key
    # v2: shuffled target nodes; v3: pairs per sequence and empty bands in the meta
    key = config_hash({"cfg": hash_cfg(cfg, proto), "seed": seed, "v": 3})
    data = cached(cache_dir / NAME / f"splits-{key}.pt", key, lambda: _build(cfg, seed, cache_dir, progress, key))
    out: dict[str, Splits] = {}
    for v, d in data.items():
        pooled = Splits(**{k: _from(d[k]) for k in SPLITS})
        out[variant_name(NAME, v, proto)] = pooled
        if per_sequence:
            for s in pooled.test.meta.get("sequences_used", []):
                out[sequence_variant(variant_name(NAME, v, proto), s)] = of_sequence(pooled, s)
    return out


def sequence_counts(pairs: list[CentroidPair], sequences: list[str]) -> dict[str, Any]:
    """Meta of a split: its pairs per sequence (ids ``SS/iiiiii-jjjjjj``), the sequences it pools over and those
    with none, so that a pooled number never averages over a sequence silently."""
    of = {s: [p for p in pairs if p.id.split("/", 1)[0] == s] for s in sequences}
    return {"pairs_per_sequence": {s: len(ps) for s, ps in of.items()}, "pooled_over": [s for s in sequences if of[s]],
            "sequences_without_pairs": [s for s in sequences if not of[s]],
            "sequence_stats": {s: {"mean_distance_m": float(np.mean([p.distance_m for p in ps])),
                                 "nodes_per_scan": float(np.mean([len(p.src) for p in ps] + [len(p.tgt) for p in ps]))}
                             for s, ps in of.items() if ps}}


def sequence_variant(variant: str, sequence: str) -> str:
    """``kitti_objects@1.6`` -> ``kitti_objects-seq00@1.6`` (``kitti_objects-paper-seq00@1.6`` under a protocol)."""
    base, _, band = variant.partition("@")
    return f"{base}-seq{sequence}@{band}"


def of_sequence(pooled: Splits, sequence: str) -> Splits:
    """The pairs of one sequence of a pooled variant (the same tensors, so the pooled number is their
    pair-weighted mean); all splits empty, with the reason in the meta, where its test split has none."""
    def part(ps, keep: bool):
        idx = [k for k, i in enumerate(ps.ids) if i.split("/", 1)[0] == sequence] if keep else []
        sub = ps.subset(torch.tensor(idx, dtype=torch.long))
        meta = {kk: vv for kk, vv in ps.meta.items() if kk not in ("empty", "sequence_stats")}
        meta.update(ps.meta.get("sequence_stats", {}).get(sequence, {"mean_distance_m": None, "nodes_per_scan": None}))
        meta.update(sequence=sequence, pairs_per_sequence={sequence: len(idx)}, pooled_over=[sequence] if idx else [],
                    sequences_without_pairs=[] if idx else [sequence])
        if not idx:
            meta["empty"] = (f"no {ps.meta.get('split', 'test')} pair of sequence {sequence} in band "
                             f"{ps.meta.get('band')} m")
        return replace(sub, meta=meta)

    has_test = any(i.split("/", 1)[0] == sequence for i in pooled.test.ids)
    return Splits(**{k: part(ps, has_test) for k, ps in pooled.items()})


def _from(d):
    from .pairset import PairSet

    return PairSet.from_dict(d)


def _build(cfg: dict[str, Any], seed: int, cache_dir: Path, progress: bool, key: str) -> dict[str, dict]:
    root = Path(cfg["root"])
    pairs, info = select(cfg, root)
    seqs: dict[str, sk.Sequence] = info.pop("_sequences")
    empty: dict[str, str] = info.pop("empty")
    geometry_only = bool(cfg.get("geometry_only", False))
    ecfg = ExtractConfig.from_dict(cfg.get("extract"))
    need = sorted({(s, f) for v in pairs.values() for ps in v.values() for (s, i, j, _) in ps for f in (i, j)})
    objs: dict[tuple[str, int], Objects] = {}
    t0 = time.perf_counter()
    n_points = object_points_of(cfg, NAME)
    for s, f in _progress(need, f"{NAME}: objects", progress):
        objs[(s, f)] = scan_objects(seqs[s], f, ecfg, geometry_only, cache_dir, n_points)
    info["scans"] = len(need)
    info["seconds_per_scan"] = (time.perf_counter() - t0) / max(1, len(need))  # cache hits included
    info["objects_per_scan"] = float(np.mean([len(o) for o in objs.values()])) if objs else 0.0
    counts: dict[str, int] = {}
    for o in objs.values():
        for c, k in zip(*np.unique(o.classes, return_counts=True)):
            name = "object" if c == 0 else LABEL_NAMES[int(c)]
            counts[name] = counts.get(name, 0) + int(k)
    info["class_counts"] = counts
    refine = bool(cfg.get("icp_refine", False))
    icp = cfg.get("icp", {})
    classes = ["object"] if geometry_only else list(cfg.get("classes", list(ecfg.rules)))
    fixed = cfg.get("fixed_nodes", {})
    n, mode = int(fixed.get("n", 64)), fixed.get("mode", "repeat")
    proto = frame_protocol(cfg, NAME)
    out = {}
    for v, per in pairs.items():
        out[v] = {}
        for k, ps in per.items():
            cps = []
            for s, i, j, d in ps:
                src, tgt = objs[(s, i)], objs[(s, j)]
                if len(src) == 0 or len(tgt) == 0:
                    continue
                T = seqs[s].T(j, i)  # maps the earlier scan i into the later (reference) scan j
                if refine:
                    T = cached(cache_dir / NAME / "icp" / s / f"{j:06d}_{i:06d}.pt", config_hash([icp, T.tolist()]),
                               lambda: torch.from_numpy(icp_refine(seqs[s], j, i, T, **icp))).numpy()
                cps.append(CentroidPair(src, tgt, np.asarray(T), f"{s}/{i:06d}-{j:06d}", d))
            cps = reframe_all(cps, proto, (seed, SPLITS.index(k), int(round(float(v) * 10)), 17))
            meta = {**proto.to_dict(), "dataset": NAME, "band": v, "split": k, "gt": "icp-refined" if refine else "poses.txt",
                    "simulated": False, "hash": key, "mode": "geometry-only" if geometry_only else "labelled",
                    "split_rule": cfg.get("split", "random") if info["protocol"] == "paper" else "sequences",
                    **{kk: vv for kk, vv in info.items()}}
            meta.update(sequence_counts(cps, info.get("sequences_of_split", {}).get(k, info["sequences_used"])))
            if not cps:
                meta["empty"] = ("split: all puts every pair in test" if meta["split_rule"] == "all" and k != "test"
                                 else empty.get(v) or f"no pair with objects in both scans ({len(ps)} selected)")
            split_seed = seed * 1000 + SPLITS.index(k)
            out[v][k] = make_pairset(cps, classes, n, mode, split_seed, meta).to_dict()
    return out

