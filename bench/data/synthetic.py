"""The paper's synthetic dataset: random clouds and random rigid transforms of them.

Source: ``num_points`` points uniform in ``[-extent, extent]^3`` (paper: 40 m).
Target: the source moved by a random ``T_tgt_src`` (rotation uniform on SO(3), or
bounded by ``rotation_max_deg``; translation uniform in a ball of
``translation_max_m``), then optionally Gaussian noise, a fraction of outliers
(replaced by fresh uniform points) and partial overlap (each cloud keeps the points
on one side of its own random plane so that about ``overlap`` of it is shared).
Node counts are fixed (``fixed_nodes``) by random repetition or by masking, and the
target's points are shuffled, so that node order says nothing about correspondences.
Ground-truth correspondences follow the paper: move the source by ``T_gt`` and take
nearest neighbours in ``direction``. Splits are cached on disk by a hash of the config.
``object_points: n`` (0 / null, the default: off) gives every node an object (:func:`with_object_points`).
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import torch

from .. import geometry as G
from ..api import BenchError
from ..cache import cached, config_hash
from .options import builder_cfg
from .pairset import PairSet, Splits

DEFAULTS: dict[str, Any] = {
    "num_points": 64,
    "extent_m": 40.0,
    "rotation_max_deg": 45.0,  # None: uniform on SO(3)
    "translation_max_m": 10.0,
    "noise_std_m": 0.0,
    "outlier_fraction": 0.0,
    "overlap": 1.0,
    "fixed_nodes": {"mode": "repeat"},  # repeat | mask (size = num_points)
    "direction": "tgt_to_src",
    "sizes": {"train": 1000, "val": 64, "test": 64},
}

_SPLIT_SEED_OFFSET = {"train": 0, "val": 1_000_003, "test": 2_000_029}

#: named protocols (``protocol: <name>``): ``paper`` is the range closest to the paper's synthetic
#: teacher rows found by ``experiment=calibration`` (reports/calibration.md): rotations up to
#: 35 deg and 90 % overlap (a random plane crop of each cloud); null keeps the keys as written
PROTOCOLS: dict[str, dict[str, float]] = {"paper": {"rotation_max_deg": 35.0, "overlap": 0.9}}


def _check(cfg: dict[str, Any]) -> None:
    n = cfg["num_points"]
    if not isinstance(n, int) or n < 3:
        raise BenchError(f"data synthetic: num_points must be an integer >= 3, got {n!r}")
    if not 0.0 < float(cfg["overlap"]) <= 1.0:
        raise BenchError(f"data synthetic: overlap must be in (0, 1], got {cfg['overlap']!r}")
    if not 0.0 <= float(cfg["outlier_fraction"]) < 1.0:
        raise BenchError(f"data synthetic: outlier_fraction must be in [0, 1), got {cfg['outlier_fraction']!r}")
    if cfg["fixed_nodes"].get("mode") not in ("repeat", "mask"):
        raise BenchError(f"data synthetic: fixed_nodes.mode must be 'repeat' or 'mask', got {cfg['fixed_nodes'].get('mode')!r}")
    for k in ("train", "val", "test"):
        if int(cfg["sizes"].get(k, 0)) < 1:
            raise BenchError(f"data synthetic: sizes.{k} must be >= 1")


def _crop(x: torch.Tensor, keep: float, g: torch.Generator) -> torch.Tensor:
    """Indices of the points of ``x (N, 3)`` on the far side of a random plane that
    keeps a fraction ``keep`` of them (at least 3)."""
    if keep >= 1.0:
        return torch.arange(x.shape[0])
    normal = torch.randn(3, generator=g, dtype=x.dtype)
    normal = normal / normal.norm()
    proj = x @ normal
    k = max(3, int(round(keep * x.shape[0])))
    return proj.argsort(descending=True)[:k].sort().values


def _fix(x: torch.Tensor, n: int, mode: str, g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Pad/trim ``x (K, 3)`` to ``n`` nodes. Returns points ``(n, 3)``, mask ``(n,)`` and
    the source index of every node ``(n,)``."""
    K = x.shape[0]
    if K >= n:
        idx = torch.randperm(K, generator=g)[:n].sort().values
        return x[idx], torch.ones(n, dtype=torch.bool), idx
    if mode == "repeat":
        extra = torch.randint(0, K, (n - K,), generator=g)
        idx = torch.cat([torch.arange(K), extra])
        return x[idx], torch.ones(n, dtype=torch.bool), idx
    pts = torch.zeros(n, 3, dtype=x.dtype)
    pts[:K] = x
    mask = torch.zeros(n, dtype=torch.bool)
    mask[:K] = True
    idx = torch.cat([torch.arange(K), torch.zeros(n - K, dtype=torch.long)])
    return pts, mask, idx


