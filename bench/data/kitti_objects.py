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
   (``kitti_objects-paper@11.3``) and in ``meta["frame_protocol"]``.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..api import BenchError, InputError
from ..cache import cached, config_hash
from . import semantickitti as sk
from .centroid_pairs import CentroidPair, frame_protocol, hash_cfg, make_pairset, reframe_all, variant_name
from .objects import LABEL_NAMES, ExtractConfig, Objects, extract
from .options import builder_cfg
from .pairset import Splits

NAME = "kitti_objects"
SPLITS = ("train", "val", "test")


# ----------------------------------------------------------------------------- pair rules (pure)


def band_pairs(positions: np.ndarray, lo: float, hi: float, centre: float, window: int = 200,
               stride: int = 1) -> list[tuple[int, int, float]]:
    """Pairs ``(a, b, distance_m)`` of row indices into ``positions (F, 3)``, ``a < b``:
    for every ``stride``-th ``a`` the ``b`` in ``(a, a + window]`` with ``lo <= d <= hi``
    closest to ``centre`` (none if no frame falls in the band)."""
    F = positions.shape[0]
    out = []
    for a in range(0, F, stride):
        b = np.arange(a + 1, min(F, a + window + 1))
        if b.size == 0:
            continue
        d = np.linalg.norm(positions[b] - positions[a], axis=1)
        ok = (d >= lo) & (d <= hi)
        if ok.any():
            k = np.flatnonzero(ok)[np.argmin(np.abs(d[ok] - centre))]
            out.append((a, int(b[k]), float(d[k])))
    return out


def dgr_pairs(positions: np.ndarray, min_dist: float = 10.0, window: int = 100) -> list[tuple[int, int, float]]:
    """The DGR / FCGF / Predator / GeoTransformer KITTI pair rule on ``positions (F, 3)``:
    from the current frame, the last frame still within ``min_dist`` (the frame before
    the first one farther than it, looking ``window`` frames ahead) is its partner; the
    next search starts after the partner. On the full odometry set: 1358 / 180 / 555."""
    F = positions.shape[0]
    out = []
    cur = 0
    while cur < F:
        ahead = positions[cur:cur + window]
        far = np.flatnonzero(np.linalg.norm(ahead - positions[cur], axis=1) > min_dist)
        if far.size == 0:
            cur += 1
            continue
        nxt = cur + int(far[0]) - 1
        if nxt > cur:
            out.append((cur, nxt, float(np.linalg.norm(positions[nxt] - positions[cur]))))
        cur = nxt + 1
    return out


def split_random(n: int, fractions=(0.6, 0.2, 0.2), seed: int = 0) -> dict[str, np.ndarray]:
    """Seeded 60/20/20 split of ``n`` items: indices per split."""
    perm = np.random.default_rng(seed).permutation(n)
    a = int(round(fractions[0] * n))
    b = a + int(round(fractions[1] * n))
    return {"train": np.sort(perm[:a]), "val": np.sort(perm[a:b]), "test": np.sort(perm[b:])}


def split_frames(frames: list[int], fractions=(0.6, 0.2, 0.2)) -> dict[str, set[int]]:
    """Contiguous blocks of a sequence's frames: the first 60 % train, next 20 % val, rest test."""
    n = len(frames)
    a = int(round(fractions[0] * n))
    b = a + int(round(fractions[1] * n))
    return {"train": set(frames[:a]), "val": set(frames[a:b]), "test": set(frames[b:])}


# ----------------------------------------------------------------------------- I/O edge


def _root(cfg: dict[str, Any]) -> Path:
    root = cfg.get("root")
    how = (f"set it with the override kitti_root=PATH (e.g. `bench run datasets=[{NAME}] kitti_root=/data/semantickitti`)"
           " or `bench data kitti --root PATH`")
    if not root:
        raise BenchError(f"data {NAME}: no SemanticKITTI root given; {how}")
    root = Path(root).expanduser()
    if not (root / "sequences").is_dir():
        raise BenchError(f"data {NAME}: {root} has no sequences/ folder (not a SemanticKITTI root); {how}")
    return root


