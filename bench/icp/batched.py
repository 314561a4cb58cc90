"""One teacher run in torch: every pair of a padded batch in lock-step, float64 inside, recording
each step of the hint trajectory (the algorithms and the step layout: :mod:`bench.icp.teacher`,
:mod:`bench.icp.hints`). The reference of the compiled path (:mod:`bench.icp.compiled`)."""
from __future__ import annotations

import torch

from ..api import PairBatch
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
from .config import TeacherConfig
from .hints import steps_per_iteration
from .specs import recorder_layout
from .trajectory import Trajectory

Tensor = torch.Tensor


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
