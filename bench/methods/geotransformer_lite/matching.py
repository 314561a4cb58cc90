"""Optimal-transport matching: log-domain Sinkhorn with a learnable dustbin (SuperGlue /
GeoTransformer's ``LearnableLogOptimalTransport``), padded rows and columns excluded.

The scores ``(B, N, M)`` get a dustbin row and column holding ``alpha``; the marginals are
``1`` per real source row and ``M_real`` for the dustbin row, ``1`` per real target column
and ``N_real`` for the dustbin column, all divided by ``N_real + M_real``; after the
iterations the plan is multiplied back by ``N_real + M_real`` (real rows then sum to 1).
Padded rows/columns get a large negative score and no potential update, so they carry zero
mass and never ``-inf - -inf`` (no NaN in forward or backward).
"""
from __future__ import annotations

import torch
from torch import nn

Tensor = torch.Tensor

_NEG = -1e9


def log_sinkhorn(scores: Tensor, alpha: Tensor, row_mask: Tensor, col_mask: Tensor, iterations: int) -> Tensor:
    """``scores (B, N, M)``, dustbin score ``alpha`` (scalar tensor), masks ``(B, N)``/``(B, M)``
    -> log transport plan ``(B, N + 1, M + 1)`` (last row / column: the dustbins)."""
    B, N, M = scores.shape
    dt = scores.dtype
    one = torch.ones(B, 1, dtype=torch.bool, device=scores.device)
    rows = torch.cat([row_mask, one], 1)  # (B, N + 1)
    cols = torch.cat([col_mask, one], 1)
    a = alpha.to(dt)
    z = torch.cat([torch.cat([scores, a.expand(B, N, 1)], 2), a.expand(B, 1, M + 1)], 1)
    valid = rows[:, :, None] & cols[:, None, :]
    z = z.masked_fill(~valid, _NEG)
    n_r = row_mask.to(dt).sum(1, keepdim=True)  # (B, 1)
    n_c = col_mask.to(dt).sum(1, keepdim=True)
    norm = -torch.log((n_r + n_c).clamp_min(1))
    log_mu = torch.cat([norm.expand(B, N), torch.log(n_c.clamp_min(1)) + norm], 1)
    log_nu = torch.cat([norm.expand(B, M), torch.log(n_r.clamp_min(1)) + norm], 1)
    u = torch.zeros(B, N + 1, dtype=dt, device=scores.device)
    v = torch.zeros(B, M + 1, dtype=dt, device=scores.device)
    zero_u, zero_v = torch.zeros_like(u), torch.zeros_like(v)
    for _ in range(int(iterations)):
        u = torch.where(rows, log_mu - torch.logsumexp(z + v[:, None, :], 2), zero_u)
        v = torch.where(cols, log_nu - torch.logsumexp(z + u[:, :, None], 1), zero_v)
    return z + u[:, :, None] + v[:, None, :] - norm[:, :, None]


class LearnableSinkhorn(nn.Module):
    """:func:`log_sinkhorn` with the learnable dustbin score ``alpha`` (initialised to 1, as the original)."""

    def __init__(self, iterations: int = 100):
        super().__init__()
        self.iterations = int(iterations)
        self.alpha = nn.Parameter(torch.tensor(1.0))

    def forward(self, scores: Tensor, row_mask: Tensor, col_mask: Tensor) -> Tensor:
        return log_sinkhorn(scores, self.alpha, row_mask, col_mask, self.iterations)


def best_matches(plan: Tensor, src_mask: Tensor, tgt_mask: Tensor, mutual: bool = True) -> tuple[Tensor, Tensor]:
    """For each source point its best real target in ``plan (B, N, M)`` (probabilities,
    dustbins removed): ``idx (B, N)`` and confidence ``(B, N)`` (0 for padding, and for
    non-mutual matches when ``mutual``)."""
    p = plan.masked_fill(~(src_mask[:, :, None] & tgt_mask[:, None, :]), -1.0)
    conf, idx = p.max(-1)
    if mutual:
        back = p.argmax(1)  # (B, M): best source of each target
        mutual_ok = torch.gather(back, 1, idx) == torch.arange(p.shape[1], device=p.device)[None]
        conf = torch.where(mutual_ok, conf, torch.zeros_like(conf))
    return idx, conf.clamp_min(0) * src_mask.to(conf.dtype)