def scan_objects(seq: sk.Sequence, frame: int, ecfg: ExtractConfig, geometry_only: bool,
                 cache_dir: Path | None) -> Objects:
    """Objects of one scan, through a per-scan cache file keyed by the extraction config."""
    def run() -> dict:
        scan = seq.read(frame, labels=not geometry_only)
        if not geometry_only and scan.labels is None:
            raise InputError(f"{seq.label_path(frame)}: label file not found (use geometry-only mode for unlabelled scans)")
        o = extract(scan.points, scan.labels, ecfg, geometry_only, scan.instances)
        return {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in o.to_dict().items()}

    if cache_dir is None:
        d = run()
    else:
        ekey = config_hash({"extract": ecfg.to_dict(), "geometry_only": geometry_only})
        size = seq.bin_path(frame).stat().st_size
        path = cache_dir / NAME / f"objects-{ekey}" / seq.sequence / f"{frame:06d}.pt"
        d = cached(path, f"{ekey}:{size}", run)
    return Objects(d["centroids"].numpy(), d["classes"].numpy(), d["counts"].numpy())


def icp_refine(seq: sk.Sequence, i: int, j: int, T_i_j: np.ndarray, voxel_m: float = 0.3,
               max_dist_m: float = 1.0) -> np.ndarray:
    """``T_i_j`` refined by Open3D point-to-point ICP on the two full scans (voxelised)."""
    import open3d as o3d

    def cloud(f):
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(seq.read(f, labels=False).points[:, :3].astype(np.float64)))
        return pc.voxel_down_sample(voxel_m)

    res = o3d.pipelines.registration.registration_icp(
        cloud(j), cloud(i), max_dist_m, T_i_j, o3d.pipelines.registration.TransformationEstimationPointToPoint(),
        o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=60))
    return np.asarray(res.transformation)


def _progress(items, desc: str, enabled: bool):
    if not enabled:
        return items
    from tqdm import tqdm

    return tqdm(items, desc=desc, unit="scan", file=sys.stderr, dynamic_ncols=True)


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
        if empty:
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
    root = _root(cfg)
    cfg["root"] = str(root.resolve())
    proto = frame_protocol(cfg, NAME)  # checked before anything is read
    cache_dir = Path(cache_dir)
    key = config_hash({"cfg": hash_cfg(cfg, proto), "seed": seed, "v": 2})  # v2: shuffled target nodes
    return {variant_name(NAME, v, proto): Splits(**{k: _from(d[k]) for k in SPLITS}) for v, d in
            cached(cache_dir / NAME / f"splits-{key}.pt", key, lambda: _build(cfg, seed, cache_dir, progress, key)).items()}


def _from(d):
    from .pairset import PairSet

    return PairSet.from_dict(d)


def _build(cfg: dict[str, Any], seed: int, cache_dir: Path, progress: bool, key: str) -> dict[str, dict]:
    root = Path(cfg["root"])
    pairs, info = select(cfg, root)
    seqs: dict[str, sk.Sequence] = info.pop("_sequences")
    geometry_only = bool(cfg.get("geometry_only", False))
    ecfg = ExtractConfig.from_dict(cfg.get("extract"))
    need = sorted({(s, f) for v in pairs.values() for ps in v.values() for (s, i, j, _) in ps for f in (i, j)})
    objs: dict[tuple[str, int], Objects] = {}
    t0 = time.perf_counter()
    for s, f in _progress(need, f"{NAME}: objects", progress):
        objs[(s, f)] = scan_objects(seqs[s], f, ecfg, geometry_only, cache_dir)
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
            split_seed = seed * 1000 + SPLITS.index(k)
            out[v][k] = make_pairset(cps, classes, n, mode, split_seed, meta).to_dict()
    return out

