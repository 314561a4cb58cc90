"""Masked building blocks of the DGR stand-in: masked pooling and PointNet-style local
aggregation over k-NN neighbourhoods (the point-based replacement of sparse convolutions).

Every reduction here takes a mask, so padded / duplicate points never enter a max or a mean.
"""
from __future__ import annotations

import torch
from torch import nn

from ... import geometry as G

Tensor = torch.Tensor


def masked_max(x: Tensor, mask: Tensor, dim: int) -> Tensor:
    """Max of ``x (..., K, C)`` over ``dim`` (the ``K`` axis) where ``mask (..., K)`` is True;
    0 where no entry is valid."""
    filled = x.masked_fill(~mask.unsqueeze(-1), float("-inf"))
    out = filled.max(dim).values
    return torch.where(torch.isfinite(out), out, torch.zeros_like(out))


def masked_mean(x: Tensor, mask: Tensor, dim: int) -> Tensor:
    """Mean of ``x (..., K, C)`` over ``dim`` where ``mask (..., K)`` is True (0 if none)."""
    m = mask.unsqueeze(-1).to(x.dtype)
    return (x * m).sum(dim) / m.sum(dim).clamp_min(1.0)


def mlp(dims: list[int], last_act: bool = True) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(dims) - 1):
        layers.append(nn.Linear(dims[i], dims[i + 1]))
        if i < len(dims) - 2 or last_act:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def neighbourhood(x: Tensor, valid: Tensor, k: int) -> tuple[Tensor, Tensor, Tensor]:
    """k-NN of every point of ``x (B, N, D)`` among the valid ones (``bench.geometry.knn``).

    Returns ``idx (B, N, k)``, relative coordinates ``x_j - x_i (B, N, k, D)`` and the
    neighbour mask ``(B, N, k)`` (False where a neighbour is padding, i.e. no valid point)."""
    _, idx = G.knn(x, k, mask=valid)
    nb = G.gather_points(x, idx)
    rel = nb - x.unsqueeze(2)
    nb_mask = torch.gather(valid, 1, idx.reshape(idx.shape[0], -1)).reshape(idx.shape)
    return idx, rel, nb_mask


class LocalAggregation(nn.Module):
    """PointNet over a neighbourhood: ``max_j MLP([h_j, h_i, x_j - x_i, |x_j - x_i|])``,
    masked. ``h (B, N, C)`` may be None (the stem sees geometry only). The first layer is
    applied per point before the gather (the same linear map, K times fewer products)."""

    def __init__(self, in_dim: int, rel_dim: int, out_dim: int):
        super().__init__()
        self.in_dim = in_dim
        self.rel = nn.Linear(rel_dim + 1, out_dim)
        if in_dim > 0:
            self.nb = nn.Linear(in_dim, out_dim, bias=False)
            self.ctr = nn.Linear(in_dim, out_dim, bias=False)
        self.out = nn.Linear(out_dim, out_dim)

    def forward(self, h: Tensor | None, idx: Tensor, rel: Tensor, nb_mask: Tensor) -> Tensor:
        z = self.rel(torch.cat([rel, rel.norm(dim=-1, keepdim=True)], -1))  # (B, N, K, C)
        if h is not None and self.in_dim > 0:
            z = z + G.gather_points(self.nb(h), idx) + self.ctr(h).unsqueeze(2)
        z = torch.relu(self.out(torch.relu(z)))
        return masked_max(z, nb_mask, dim=-2)


class ResidualBlock(nn.Module):
    """Pre-norm residual block: ``h + W relu(LocalAggregation(LN h))`` (FCGF's residual
    block, with the sparse 3x3x3 convolution replaced by k-NN aggregation); with
    ``global_context`` the masked max and mean over the whole set are fed in too
    (DGR's U-Net sees the whole correspondence set through its coarse levels)."""

    def __init__(self, dim: int, rel_dim: int, global_context: bool = False):
        super().__init__()
        self.norm = nn.LayerNorm(dim)
        self.local = LocalAggregation(dim, rel_dim, dim)
        self.global_context = global_context
        self.out = mlp([dim * (4 if global_context else 2), dim, dim], last_act=False)

    def forward(self, h: Tensor, idx: Tensor, rel: Tensor, nb_mask: Tensor, mask: Tensor) -> Tensor:
        z = self.norm(h)
        parts = [z, self.local(z, idx, rel, nb_mask)]
        if self.global_context:
            n = z.shape[1]
            parts += [masked_max(z, mask, 1).unsqueeze(1).expand(-1, n, -1),
                      masked_mean(z, mask, 1).unsqueeze(1).expand(-1, n, -1)]
        return h + self.out(torch.cat(parts, -1))
