"""The teachers: P2P, point-to-plane and Generalised ICP, batched, recording the hint
trajectory of the paper's Algorithm 2 (step layout: ``bench.icp.hints``).

``run_icp(batch, cfg)`` runs every pair of a padded batch in lock-step: one ICP
iteration is one nearest-neighbour search (phase 1) and one transform estimate plus
error (phase 2) for all pairs at once; a pair that has stopped is frozen (identity
steps) while the others go on. Internally float64; outputs in the input's dtype, on
its device. On CPU, P2P and point-to-plane under the P2/P12 hints run instead as one
compiled loop per pair (``bench._numba_kernels.run``: the same steps, equal to this code
to rounding, several times faster than torch's many tiny batched ops). Deterministic (no random numbers; ties in the nearest-neighbour search go
to the lowest index).

Algorithms (phase 2), with the correspondences seen as query -> reference pairs
(``tgt_to_src``: each target point queries the moved source; ``src_to_tgt``: each
source point queries the target, as Open3D does):

* ``p2p_icp``: Procrustes (SVD, ``bench.geometry.procrustes``); error = sum of squared
  distances.
* ``p2l_icp``: linearised point-to-plane least squares (Open3D's estimator). The plane
  is the **reference** point's: with the paper's ``tgt_to_src`` the normals are the
  source's (the paper: "the tangent plane of the corresponding transformed point in
  P_m"), rotated with the source as it moves; with ``src_to_tgt`` they are the
  target's (Open3D). Normals: ``bench.geometry.normals`` with ``k_normals`` neighbours,
  computed once on the input clouds (fallback for a degenerate neighbourhood: +z).
  Error = sum of squared point-to-plane distances.
  *Stability fallback* (``p2l_stability``, ``TeacherConfig`` default None = Open3D's behaviour; the ``p2l_icp`` method and the NAR-P2L hints set 100): a pair
  whose reference cloud is geometrically unstable under point-to-plane (Gelfand et al.
  2003, "Geometrically stable sampling for the ICP algorithm": the condition number of
  the 6x6 point-to-plane covariance ``sum [p x n; n][p x n; n]^T`` of the reference points
  ``p`` (centred, scaled to unit RMS radius) and their normals ``n`` is over
  ``p2l_stability``) runs as point-to-point ICP instead (its steps are Procrustes steps,
  its error the point-to-point error; ``Trajectory.meta["p2p_fallback"]`` lists it).
  Object centroids of a street all lie near one plane, so their normals are nearly all
  vertical (99 % with |n_z| > 0.9 on street_sim): x, y and yaw are unconstrained, the
  normal equations are near-singular without being exactly singular, and the solve
  takes steps of tens of metres to 1e9 m (Open3D's estimator does the same). On those
  clouds the condition number (:func:`p2l_condition`) is 80-12,000 (median ~1000;
  street_sim and the real scans of sequence 00); on 64 points uniform in a cube 4-42
  (256 points: 4-7), so ``p2l_stability: 100`` leaves dense-cloud runs as they were
  (equal to Open3D) and takes the fallback on ~97 % of centroid pairs (the few under 100
  still diverge less often). Small or nearly flat clouds (32 random points: up to ~300)
  are less stable too, and fall back where they are.
* ``g_icp``: one Gauss-Newton step on SE(3) per iteration, exactly Open3D's
  ``TransformationEstimationForGeneralizedICP``; covariances
  ``bench.geometry.regularized_covariances`` (eigenvalues -> ``(eps, 1, 1)``, Segal et
  al., Open3D), the source's moved with the source. Error = sum of the Mahalanobis
  distances ``d^T (C_j + R C_i R^T)^-1 d``.

For the linearised solvers the query side is the one moved in the solve (Open3D's
source); with ``tgt_to_src`` that is the target, and the source's step is the inverse
of the solved motion. This is exactly Open3D run with source and target swapped.

Termination (Algorithm 2 line 3/9): stop after the iteration whose error is
``<= tolerance`` or the ``max_iterations``-th iteration. Degenerate steps (a
rank-deficient Procrustes or normal-equation system: all correspondences onto one
point, collinear sets, a flat set under point-to-plane) are guarded (Procrustes keeps
a proper rotation; the linear solvers take the identity, as Open3D does), never NaN,
and flagged in ``Trajectory.degenerate`` / ``degenerate_h``.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import torch

from ..api import InputError, PairBatch
from ..geometry import (
    apply_transform,
    dot3,
    gather_points,
    identity,
    invert,
    nearest_neighbor,
    normals,
    regularized_covariances,
)
from . import steps
from .hints import HINT_CONFIGS, steps_per_iteration
from .specs import RECORDED, recorder_layout
from .trajectory import DIRECTIONS, Trajectory, concat

Tensor = torch.Tensor

ALGORITHMS = ("p2p_icp", "p2l_icp", "g_icp")


@dataclass(frozen=True)
class TeacherConfig:
    """Settings of a teacher run (hashed into the trajectory cache key).

    Attributes:
        algorithm: one of :data:`ALGORITHMS`.
        max_iterations: ``T_max``, ICP iterations at most.
        tolerance: stop once ``error <= tolerance`` (the paper's maximum tolerance 1e-10).
        direction: ``"tgt_to_src"`` (paper) or ``"src_to_tgt"`` (Open3D), for the teacher's
            and the ground-truth correspondences alike.
        hints: ``"P2" | "P12" | "P1I" | "P1I2"`` (see ``bench.icp.hints``).
        gt_optimisation: require ``T_gt`` and record ``GetGT``'s outputs.
        k_normals: neighbours for normals (p2l) and covariances (g_icp).
        gicp_epsilon: the GICP covariance regulariser.
        p1i_chunks: phase-1 sub-steps per iteration under P1I / P1I2.
        max_correspondence_distance: metres; correspondences longer than this get zero
            weight in phase 2 and in the error (they stay in ``corr``). None: no cut-off
            (the paper's).
        relative_tolerance: also stop once the error changed by at most this fraction in
            an iteration (Open3D's relative criterion; the teachers use it for scans only).
            None: off (the paper's).
        p2l_stability: point-to-plane only: the largest condition number of the reference
            cloud's point-to-plane covariance (:func:`p2l_condition`) for which a pair runs
            as point-to-plane; less stable pairs run as point-to-point. None: off (every
            pair point-to-plane, as Open3D). 100 separates dense clouds (64 random points:
            <= 42) from object centroids (median ~1000).
    """

    algorithm: str = "p2p_icp"
    max_iterations: int = 30
    tolerance: float = 1e-10
    direction: str = "tgt_to_src"
    hints: str = "P12"
    gt_optimisation: bool = False
    k_normals: int = 20
    gicp_epsilon: float = 1e-3
    p1i_chunks: int = 4
    max_correspondence_distance: float | None = None
    relative_tolerance: float | None = None
    p2l_stability: float | None = None

    def to_dict(self) -> dict:
        out = asdict(self)
        for k in ("relative_tolerance", "p2l_stability"):
            if out[k] is None:  # off: the config (and its cache key) as before the option existed
                out.pop(k)
        return out

    def __post_init__(self) -> None:
        from ..api import BenchError

        if self.algorithm not in ALGORITHMS:
            raise BenchError(f"TeacherConfig.algorithm must be one of {ALGORITHMS}, got {self.algorithm!r}")
        if self.direction not in DIRECTIONS:
            raise BenchError(f"TeacherConfig.direction must be one of {DIRECTIONS}, got {self.direction!r}")
        if self.hints not in HINT_CONFIGS:
            raise BenchError(f"TeacherConfig.hints must be one of {HINT_CONFIGS}, got {self.hints!r}")
        if int(self.max_iterations) < 1:
            raise BenchError(f"TeacherConfig.max_iterations must be >= 1, got {self.max_iterations}")
        if int(self.p1i_chunks) < 1 or int(self.k_normals) < 3:
            raise BenchError("TeacherConfig: p1i_chunks must be >= 1 and k_normals >= 3")
        if self.p2l_stability is not None and not (float(self.p2l_stability) >= 1.0):
            raise BenchError(f"TeacherConfig.p2l_stability must be null or a condition number >= 1, got {self.p2l_stability!r}")


# ----------------------------------------------------------------------------- input checks


def batch_problems(batch: PairBatch, min_points: int = 3) -> list[tuple[int, str]]:
    """``(pair index, message)`` for every pair a teacher cannot register, with the
    messages of :func:`bench.geometry.check_cloud`: NaN/inf coordinates, fewer than
    ``min_points`` real points, all points identical or collinear. Batched (one SVD call)."""
    out: list[tuple[int, str]] = []
    sm, tm = batch.masks()
    for name, x, m in (("src", batch.src, sm), ("tgt", batch.tgt, tm)):
        x = x.double()
        fast = _cloud_stats_fast(x, m)
        if fast is not None:
            count, n_bad_all, amax, s = fast
            finite = None
        else:
            finite = torch.isfinite(x).all(-1) | ~m
            count = m.sum(-1)
            xz = torch.where(m[..., None], torch.nan_to_num(x), torch.zeros_like(x))
            mu = xz.sum(1) / count.clamp_min(1)[:, None]
            c = torch.where(m[..., None], xz - mu[:, None], torch.zeros_like(xz))
            s = torch.linalg.svdvals(c)  # (B, 3)
            amax = xz.abs().amax((1, 2)).clamp_min(1.0)
            n_bad_all = (~finite).sum(-1)
        bad_finite = (n_bad_all > 0).nonzero().flatten().tolist()
        bad_count = (count < min_points).nonzero().flatten().tolist()
        same = (s[:, 0] <= 1e-9 * amax).nonzero().flatten().tolist()
        line = (s[:, 1] <= 1e-9 * s[:, 0].clamp_min(1e-300)).nonzero().flatten().tolist()
        seen: set[int] = set()
        for b in bad_finite:
            n_bad = int(n_bad_all[b])
            out.append((b, f"pair {b}: {name}: {n_bad} point(s) have NaN or infinite coordinates"))
            seen.add(b)
        for b in bad_count:
            if b not in seen:
                n = int(count[b])
                msg = "the cloud is empty" if n == 0 else f"{n} point(s); registration needs at least {min_points}"
                out.append((b, f"pair {b}: {name}: {msg}"))
                seen.add(b)
        for b in same:
            if b not in seen:
                out.append((b, f"pair {b}: {name}: all {int(count[b])} points are identical"))
                seen.add(b)
        for b in line:
            if b not in seen:
                out.append((b, f"pair {b}: {name}: all points are collinear; the rotation about that line is undetermined"))
                seen.add(b)
    return sorted(out)


def _cloud_stats_fast(x: Tensor, m: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor] | None:
    """``batch_problems``' statistics by one compiled pass (CPU, numba): real-point count,
    non-finite real points, ``max(1, max |x|)`` and singular values ``(B, 2)``. The singular
    values come from the 3x3 Gram matrix (accurate to ~1e-8 of the largest); every cloud
    whose estimate is within a factor 1e3 of a threshold is re-done by the exact SVD, so
    the flags are those of the torch code. None where the fast path does not apply."""
    from .. import _kernels

    if x.device.type != "cpu" or not _kernels.available():
        return None
    st = torch.from_numpy(_kernels.cloud_stats_f64(x.detach().contiguous().numpy(), m.contiguous().numpy()))
    count = st[:, 0].long()
    n_bad = st[:, 1].long()
    amax = st[:, 2].clamp_min(1.0)
    s = st[:, 3:5].clone()
    near = (n_bad == 0) & ((s[:, 0] <= 1e-6 * amax) | (s[:, 1] <= 1e-6 * s[:, 0].clamp_min(1e-300)))
    if bool(near.any()):  # exact singular values where the estimate is near a threshold
        xs, ms = x[near], m[near]
        xz = torch.where(ms[..., None], xs, torch.zeros_like(xs))
        mu = xz.sum(1) / count[near].clamp_min(1)[:, None]
        c = torch.where(ms[..., None], xz - mu[:, None], torch.zeros_like(xz))
        s[near] = torch.linalg.svdvals(c)[:, :2]
    return count, n_bad, amax, s


# ----------------------------------------------------------------------------- one ICP run


def _running_nn(query: Tensor, ref: Tensor, ref_mask: Tensor, chunks: int) -> list[tuple[Tensor, Tensor]]:
    """P1I: running nearest neighbour over ``chunks`` index-ordered runs of the real
    reference points. ``query (B, K, 3)``, ``ref (B, R, 3)`` -> ``chunks`` x (idx, dist) ``(B, K)``."""
    d2 = torch.cdist(query, ref).square().masked_fill(~ref_mask[:, None, :], float("inf"))
    count = ref_mask.sum(-1, keepdim=True).clamp_min(1)
    rank = ref_mask.long().cumsum(-1) - 1
    run = torch.div(rank * chunks, count, rounding_mode="floor")  # (B, R), 0..chunks-1
    out = []
    for c in range(chunks):
        allowed = ref_mask & (run <= c)
        v, i = d2.masked_fill(~allowed[:, None, :], float("inf")).min(-1)
        out.append((i, v.clamp_min(0).sqrt()))
    return out


#: pairs per internal block, per algorithm (results do not depend on it: pairs never
#: interact). Large blocks amortise the per-op cost of torch; GICP's per-point 3x3
#: matrices want smaller blocks that stay in cache. Measured with ``bench.perf.teachers``.
CHUNK_PAIRS = {"p2p_icp": 1024, "p2l_icp": 1024, "g_icp": 256}


def p2l_condition(x: Tensor, k: int = 20, mask: Tensor | None = None) -> Tensor:
    """Point-to-plane stability of clouds ``x (B, N, 3)`` (Gelfand et al. 2003): the
    condition number ``lambda_max / lambda_min`` of ``C = mean_k [p_k x n_k; n_k][p_k x n_k; n_k]^T``
    with ``p`` the real points centred on their mean and scaled to unit RMS radius (so
    rotations and translations are comparable) and ``n`` their normals
    (:func:`bench.geometry.normals` with ``k`` neighbours, the teacher's). ``(B,)``
    float64; inf where ``C`` is singular (a flat cloud)."""
    x = x.double()
    B, N = x.shape[:2]
    m = torch.ones(B, N, dtype=torch.bool, device=x.device) if mask is None else mask
    n = normals(x, k, m)
    w = m.to(x.dtype)
    cnt = w.sum(1).clamp_min(1.0)
    c = (x * w[..., None]).sum(1) / cnt[:, None]
    p = (x - c[:, None]) * w[..., None]
    radius = ((p.square().sum(-1)).sum(1) / cnt).sqrt().clamp_min(1e-12)
    p = p / radius[:, None, None]
    J = torch.cat([torch.linalg.cross(p, n), n], -1) * w[..., None]
    ev = torch.linalg.eigvalsh(J.transpose(1, 2) @ J / cnt[:, None, None])
    return torch.where(ev[:, 0] > 1e-15 * ev[:, -1].clamp_min(1e-300), ev[:, -1] / ev[:, 0].clamp_min(1e-300),
                       torch.full_like(ev[:, 0], float("inf")))


def p2l_unstable(batch: PairBatch, cfg: TeacherConfig) -> Tensor:
    """``(B,)`` bool: pairs whose reference cloud (the source under ``tgt_to_src``, the
    target under ``src_to_tgt``) is too unstable for point-to-plane under
    ``cfg.p2l_stability`` (all False when it is None)."""
    sm, tm = batch.masks()
    if cfg.p2l_stability is None or cfg.algorithm != "p2l_icp":
        return torch.zeros(batch.batch_size, dtype=torch.bool, device=batch.device)
    ref, m = (batch.src, sm) if cfg.direction == "tgt_to_src" else (batch.tgt, tm)
    return p2l_condition(ref.detach(), cfg.k_normals, m) > float(cfg.p2l_stability)


def _run_with_fallback(batch: PairBatch, cfg: TeacherConfig, unstable: Tensor, chunk_pairs: int | None) -> Trajectory:
    """Point-to-plane on the stable pairs, point-to-point on the others, in the batch's order."""
    from dataclasses import replace

    bad = unstable.nonzero().flatten()
    good = (~unstable).nonzero().flatten()
    parts, order = [], []
    if len(good):
        parts.append(run_icp(batch.select(good), replace(cfg, p2l_stability=None), chunk_pairs))
        order.append(good)
    parts.append(run_icp(batch.select(bad), replace(cfg, algorithm="p2p_icp", p2l_stability=None), chunk_pairs))
    order.append(bad)
    tr = concat(parts) if len(parts) > 1 else parts[0]
    inv = torch.empty(batch.batch_size, dtype=torch.long)
    inv[torch.cat(order).cpu()] = torch.arange(batch.batch_size)
    tr = tr.subset(inv.to(tr.src_h.device))
    meta = dict(tr.meta, teacher=cfg.to_dict(), p2p_fallback=unstable.cpu().tolist())
    return replace(tr, meta=meta)


def run_icp(batch: PairBatch, cfg: TeacherConfig, chunk_pairs: int | None = None) -> Trajectory:
    """Run teacher ``cfg.algorithm`` on every pair of ``batch`` and record its trajectory.

    Args:
        batch: ``src (B, N, 3)``, ``tgt (B, M, 3)``, optional masks, optional ``T_gt``.
        cfg: the teacher's settings.
        chunk_pairs: pairs run together internally (speed only; 0 = all at once; None =
            :data:`CHUNK_PAIRS` of the algorithm).
    Returns:
        a :class:`Trajectory` of ``B`` pairs, ``H = 1 + S * (most iterations run)`` steps
        (``S`` from :func:`bench.icp.hints.steps_per_iteration`).
    Raises:
        InputError for a pair that cannot be registered (see :func:`batch_problems`), or
        when ``gt_optimisation`` is set and ``batch.T_gt`` is missing.
    """
    problems = batch_problems(batch)
    if problems:
        raise InputError(problems[0][1] + (f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""))
    if cfg.gt_optimisation and batch.T_gt is None:
        raise InputError("gt_optimisation needs the ground-truth transforms T_gt in the batch")
    if cfg.p2l_stability is not None:
        unstable = p2l_unstable(batch, cfg)
        if bool(unstable.any()):
            return _run_with_fallback(batch, cfg, unstable, chunk_pairs)
    if _compiled_ok(batch, cfg):
        return _run_compiled(batch, cfg)
    if chunk_pairs is None:
        chunk_pairs = CHUNK_PAIRS[cfg.algorithm]
    if 0 < chunk_pairs < batch.batch_size:

        return concat([_run(batch.select(torch.arange(s, min(batch.batch_size, s + chunk_pairs))), cfg)
                       for s in range(0, batch.batch_size, chunk_pairs)])
    return _run(batch, cfg)


def _compiled_ok(batch: PairBatch, cfg: TeacherConfig) -> bool:
    """The compiled CPU path (``bench._kernels``: whole runs per pair, no per-op overhead)
    covers P2P and point-to-plane under the P2/P12 hints; everything else runs the batched torch code below,
    which is also its reference (tests/test_icp_compiled.py)."""
    from .. import _kernels

    from ..geometry import use_kdtree

    return (cfg.algorithm in ("p2p_icp", "p2l_icp") and cfg.hints in ("P2", "P12") and batch.device.type == "cpu"
            and not batch.src.requires_grad and _kernels.available()
            and not use_kdtree(batch.tgt, batch.src))  # scans: the torch loop, whose searches use a k-d tree


def _run_compiled(batch: PairBatch, cfg: TeacherConfig) -> Trajectory:
    from .. import _kernels

    out_dtype = batch.src.dtype if batch.src.is_floating_point() else torch.float32
    f64 = torch.float64
    sm, tm = batch.masks()
    t2s = cfg.direction == "tgt_to_src"
    S = steps_per_iteration(cfg.hints, cfg.p1i_chunks)
    cut = float("inf") if cfg.max_correspondence_distance is None else float(cfg.max_correspondence_distance)
    src0 = batch.src.detach().to(f64).contiguous()
    tgt = batch.tgt.detach().to(f64).contiguous()
    np_dtype = torch.empty((), dtype=out_dtype).numpy().dtype
    n_ref0 = None
    if cfg.algorithm == "p2l_icp":  # the reference cloud's normals, once (as the batched teacher)
        n_ref0 = (normals(src0, cfg.k_normals, sm) if t2s else normals(tgt, cfg.k_normals, tm)).contiguous().numpy()
    o = _kernels.run_p2p(src0.numpy(), tgt.numpy(), sm.contiguous().numpy(), tm.contiguous().numpy(), t2s,
                         int(cfg.max_iterations), float(cfg.tolerance), cut, cfg.hints == "P12", True, np_dtype,
                         normals=n_ref0)
    o = {k: torch.from_numpy(v) for k, v in o.items()}
    iterations = o["iterations"]
    lengths = 1 + S * iterations
    H = int(lengths.max()) if len(lengths) else 1
    rec = {k: (o[k][:, :H] if o[k].shape[1] == H else o[k][:, :H].contiguous()) for k in RECORDED}
    stop = (torch.arange(H)[None] == (lengths - 1)[:, None]).long()
    src_final_gt, corr_final_gt = _gt_fields(batch, src0, tgt, sm, tm, t2s, out_dtype)
    meta = {"teacher": cfg.to_dict(), "steps_per_iteration": S, "step0": "initial", "precision": "float64"}
    return Trajectory(
        src=batch.src, tgt=batch.tgt, src_mask=sm, tgt_mask=tm,
        **rec, stop=stop, lengths=lengths,
        src_final=o["src_final"].to(out_dtype), tgt_final=batch.tgt, corr_final=o["corr_final"],
        T_final=o["T_final"].to(out_dtype), iterations=iterations, degenerate=o["degenerate"],
        src_final_gt=src_final_gt, corr_final_gt=corr_final_gt,
        direction=cfg.direction, hints=cfg.hints, meta=meta,
    )


def _gt_fields(batch: PairBatch, src0: Tensor, tgt: Tensor, sm: Tensor, tm: Tensor, t2s: bool,
               out_dtype: torch.dtype) -> tuple[Tensor | None, Tensor | None]:
    """``GetGT``'s outputs: the source under ``T_gt`` and its correspondences (None without ``T_gt``)."""
    if batch.T_gt is None:
        return None, None
    q_mask = tm if t2s else sm
    src_gt = apply_transform(batch.T_gt.to(torch.float64), src0)
    corr_final_gt = (nearest_neighbor(tgt, src_gt, ref_mask=sm)[1] if t2s
                     else nearest_neighbor(src_gt, tgt, ref_mask=tm)[1]).masked_fill(~q_mask, 0)
    return src_gt.to(out_dtype), corr_final_gt


def _run(batch: PairBatch, cfg: TeacherConfig) -> Trajectory:
    out_dtype = batch.src.dtype if batch.src.is_floating_point() else torch.float32
    dev = batch.device
    f64 = torch.float64
    src0 = batch.src.to(f64)
    tgt = batch.tgt.to(f64)
    sm, tm = batch.masks()
    B, N, M = src0.shape[0], src0.shape[1], tgt.shape[1]
    t2s = cfg.direction == "tgt_to_src"
    q_mask = tm if t2s else sm
    alg = cfg.algorithm

    # per-point geometry, once (moved with the source where it belongs to the source)
    n_ref0 = C_src0 = C_tgt = None
    if alg == "p2l_icp":
        n_ref0 = normals(src0, cfg.k_normals, sm) if t2s else normals(tgt, cfg.k_normals, tm)
    elif alg == "g_icp":
        C_src0 = regularized_covariances(src0, cfg.k_normals, sm, cfg.gicp_epsilon)
        C_tgt = regularized_covariances(tgt, cfg.k_normals, tm, cfg.gicp_epsilon)
        C_src_h = C_src0  # the source's covariances at its current pose (R_acc C R_acc^T)
        J_fixed = steps.gicp_jacobian(tgt) if t2s else None  # the query side (target) never moves

    q_full = bool(q_mask.all())
    ref_mask = None if bool((sm if t2s else tm).all()) else (sm if t2s else tm)

    def find(src_h: Tensor) -> tuple[Tensor, Tensor]:
        if t2s:
            d2, idx = nearest_neighbor(tgt, src_h, ref_mask=ref_mask)
        else:
            d2, idx = nearest_neighbor(src_h, tgt, ref_mask=ref_mask)
        dist = d2.clamp_min(0).sqrt()
        if q_full:
            return idx, dist
        return idx.masked_fill(~q_mask, 0), dist.masked_fill(~q_mask, 0.0)

    S = steps_per_iteration(cfg.hints, cfg.p1i_chunks)
    p1i = cfg.hints in ("P1I", "P1I2")
    with_p1 = cfg.hints in ("P12",)
    with_p2 = cfg.hints in ("P2", "P12", "P1I2")

    src_h = src0
    T_acc = identity(B, dtype=f64, device=dev)
    R_acc = T_acc[:, :3, :3]
    active = torch.ones(B, dtype=torch.bool, device=dev)
    iterations = torch.zeros(B, dtype=torch.long, device=dev)
    error = torch.full((B,), float("inf"), dtype=f64, device=dev)
    deg_any = torch.zeros(B, dtype=torch.bool, device=dev)

    idx0, dist0 = find(src0)
    # recorded steps, preallocated (B, H_max, ...) and written column by column; columns past
    # a pair's last valid step are fixed up to repeat it (the padding rule) at the end
    H_max = 1 + S * int(cfg.max_iterations)
    Q = idx0.shape[1]
    kinds = {"float": out_dtype, "index": torch.long, "bool": torch.bool}
    recs = {name: torch.empty(B, H_max, *shape, dtype=kinds[kind], device=dev)
            for name, (shape, kind) in recorder_layout(N, Q).items()}
    h_next = 0

    def push(**values: Tensor | int | float | bool) -> None:
        """Write one step for all pairs (column ``h_next``), every recorded field; a scalar fills the column."""
        nonlocal h_next
        if values.keys() != recs.keys():
            raise AssertionError(f"push needs exactly the recorded fields {tuple(recs)}, got {tuple(values)}")
        for name, v in values.items():
            col = recs[name][:, h_next]
            if isinstance(v, Tensor):
                col.copy_(v)
            else:
                col.fill_(v)
        h_next += 1

    push(src_h=src0, corr=idx0, dist=dist0, error=float("inf"), iter=0, phase=1, T_h=T_acc, degenerate_h=False)
    corr_last = idx0

    w_mask = q_mask.to(f64)
    all_active = True
    for k in range(int(cfg.max_iterations)):
        # ---- phase 1: correspondences
        if p1i:
            ref, refm, qry = (src_h, sm, tgt) if t2s else (tgt, tm, src_h)
            partial = _running_nn(qry, ref, refm, cfg.p1i_chunks)
            if not q_full:  # padded query points hold index 0, distance 0
                partial = [(i.masked_fill(~q_mask, 0), d.masked_fill(~q_mask, 0.0)) for i, d in partial]
            idx, dist = find(src_h)
            partial[-1] = (idx, dist)
        else:
            idx, dist = find(src_h)
        w = w_mask
        if cfg.max_correspondence_distance is not None:
            w = w * (dist <= cfg.max_correspondence_distance).to(f64)

        # ---- phase 2: transform. Correspondences as aligned (query, reference) points
        # and as aligned (source point, target point) pairs.
        if t2s:
            q, r = tgt, gather_points(src_h, idx)
            s_pts, t_pts = r, tgt
        else:
            q, r = src_h, gather_points(tgt, idx)
            s_pts, t_pts = src_h, r
        if alg == "p2p_icp":
            # Procrustes is symmetric: the source's step directly, either direction
            T_step, ok = steps.p2p_transform(s_pts, t_pts, w)
        elif alg == "p2l_icp":
            n_ref = gather_points(n_ref0, idx)  # reference normals, initial pose
            if t2s:  # the source's normals move with it
                n_ref = n_ref @ R_acc.transpose(-1, -2)
            U, ok = steps.p2l_transform(q, r, n_ref, w)
            T_step = invert(U) if t2s else U
        else:
            C_s = gather_points(C_src_h.reshape(B, N, 9), idx).reshape(B, -1, 3, 3) if t2s else C_src_h
            C_t = C_tgt if t2s else gather_points(C_tgt.reshape(B, M, 9), idx).reshape(B, -1, 3, 3)
            C_q, C_r = (C_t, C_s) if t2s else (C_s, C_t)
            U, ok = steps.gicp_transform(q, r, C_q, C_r, w, J_fixed)
            T_step = invert(U) if t2s else U
        if not all_active:
            eye = torch.eye(4, dtype=f64, device=dev).expand(B, 4, 4)
            T_step = torch.where(active[:, None, None], T_step, eye)
        src_new = apply_transform(T_step, src_h)
        T_new = T_step @ T_acc

        # ---- error e^(t) of the moved source over this iteration's correspondences
        a_s = apply_transform(T_step, s_pts) if t2s else src_new
        a_t = t_pts
        if alg == "p2p_icp":
            err = steps.p2p_error(a_s, a_t, w)
        elif alg == "p2l_icp":
            n_new = n_ref @ T_step[:, :3, :3].transpose(-1, -2) if t2s else n_ref
            err = steps.p2l_error(a_s, a_t, n_new, w)
        else:
            # the source's covariances at the new pose, rotated from the initial ones (one
            # rotation per iteration: they are also the next iteration's C_src_h; a frozen
            # pair's T_step is the identity, so T_new is its T_acc and nothing moves)
            C_src_h = steps.rotate_covariances(T_new[:, :3, :3], C_src0)
            C_i = gather_points(C_src_h.reshape(B, N, 9), idx).reshape(B, -1, 3, 3) if t2s else C_src_h
            err = steps.gicp_error(a_s, a_t, C_i, C_t, w)
        err = torch.nan_to_num(err, nan=float("inf"))
        diff = a_s - a_t
        dist_post = dot3(diff, diff).sqrt()
        if not q_full:
            dist_post = dist_post.masked_fill(~q_mask, 0.0)
        deg = active & ~ok
        deg_any |= deg

        # ---- record this iteration's steps (frozen pairs' values are padding, replaced later)
        if p1i:
            for c_idx, c_dist in partial:
                push(src_h=src_h, corr=c_idx, dist=c_dist, error=error, iter=k, phase=0, T_h=T_acc, degenerate_h=deg)
        if with_p1:
            push(src_h=src_h, corr=idx, dist=dist, error=error, iter=k, phase=0, T_h=T_acc, degenerate_h=deg)
        if with_p2:
            push(src_h=src_new, corr=idx, dist=dist_post, error=err, iter=k + 1, phase=1, T_h=T_new, degenerate_h=deg)

        # ---- termination (Algorithm 2 line 9)
        stop_now = active & ((err <= cfg.tolerance) | torch.tensor(k + 1 >= cfg.max_iterations, device=dev))
        if cfg.relative_tolerance is not None:
            stop_now |= active & ((error - err).abs() <= cfg.relative_tolerance * err.abs())
        iterations = iterations + active.long()
        if all_active:
            error, src_h, T_acc, corr_last = err, src_new, T_new, idx
        else:
            error = torch.where(active, err, error)
            src_h = torch.where(active[:, None, None], src_new, src_h)
            T_acc = torch.where(active[:, None, None], T_new, T_acc)
            corr_last = torch.where(active[:, None], idx, corr_last)
        R_acc = T_acc[:, :3, :3]
        active = active & ~stop_now
        all_active = bool(active.all())
        if not bool(active.any()):
            break

    # ---- assemble: trim to the steps used; pad each pair by repeating its last valid step
    lengths = 1 + S * iterations
    H = h_next
    t_idx = torch.arange(H, device=dev)
    recs = {k: r[:, :H] for k, r in recs.items()}
    if bool((lengths < H).any()):
        last = torch.minimum(t_idx[None], (lengths - 1)[:, None])  # (B, H)
        recs = {k: torch.take_along_dim(r, last.reshape(B, H, *([1] * (r.dim() - 2))), 1) for k, r in recs.items()}
    elif H < H_max:
        recs = {k: r.contiguous() for k, r in recs.items()}

    fl = lambda x: x.to(out_dtype)  # noqa: E731
    stop = (t_idx[None] == (lengths - 1)[:, None]).long()

    src_final_gt, corr_final_gt = _gt_fields(batch, src0, tgt, sm, tm, t2s, out_dtype)

    meta = {"teacher": cfg.to_dict(), "steps_per_iteration": S, "step0": "initial",
            "precision": "float64"}
    return Trajectory(
        src=batch.src, tgt=batch.tgt, src_mask=sm, tgt_mask=tm,
        **recs, stop=stop, lengths=lengths,
        src_final=fl(src_h), tgt_final=batch.tgt, corr_final=corr_last, T_final=fl(T_acc),
        iterations=iterations, degenerate=deg_any,
        src_final_gt=src_final_gt, corr_final_gt=corr_final_gt,
        direction=cfg.direction, hints=cfg.hints, meta=meta,
    )
