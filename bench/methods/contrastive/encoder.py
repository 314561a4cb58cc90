"""The object encoder: EdgeConv layers (DCP's DGCNN, :class:`bench.methods.dcp.layers.DGCNN`) over an object's
points, pooled to one embedding, and SimCLR's projection head and NT-Xent loss.

Input: ``points (R, P, 3)``, each object relative to its centroid, metres. The encoder reads the shape at unit
size and the size apart: each object is divided by its RMS radius ``s`` and ``log s`` joins every point's
features (a pole and a facade differ by two orders of magnitude in size, which batch statistics of raw metres
would flatten). The k-NN graph is the object's own; the per-point features are max- and mean-pooled over the
object's points and mapped to ``dim``: the embedding (unit length where it is used, :meth:`PointEncoder.embed`).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from ..dcp.layers import DGCNN

Tensor = torch.Tensor


class PointEncoder(nn.Module):
    """``(R, P, 3)`` object points -> ``(R, dim)`` embeddings."""

    def __init__(self, dim: int = 32, channels: tuple[int, ...] = (32, 32, 64), k: int = 8):
        super().__init__()
        self.dim = int(dim)
        width = int(channels[-1])
        self.dgcnn = DGCNN(4, tuple(int(c) for c in channels), width, int(k), norm="batch")
        self.out = nn.Linear(2 * width, self.dim)

    def forward(self, x: Tensor) -> Tensor:
        R, P, _ = x.shape
        s = x.square().sum(-1).mean(-1).sqrt().clamp_min(1e-3)  # (R,) RMS radius
        unit = x / s[:, None, None]
        h = torch.cat([unit, s.log()[:, None, None].expand(R, P, 1)], -1)
        f = self.dgcnn(unit, h, torch.ones(R, P, dtype=torch.bool, device=x.device))
        return self.out(torch.cat([f.max(1).values, f.mean(1)], -1))

    def embed(self, x: Tensor) -> Tensor:
        """Unit-length embeddings ``(R, dim)``."""
        return F.normalize(self(x), dim=-1)


class SimCLR(nn.Module):
    """Encoder and projection head (``dim -> dim -> proj_dim``, ReLU); ``forward`` gives unit projections."""

    def __init__(self, dim: int = 32, channels: tuple[int, ...] = (32, 32, 64), k: int = 8, proj_dim: int = 32):
        super().__init__()
        self.encoder = PointEncoder(dim, channels, k)
        self.head = nn.Sequential(nn.Linear(dim, dim), nn.ReLU(), nn.Linear(dim, int(proj_dim)))

    def forward(self, x: Tensor) -> Tensor:
        return F.normalize(self.head(self.encoder(x)), dim=-1)


def nt_xent(z1: Tensor, z2: Tensor, temperature: float = 0.2) -> Tensor:
    """SimCLR's NT-Xent loss of ``B`` positive pairs ``z1[i], z2[i]`` (``(B, d)`` each, normalised here): the mean
    over the ``2B`` views of ``-log softmax`` of the cosine similarity to the view's partner among the other
    ``2B - 1`` views, at ``temperature``."""
    z = F.normalize(torch.cat([z1, z2], 0), dim=-1)
    B = z1.shape[0]
    sim = z @ z.T / temperature
    sim = sim.masked_fill(torch.eye(2 * B, dtype=torch.bool, device=z.device), float("-inf"))
    partner = torch.cat([torch.arange(B, 2 * B), torch.arange(0, B)]).to(z.device)
    return F.cross_entropy(sim, partner)
