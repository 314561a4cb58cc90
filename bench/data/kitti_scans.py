"""The file side of ``kitti_objects``: the root, one scan's objects through the per-scan cache,
ICP refinement of a pose on the full scans, and every labelled scan's objects (``bench data stats``)."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..api import BenchError, InputError
from ..cache import cached, config_hash
from . import semantickitti as sk
from .objects import ExtractConfig, Objects, extract

NAME = "kitti_objects"


def root_of(cfg: dict[str, Any]) -> Path:
    """The SemanticKITTI root of a config (the folder holding ``sequences/``), checked."""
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
                 cache_dir: Path | None, object_points: int = 0) -> Objects:
    """Objects of one scan, through a per-scan cache file keyed by the extraction config (and the object
    points kept per object, where any are: the key is what it was without them)."""
    def run() -> dict:
        scan = seq.read(frame, labels=not geometry_only)
        if not geometry_only and scan.labels is None:
            raise InputError(f"{seq.label_path(frame)}: label file not found (use geometry-only mode for unlabelled scans)")
        o = extract(scan.points, scan.labels, ecfg, geometry_only, scan.instances, object_points)
        return {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in o.to_dict().items()}

    if cache_dir is None:
        d = run()
    else:
        what = {"extract": ecfg.to_dict(), "geometry_only": geometry_only}
        if object_points > 0:
            what["object_points"] = int(object_points)
        ekey = config_hash(what)
        size = seq.bin_path(frame).stat().st_size
        path = cache_dir / NAME / f"objects-{ekey}" / seq.sequence / f"{frame:06d}.pt"
        d = cached(path, f"{ekey}:{size}", run)
    pts = d.get("points")
    return Objects(d["centroids"].numpy(), d["classes"].numpy(), d["counts"].numpy(),
                   None if pts is None else pts.numpy())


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


def progress(items, desc: str, enabled: bool):
    if not enabled:
        return items
    from tqdm import tqdm

    return tqdm(items, desc=desc, unit="scan", file=sys.stderr, dynamic_ncols=True)


def sequence_objects(cfg: dict[str, Any], cache_dir: Path | None) -> dict[str, list[Objects]]:
    """Every ``stride``-th scan's objects per sequence of ``cfg["sequences"]`` (labelled scans; every scan in
    geometry-only mode), through the per-scan cache: what ``bench data stats`` describes scan by scan, pairs or
    not (the paper preset's stride 1 reads every scan; on a full copy the quick preset's 5 reads a fifth); with
    ``object_points``, each object's points too."""
    root = root_of(cfg)
    geometry_only = bool(cfg.get("geometry_only", False))
    ecfg = ExtractConfig.from_dict(cfg.get("extract"))
    out: dict[str, list[Objects]] = {}
    for s in cfg.get("sequences", ["00", "02", "04", "06"]):
        try:
            seq = sk.Sequence(root, f"{int(s):02d}")
        except InputError:
            continue
        frames = seq.frames if geometry_only else [f for f in seq.frames if seq.has_labels(f)]
        frames = frames[:: max(1, int(cfg.get("stride", 1)))]
        out[seq.sequence] = [scan_objects(seq, f, ecfg, geometry_only, cache_dir, int(cfg.get("object_points") or 0))
                             for f in frames]
    return out
