"""Predator's overlap-attention module: ``self`` (DGCNN edge convolution on a k-NN graph)
-> ``cross`` (multi-head attention between the two clouds) -> ``self``.

Kept from the original (Huang et al. 2021, after SuperGlue and DGCNN): the edge
features ``[f_i, f_j - f_i]`` with two stacked edge convolutions and max pooling; cross
attention as attentional propagation ``x += MLP([x, MHA(x, y, y)])``, source first, then
the target attending to the updated source; instance norms.

Adapted: the k-NN graph is over real points only (``bench.geometry.knn`` with the mask),
one copy of each repeated point (``fixed_nodes: repeat``); every norm, max-pool and
softmax sees real points only (padding is masked, never zeroed into a statistic), and
repeated copies count once in norms and attention.
"""
from __future__ import annotations

import math

import torch
from torch import nn

from ... import geometry as G
from .layers import MaskedInstanceNorm

Tensor = torch.Tensor


class EdgeConvSelf(nn.Module):
    """DGCNN-style ``self`` layer: ``f (B, N, C)``, k-NN ``idx (B, N, k)`` -> ``(B, N, C)``."""

    def __init__(self, dim: int):
        super().__init__()
        self.lin1 = nn.Linear(2 * dim, dim, bias=False)
        self.lin2 = nn.Linear(2 * dim, dim, bias=False)
        self.lin3 = nn.Linear(3 * dim, dim, bias=False)
        self.n1, self.n2, self.n3 = MaskedInstanceNorm(dim), MaskedInstanceNorm(dim), MaskedInstanceNorm(dim)

    @staticmethod
    def _edge(f: Tensor, idx: Tensor, lin: nn.Linear, norm: MaskedInstanceNorm, mask: Tensor, stat: Tensor) -> Tensor:
        # lin([f_i, f_j - f_i]) = (W_a - W_b) f_i + W_b f_j: two per-point products, one gather
        C = f.shape[-1]
        wa, wb = lin.weight[:, :C], lin.weight[:, C:]
        a = f @ (wa - wb).T
        b = f @ wb.T
        e = a[:, :, None, :] + G.gather_points(b, idx)  # (B, N, k, C): neighbours are real points only
        e = nn.functional.leaky_relu(norm(e, mask, stat), 0.2)
        return e.max(dim=2).values

    def forward(self, f: Tensor, idx: Tensor, mask: Tensor, stat: Tensor) -> Tensor:
        """``mask (B, N)``: real points; ``stat (B, N)``: the points the norms' statistics use."""
        x1 = self._edge(f, idx, self.lin1, self.n1, mask, stat)
        x2 = self._edge(x1, idx, self.lin2, self.n2, mask, stat)
        out = nn.functional.leaky_relu(self.n3(self.lin3(torch.cat([f, x1, x2], -1)), mask, stat), 0.2)
        return torch.where(mask[..., None], out, torch.zeros_like(out))


class CrossAttention(nn.Module):
    """Attentional propagation: ``x (B, N, C)`` attends to the keys ``y_mask (B, M)`` of
    ``y (B, M, C)``; returns the residual update ``MLP([x, message])`` (``(B, N, C)``); the
    norm's statistics use ``x_stat (B, N)`` (default ``x_mask``)."""

    def __init__(self, dim: int, heads: int = 4):
        super().__init__()
        self.heads = max(1, min(int(heads), dim))
        while dim % self.heads:
            self.heads -= 1
        self.q, self.k, self.v = nn.Linear(dim, dim), nn.Linear(dim, dim), nn.Linear(dim, dim)
        self.merge = nn.Linear(dim, dim)
        self.mlp1 = nn.Linear(2 * dim, 2 * dim)
        self.norm = MaskedInstanceNorm(2 * dim)
        self.mlp2 = nn.Linear(2 * dim, dim)
        nn.init.zeros_(self.mlp2.bias)

    def forward(self, x: Tensor, y: Tensor, x_mask: Tensor, y_mask: Tensor, x_stat: Tensor | None = None) -> Tensor:
        B, N, C = x.shape
        M, H = y.shape[1], self.heads
        q = self.q(x).reshape(B, N, H, C // H).transpose(1, 2)  # (B, H, N, d)
        k = self.k(y).reshape(B, M, H, C // H).transpose(1, 2)
        v = self.v(y).reshape(B, M, H, C // H).transpose(1, 2)
        logits = q @ k.transpose(-1, -2) / math.sqrt(C // H)  # (B, H, N, M)
        logits = logits.masked_fill(~y_mask[:, None, None, :], float("-inf"))
        attn = torch.softmax(logits, -1)
        attn = torch.nan_to_num(attn)  # a cloud with no real point: no message
        msg = self.merge((attn @ v).transpose(1, 2).reshape(B, N, C))
        h = nn.functional.relu(self.norm(self.mlp1(torch.cat([x, msg], -1)), x_mask, x_stat))
        out = self.mlp2(h)
        return torch.where(x_mask[..., None], out, torch.zeros_like(out))


class OverlapGNN(nn.Module):
    """``layers`` (default Predator's ``self, cross, self``) over both clouds.

    ``fs (B, N, C)``, ``ft (B, M, C)``, coordinates ``xs (B, N, 3)`` / ``xt (B, M, 3)`` (for the
    k-NN graphs), masks ``ms (B, N)`` / ``mt (B, M)`` of real points and ``us`` / ``ut`` of
    distinct ones (one copy of each repeated point: the only k-NN neighbours, attention keys
    and norm statistics) -> updated ``fs``, ``ft``."""

    def __init__(self, dim: int, layers: tuple[str, ...] = ("self", "cross", "self"), k: int = 10, heads: int = 4):
        super().__init__()
        unknown = [n for n in layers if n not in ("self", "cross")]
        if unknown:
            raise ValueError(f"OverlapGNN: layers must be 'self' or 'cross', got {unknown}")
        self.names = tuple(layers)
        self.k = int(k)
        self.blocks = nn.ModuleList(EdgeConvSelf(dim) if n == "self" else CrossAttention(dim, heads) for n in layers)

    def forward(self, fs: Tensor, ft: Tensor, xs: Tensor, xt: Tensor, ms: Tensor, mt: Tensor, us: Tensor,
                ut: Tensor) -> tuple[Tensor, Tensor]:
        _, idx_s = G.knn(xs, self.k, mask=us)
        _, idx_t = G.knn(xt, self.k, mask=ut)
        for name, block in zip(self.names, self.blocks):
            if name == "self":
                fs, ft = block(fs, idx_s, ms, us), block(ft, idx_t, mt, ut)
            else:
                fs = fs + block(fs, ft, ms, ut, us)
                ft = ft + block(ft, fs, mt, us, ut)
        return fs, ft
