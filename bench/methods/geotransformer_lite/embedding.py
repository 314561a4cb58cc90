"""GeoTransformer's geometric structure embedding, masked for padding.

Kept from the original: for a pair of points ``(i, j)`` of one cloud,

* the pair-wise distance embedding ``proj_d(sin(d_ij / sigma_d))``, and
* the triplet-wise angular embedding ``max_k proj_a(sin(angle(x_k - x_i, x_j - x_i) / sigma_a))``
  over ``k`` among the ``angle_k`` nearest neighbours of ``i``,

summed: ``r_ij = r^D_ij + r^A_ij`` (``(B, N, N, C)``), with the transformer's sinusoidal
code of a scalar. Angles are in degrees, as in the original (``factor_a = 180 / (pi sigma_a)``).
Indices are computed without gradients, as the original does.

Adapted: neighbours come from :func:`bench.geometry.knn` over real points only (``ref_mask``;
the first of the ``angle_k + 1`` nearest, ``i`` itself, is dropped as in the original), and a
neighbour that still coincides with ``i`` (a repeated node) is left out of the max; a point with
no usable neighbour gets a zero angular embedding. The angular projection runs on a
``(K, B, N, N, C)`` block (neighbours first, so that the max reduces contiguous blocks).
"""
from __future__ import annotations

import math

import torch
from torch import nn

from bench import geometry as G

Tensor = torch.Tensor


def frequencies(dim: int, dtype: torch.dtype, device) -> Tensor:
    """The transformer's ``w_k = 10000^(-2k/dim)``, ``k < dim / 2``."""
    k = torch.arange(0, dim, 2, dtype=dtype, device=device)
    return torch.exp(k * (-math.log(10000.0) / dim))


def sinusoidal(x: Tensor, dim: int) -> Tensor:
    """Sinusoidal code of the scalars ``x (...)`` -> ``(..., dim)``: ``[sin(x w_k) | cos(x w_k)]``
    (the original interleaves them: a fixed permutation of the next linear layer's inputs)."""
    arg = x[..., None] * frequencies(dim, x.dtype, x.device)
    return torch.cat([torch.sin(arg), torch.cos(arg)], -1)


def project_sinusoidal(x: Tensor, lin: nn.Linear) -> Tensor:
    """``lin(sinusoidal(x, lin.in_features))``; the code is a constant (no gradient reaches ``x``)."""
    with torch.no_grad():
        code = sinusoidal(x, lin.in_features)
    return lin(code)


class GeometricStructureEmbedding(nn.Module):
    """``r_ij`` for every pair of one cloud.

    Args:
        dim: embedding width (the transformer's hidden width, as the original).
        sigma_d: distance temperature, in the unit of the points given to :meth:`forward`.
        sigma_a: angle temperature in degrees.
        angle_k: angular neighbours per point.
    """

    def __init__(self, dim: int, sigma_d: float, sigma_a: float, angle_k: int):
        super().__init__()
        if dim % 2:
            raise ValueError(f"geometric embedding width must be even, got {dim}")
        self.dim, self.sigma_d, self.sigma_a, self.angle_k = int(dim), float(sigma_d), float(sigma_a), int(angle_k)
        self.proj_d = nn.Linear(dim, dim)
        self.proj_a = nn.Linear(dim, dim)

    @torch.no_grad()
    def indices(self, points: Tensor, mask: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """``points (B, N, 3)``, ``mask (B, N)`` -> distance indices ``(B, N, N)``, angle indices
        ``(B, N, N, K)`` (``K = angle_k``) and the usable neighbours ``(B, N, K)``."""
        d_idx = torch.cdist(points, points) / self.sigma_d
        # k + 1 nearest real points, the first (i itself) dropped; a neighbour still coincident
        # with i (a repeated node, or i when a duplicate came first) is marked unusable
        _, nn_idx = G.knn(points, self.angle_k + 1, ref_mask=mask)
        ref = G.gather_points(points, nn_idx[..., 1:]) - points[:, :, None]  # (B, N, K, 3): x_k - x_i
        m = mask.to(points.dtype)[..., None]
        centre = (points * m).sum(1, keepdim=True) / m.sum(1, keepdim=True).clamp_min(1)
        scale = (((points - centre).square().sum(-1, keepdim=True) * m).sum(1) / m.sum(1).clamp_min(1)).sqrt()
        valid = ref.norm(dim=-1) > 1e-6 * scale[:, :, None].clamp_min(1e-12)  # (B, N, K)
        anc = points[:, None, :, :] - points[:, :, None, :]  # (B, N, N, 3): x_j - x_i
        r = ref[:, :, None]  # (B, N, 1, K, 3)
        a = anc[..., None, :]  # (B, N, N, 1, 3)
        cx = r[..., 1] * a[..., 2] - r[..., 2] * a[..., 1]
        cy = r[..., 2] * a[..., 0] - r[..., 0] * a[..., 2]
        cz = r[..., 0] * a[..., 1] - r[..., 1] * a[..., 0]
        sin = (cx.square() + cy.square() + cz.square()).sqrt()  # (B, N, N, K) = |ref x anc|
        cos = torch.einsum("bikc,bijc->bijk", ref, anc)
        a_idx = torch.rad2deg(torch.atan2(sin, cos)) / self.sigma_a
        return d_idx, a_idx, valid

    def forward(self, points: Tensor, mask: Tensor) -> Tensor:
        """``points (B, N, 3)`` (padding already finite), ``mask (B, N)`` -> ``r (B, N, N, C)``."""
        d_idx, a_idx, valid = self.indices(points, mask)
        r_d = project_sinusoidal(d_idx, self.proj_d)
        with torch.no_grad():  # -inf for unusable neighbours: (K, B, N, 1, 1)
            off = torch.zeros(valid.shape, dtype=a_idx.dtype, device=a_idx.device).masked_fill(~valid, float("-inf"))
            off = off.permute(2, 0, 1)[..., None, None]
        # (K, B, N, N, C), neighbours first so that the max runs over contiguous blocks
        r_a = (project_sinusoidal(a_idx.permute(3, 0, 1, 2), self.proj_a) + off).max(0).values
        r_a = torch.where(valid.any(-1)[:, :, None, None], r_a, torch.zeros_like(r_a))
        return r_d + r_a
