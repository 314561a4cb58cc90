"""The compiled CPU path of a teacher run (``bench._kernels``): P2P, point-to-plane and GICP under
the P2/P12 hints as one compiled loop per pair, equal to :mod:`bench.icp.batched` to rounding."""
from __future__ import annotations

import torch

from ..api import PairBatch
from ..geometry import normals
from ..geometry.local_shape import regularized_covariances_closed_form
from .batched import _gt_fields
from .config import TeacherConfig
from .hints import steps_per_iteration
from .specs import RECORDED
from .trajectory import Trajectory


def _compiled_ok(batch: PairBatch, cfg: TeacherConfig) -> bool:
    """The compiled CPU path (``bench._kernels``: whole runs per pair, no per-op overhead)
    covers the three teachers under the P2/P12 hints without Open3D's relative stopping rule (which
    the compiled loop does not implement); everything else runs the batched torch code below,
    which is also its reference (tests/test_icp_compiled.py)."""
    from .. import _kernels

    from ..geometry import use_kdtree

    return (cfg.algorithm in ("p2p_icp", "p2l_icp", "g_icp") and cfg.hints in ("P2", "P12")
            and cfg.relative_tolerance is None and batch.device.type == "cpu"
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
    covs = None
    if cfg.algorithm == "g_icp":  # both clouds' covariances, once (as the batched teacher; closed form)
        covs = tuple(regularized_covariances_closed_form(x, cfg.k_normals, m, cfg.gicp_epsilon).contiguous().numpy()
                     for x, m in ((src0, sm), (tgt, tm)))
    o = _kernels.run_p2p(src0.numpy(), tgt.numpy(), sm.contiguous().numpy(), tm.contiguous().numpy(), t2s,
                         int(cfg.max_iterations), float(cfg.tolerance), cut, cfg.hints == "P12", True, np_dtype,
                         normals=n_ref0, covariances=covs)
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