def make_split(cfg: dict[str, Any], size: int, seed: int, name: str = "split") -> PairSet:
    """``size`` pairs from ``cfg`` with a private generator seeded by ``seed``."""
    g = torch.Generator().manual_seed(int(seed))
    n, ext = int(cfg["num_points"]), float(cfg["extent_m"])
    dtype = torch.float32
    rot = cfg["rotation_max_deg"]
    R = G.random_rotation(size, None if rot is None else float(rot), generator=g, dtype=torch.float64)
    direction = torch.randn(size, 3, generator=g, dtype=torch.float64)
    direction = direction / direction.norm(dim=-1, keepdim=True)
    radius = float(cfg["translation_max_m"]) * torch.rand(size, generator=g, dtype=torch.float64).pow(1.0 / 3.0)
    T = G.make_transform(R, direction * radius[:, None])
    srcs, tgts, sms, tms = [], [], [], []
    mode = cfg["fixed_nodes"].get("mode", "repeat")
    overlap = float(cfg["overlap"])
    keep = (1.0 + overlap) / 2.0  # two independent half-space crops sharing ~overlap
    for p in range(size):
        base = (torch.rand(n, 3, generator=g, dtype=torch.float64) * 2 - 1) * ext
        moved = G.apply_transform(T[p : p + 1], base[None])[0]
        if cfg["noise_std_m"]:
            moved = moved + float(cfg["noise_std_m"]) * torch.randn(moved.shape, generator=g, dtype=torch.float64)
        if cfg["outlier_fraction"]:
            k = int(round(float(cfg["outlier_fraction"]) * n))
            which = torch.randperm(n, generator=g)[:k]
            fresh = (torch.rand(k, 3, generator=g, dtype=torch.float64) * 2 - 1) * ext
            moved[which] = G.apply_transform(T[p : p + 1], fresh[None])[0]
        s_keep = _crop(base, keep, g)
        t_keep = _crop(base, keep, g)  # crop in the source frame, so the overlap is geometric
        s, sm, _ = _fix(base[s_keep], n, mode, g)
        t, tm, _ = _fix(moved[t_keep], n, mode, g)
        order = torch.randperm(n, generator=g)  # target order carries no hint of the correspondences
        t, tm = t[order], tm[order]
        srcs.append(s), tgts.append(t), sms.append(sm), tms.append(tm)
    src = torch.stack(srcs).to(dtype)
    tgt = torch.stack(tgts).to(dtype)
    src_mask, tgt_mask = torch.stack(sms), torch.stack(tms)
    T_gt = T.to(dtype)
    _, _, adj = G.correspondences(G.apply_transform(T_gt, src), tgt, src_mask, tgt_mask, cfg["direction"])
    return PairSet(
        src=src, tgt=tgt, src_mask=src_mask, tgt_mask=tgt_mask, T_gt=T_gt, adj_gt=adj,
        ids=tuple(f"synthetic/{name}/{i:05d}" for i in range(size)),
        meta={"dataset": "synthetic", "split": name, "simulated": True, "direction": cfg["direction"]},
    )


