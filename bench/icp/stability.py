"""The point-to-plane stability test (Gelfand et al. 2003) behind ``TeacherConfig.p2l_stability``:
which pairs :func:`bench.icp.teacher.run_icp` runs as point-to-point instead (see its docstring)."""
from __future__ import annotations

import torch

from ..api import PairBatch
from ..geometry import normals
from .config import TeacherConfig

Tensor = torch.Tensor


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