def with_object_points(ps: PairSet, n: int, seed: tuple[int, ...]) -> PairSet:
    """``ps`` with ``n`` object points a node: every source node an object of a random class
    (:func:`bench.data.shapes.make_shape` on a :func:`~bench.data.shapes.prior_footprint`), seen from a random side
    (its surface points facing a random horizontal view), 1 cm jitter, sub-sampled and centred on their mean; each
    target node the object of its ground-truth source (``adj_gt``), turned by ``T_gt`` and seen again (another
    view within 30 deg, fresh jitter and sub-sample). Drawn from a generator of its own (the pairs stay the same)."""
    import numpy as np

    from .object_points import sample_object_points
    from .shapes import make_shape, prior_footprint
    from .street_world import CLASSES

    rng = np.random.default_rng([*seed, 31])
    P, N, M = len(ps), ps.num_src, ps.num_tgt
    R = ps.T_gt[:, :3, :3].double().numpy()
    src_pts, tgt_pts = np.zeros((P, N, n, 3), np.float32), np.zeros((P, M, n, 3), np.float32)

    def view(shape, yaw: float, Rot: np.ndarray) -> np.ndarray:
        look = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        facing = shape.two_sided | (shape.normals @ look > 0)
        p = shape.points[facing] if facing.any() else shape.points
        p = (p + rng.normal(0, 0.01, p.shape)) @ Rot.T
        lab = np.zeros(len(p), np.int64)
        return sample_object_points(p, lab, p.mean(0, keepdims=True), n, seed=int(rng.integers(2 ** 31)))[0]

    for k in range(P):
        shapes, yaws = [], rng.uniform(0, 2 * np.pi, N)
        for i in range(N):
            cls = CLASSES[int(rng.integers(len(CLASSES)))]
            shapes.append(make_shape(cls, prior_footprint(cls, rng), rng))
            if ps.src_mask[k, i]:
                src_pts[k, i] = view(shapes[i], yaws[i], np.eye(3))
        if ps.adj_gt is None:
            continue
        partner = ps.adj_gt[k].double().argmax(0).numpy()  # each target's ground-truth source
        for j in np.flatnonzero(ps.tgt_mask[k].numpy()):
            i = int(partner[j])
            tgt_pts[k, j] = view(shapes[i], yaws[i] + rng.uniform(-1, 1) * np.pi / 6, R[k])
    meta = dict(ps.meta, object_points=int(n))
    return replace(ps, src_points=torch.as_tensor(src_pts), tgt_points=torch.as_tensor(tgt_pts), meta=meta)


def build(cfg: dict[str, Any], seed: int, cache_dir: Path, progress: bool = True) -> dict[str, Splits]:
    """The ``synthetic`` dataset: one variant, three splits, cached by config hash."""
    cfg = builder_cfg(cfg, "synthetic")
    full = {**DEFAULTS, **{k: v for k, v in cfg.items() if k in DEFAULTS}}
    full["fixed_nodes"] = {**DEFAULTS["fixed_nodes"], **(cfg.get("fixed_nodes") or {})}
    full["sizes"] = {**DEFAULTS["sizes"], **(cfg.get("sizes") or {})}
    unknown = set(cfg) - set(DEFAULTS) - {"name", "protocol", "object_points"}
    if unknown:
        raise BenchError(f"data synthetic: unknown config key(s) {sorted(unknown)}; known: {sorted(DEFAULTS)}, protocol, "
                         "object_points")
    proto = cfg.get("protocol")
    if proto is not None:  # applied to the keys, so the cache key is that of the same keys written out
        if proto not in PROTOCOLS:
            raise BenchError(f"data synthetic: protocol must be one of {', '.join(PROTOCOLS)} or null, got {proto!r}")
        for k, v in PROTOCOLS[proto].items():
            if full[k] != DEFAULTS[k]:
                raise BenchError(f"data synthetic: protocol: {proto} sets {k} itself ({v:g}); leave {k} at its "
                                 f"default ({DEFAULTS[k]:g}) or set protocol: null")
            full[k] = v
    _check(full)
    n_points = cfg.get("object_points") or 0
    if isinstance(n_points, bool) or not isinstance(n_points, int) or n_points < 0:
        raise BenchError(f"data synthetic: object_points must be a whole number of points per node (0 or null: off), "
                         f"got {n_points!r}")
    # object points only where on: the key (and the pairs) as before the option existed
    key = config_hash({"cfg": full, "seed": int(seed), "v": 2, **({"object_points": n_points} if n_points else {})})
    path = Path(cache_dir) / "synthetic" / f"{key}.pt"

    def make() -> dict[str, Any]:
        from tqdm.auto import tqdm

        out = {}
        for split in tqdm(("train", "val", "test"), desc="synthetic pairs", disable=not progress, leave=False):
            ps = make_split(full, int(full["sizes"][split]), int(seed) * 7919 + _SPLIT_SEED_OFFSET[split], split)
            if n_points:
                ps = with_object_points(ps, n_points, (int(seed), _SPLIT_SEED_OFFSET[split]))
            out[split] = ps.to_dict()
        return out

    payload = cached(path, key, make)
    splits = {k: PairSet.from_dict(v) for k, v in payload.items()}
    for ps in splits.values():
        ps.meta.update({"hash": key, "cache_path": str(path)})
        if proto is not None:
            ps.meta.update({"protocol": proto, "description": f"synthetic, protocol {proto}: rotations <= "
                            f"{full['rotation_max_deg']:g} deg, overlap {full['overlap']:g}"})
    return {"synthetic" if proto is None else f"synthetic-{proto}": Splits(**splits)}
