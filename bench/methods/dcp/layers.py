"""DCP's building blocks, masked for padded clouds: the feature norms, the input-aware
k-NN graph, DGCNN (EdgeConv) and the encoder-decoder Transformer.

Kept from DCP (Wang & Solomon 2019): DGCNN's edge features ``[h_j - h_i, h_i]`` over
each point's nearest neighbours, four shared 1x1 layers (64, 64, 128, 256 channels) each
followed by batch norm, ReLU and a max over the neighbours, the four maxima concatenated
and projected to ``emb_dims``; the "Attention is all you need" encoder-decoder (pre-norm
residual blocks, multi-head attention, position-wise feed-forward, no dropout).

Adapted for clouds of tens of padded points: the neighbourhood size follows each cloud's
real point count, neighbours are real points only; norm statistics, max-pools and
attention keys ignore padded nodes, so padding cannot change a real point's output.
The norm after each layer is DCP's batch norm (``batch``) or, by default, the same
standardisation with per-pair statistics (``pair``: both clouds of the pair pooled) or
per-cloud ones (``instance``): batch statistics are computed afresh in every call during
training (each circular pass, each batch), but frozen at inference, and on the moved
source they differ pass by pass; measured, that mismatch made the passes drift apart at
test time on street_sim (RTE 3.6 m after pass 1, 8.3 m after pass 5).
"""
from __future__ import annotations

import math

import torch
from torch import nn

from bench import geometry as G

Tensor = torch.Tensor


class MaskedBatchNorm(nn.Module):
    """``BatchNorm`` over the last axis whose statistics count only entries where
    ``mask`` is True. ``x (..., C)``, ``mask (...)`` bool -> ``(..., C)``.
    In eval mode the running statistics are used, as ``nn.BatchNorm1d`` does."""

    def __init__(self, channels: int, momentum: float = 0.1, eps: float = 1e-5):
        super().__init__()
        self.momentum, self.eps = float(momentum), float(eps)
        self.weight = nn.Parameter(torch.ones(channels))
        self.bias = nn.Parameter(torch.zeros(channels))
        self.register_buffer("running_mean", torch.zeros(channels))
        self.register_buffer("running_var", torch.ones(channels))

    def forward(self, x: Tensor, mask: Tensor) -> Tensor:
        m = mask.to(x.dtype)[..., None]
        n = m.sum()
        if self.training and n > 1:
            flat_x = torch.where(mask[..., None], x, torch.zeros_like(x)).reshape(-1, x.shape[-1])
            flat_m = m.reshape(-1, 1)
            mean = flat_x.sum(0) / n
            var = ((flat_x - mean).square() * flat_m).sum(0) / n
            with torch.no_grad():
                self.running_mean.lerp_(mean.detach(), self.momentum)
                self.running_var.lerp_(var.detach() * n / (n - 1), self.momentum)
        else:
            mean, var = self.running_mean, self.running_var
        return (x - mean) * torch.rsqrt(var + self.eps) * self.weight + self.bias


class MaskedInstanceNorm(nn.Module):
    """Batch norm's per-channel standardisation with the statistics of one cloud's real
    points (edges) only, in training and inference alike. ``x (B, ..., C)``, ``mask (B, ...)``."""

    def __init__(self, channels: int, eps: float = 1e-5):
        super().__init__()
        self.eps = float(eps)
        self.weight = nn.Parameter(torch.ones(channels))
        self.bias = nn.Parameter(torch.zeros(channels))

    def forward(self, x: Tensor, mask: Tensor) -> Tensor:
        """``x`` must be finite everywhere (padding carries finite values, never NaN)."""
        B, C = x.shape[0], x.shape[-1]
        flat = x.reshape(B, -1, C)
        m = mask.to(x.dtype).reshape(B, -1, 1)
        n = m.sum(1, keepdim=True).clamp_min(1.0)
        xm = flat * m
        mean = xm.sum(1, keepdim=True) / n
        var = ((xm * flat).sum(1, keepdim=True) / n - mean.square()).clamp_min(0.0)
        scale = torch.rsqrt(var + self.eps) * self.weight
        shape = (B,) + (1,) * (x.dim() - 2) + (C,)
        return x * scale.reshape(shape) + (self.bias - mean * scale).reshape(shape)


def make_norm(kind: str, channels: int) -> nn.Module:
    """``batch`` (DCP's, masked), ``instance`` (per cloud, masked) or ``pair`` (per pair of
    clouds, masked; see :meth:`DGCNN.joint`)."""
    if kind == "batch":
        return MaskedBatchNorm(channels)
    if kind in ("instance", "pair"):  # "pair": DGCNN.joint pools both clouds' statistics
        return MaskedInstanceNorm(channels)
    raise ValueError(f"norm must be 'batch', 'instance' or 'pair', got {kind!r}")


def neighbourhood(x: Tensor, mask: Tensor, k_max: int) -> tuple[Tensor, Tensor, Tensor]:
    """The input-aware k-NN graph of DCP's DGCNN.

    Each cloud ``b`` uses ``k_b = min(k_max, n_b - 1)`` neighbours besides the point
    itself (``n_b`` its real points), so a neighbourhood never holds more than the cloud's
    real points; neighbours are searched among real points only (``G.knn``'s ``ref_mask``).

    Args:
        x: ``(B, N, 3)`` points; mask: ``(B, N)`` bool, True for real points.
    Returns:
        ``idx (B, N, K+1)`` neighbour indices (slot 0: the nearest, the point itself or a
        duplicate of it), ``valid (B, N, K+1)`` bool (slot ``j`` used iff ``j <= k_b``;
        unused slots repeat slot 0's index, so they never name a padded node) and
        ``k (B,)`` long, the per-cloud ``k_b``. ``K = max_b k_b``.
    """
    n_real = mask.sum(-1)
    k = (n_real - 1).clamp(min=0, max=int(k_max))
    K = int(k.max()) if k.numel() else 0
    _, idx = G.knn(x, K + 1, mask=mask)  # (B, N, K+1), nearest first, self included
    slot = torch.arange(K + 1, device=x.device)
    valid = slot[None, None, :] <= k[:, None, None]
    idx = torch.where(valid, idx, idx[..., :1])
    return idx, valid.expand(idx.shape), k


class DGCNN(nn.Module):
    """DCP's DGCNN embedding: one k-NN graph on the coordinates, EdgeConv layers on it.

    ``forward(x (B, N, 3), h (B, N, C_in), mask (B, N))`` -> ``(B, N, emb_dims)``, where
    ``h`` is the per-point input (normalised coordinates, plus node features when used).
    ``norm``: see :func:`make_norm`; with ``pair`` call :meth:`joint` (both clouds at once).
    """

    def __init__(self, in_dim: int, channels=(64, 64, 128, 256), emb_dims: int = 512, k: int = 20,
                 norm: str = "batch"):
        super().__init__()
        self.k = int(k)
        dims = [2 * int(in_dim), *[int(c) for c in channels]]
        self.convs = nn.ModuleList(nn.Linear(a, b, bias=False) for a, b in zip(dims[:-1], dims[1:]))
        self.norms = nn.ModuleList(make_norm(norm, b) for b in dims[1:])
        self.out = nn.Linear(sum(dims[1:]), int(emb_dims), bias=False)
        self.out_norm = make_norm(norm, int(emb_dims))

    def graph(self, x: Tensor, mask: Tensor, K: int | None = None) -> tuple[Tensor, Tensor]:
        """:func:`neighbourhood` ``(idx, valid)``, padded to ``K + 1`` slots if given (extra
        slots repeat slot 0, unused). A rigid motion keeps the graph: one per cloud suffices."""
        idx, valid, _ = neighbourhood(x, mask, self.k)
        extra = 0 if K is None else K + 1 - idx.shape[2]
        if extra > 0:
            idx = torch.cat([idx, idx[..., :1].expand(-1, -1, extra)], 2)
            valid = torch.cat([valid, torch.zeros_like(valid[..., :1]).expand(-1, -1, extra)], 2)
        return idx, valid

    @staticmethod
    def edges(h: Tensor, idx: Tensor) -> Tensor:
        """EdgeConv's edge features ``[h_j - h_i, h_i]``: ``h (B, N, C)`` -> ``(B, N, K+1, 2C)``."""
        nb = G.gather_points(h, idx)
        centre = h[:, :, None, :].expand_as(nb)
        return torch.cat([nb - centre, centre], -1)

    def layers(self, e: Tensor, valid: Tensor, mask: Tensor) -> Tensor:
        """The EdgeConv layers on edge features ``e (B, N, K+1, 2C)`` -> ``(B, N, emb_dims)``.
        Unused slots repeat slot 0's edge, so the max over slots needs no mask."""
        edge_mask = valid & mask[:, :, None]  # statistics over real points' used edges
        pooled = []
        for conv, norm in zip(self.convs, self.norms):
            e = torch.relu(norm(conv(e), edge_mask))
            pooled.append(e.max(2).values)
        f = self.out(torch.cat(pooled, -1))
        return torch.relu(self.out_norm(f, mask))

    def forward(self, x: Tensor, h: Tensor, mask: Tensor) -> Tensor:
        idx, valid = self.graph(x, mask)
        return self.layers(self.edges(h, idx), valid, mask)

    def joint(self, ex: Tensor, vx: Tensor, mx: Tensor, ey: Tensor, vy: Tensor, my: Tensor) -> tuple[Tensor, Tensor]:
        """Both clouds of each pair in one pass (edge features and slots from :meth:`edges`
        and :meth:`graph`, with the same slot count), so that a per-cloud norm (``pair``)
        takes its statistics over the pair's real points: the two embeddings share one
        frame and the source's offset from the target stays visible. ``(B, N, d)``, ``(B, M, d)``."""
        f = self.layers(torch.cat([ex, ey], 1), torch.cat([vx, vy], 1), torch.cat([mx, my], 1))
        return f[:, : ex.shape[1]], f[:, ex.shape[1]:]


class MultiHeadAttention(nn.Module):
    """Scaled dot-product attention with ``heads`` heads; padded keys are masked.
    ``q (B, Nq, d)``, ``kv (B, Nk, d)``, ``key_mask (B, Nk)`` -> ``(B, Nq, d)``."""

    def __init__(self, d: int, heads: int):
        super().__init__()
        if d % heads:
            raise ValueError(f"emb_dims={d} must be divisible by n_heads={heads}")
        self.h, self.dk = int(heads), d // int(heads)
        self.q, self.k, self.v, self.o = (nn.Linear(d, d) for _ in range(4))

    def forward(self, q: Tensor, kv: Tensor, key_mask: Tensor) -> Tensor:
        B, Nq, d = q.shape

        def split(t: Tensor) -> Tensor:
            return t.reshape(B, t.shape[1], self.h, self.dk).transpose(1, 2)

        Q, K, V = split(self.q(q)), split(self.k(kv)), split(self.v(kv))
        scores = Q @ K.transpose(-1, -2) / math.sqrt(self.dk)
        scores = scores.masked_fill(~key_mask[:, None, None, :], float("-inf"))
        att = torch.nan_to_num(scores.softmax(-1))  # a cloud with no real point attends to nothing
        return self.o((att @ V).transpose(1, 2).reshape(B, Nq, d))


class FeedForward(nn.Module):
    def __init__(self, d: int, ff: int):
        super().__init__()
        self.w1, self.w2 = nn.Linear(d, ff), nn.Linear(ff, d)

    def forward(self, x: Tensor) -> Tensor:
        return self.w2(torch.relu(self.w1(x)))


class EncoderLayer(nn.Module):
    """Pre-norm block: self-attention, feed-forward, each ``x + f(norm(x))``."""

    def __init__(self, d: int, heads: int, ff: int):
        super().__init__()
        self.attn, self.ff = MultiHeadAttention(d, heads), FeedForward(d, ff)
        self.n1, self.n2 = nn.LayerNorm(d), nn.LayerNorm(d)

    def forward(self, x: Tensor, mask: Tensor) -> Tensor:
        y = self.n1(x)
        x = x + self.attn(y, y, mask)
        return x + self.ff(self.n2(x))


class DecoderLayer(nn.Module):
    """Pre-norm block: self-attention, attention to the other cloud's memory, feed-forward."""

    def __init__(self, d: int, heads: int, ff: int):
        super().__init__()
        self.self_attn, self.src_attn = MultiHeadAttention(d, heads), MultiHeadAttention(d, heads)
        self.ff = FeedForward(d, ff)
        self.n1, self.n2, self.n3 = nn.LayerNorm(d), nn.LayerNorm(d), nn.LayerNorm(d)

    def forward(self, x: Tensor, mask: Tensor, memory: Tensor, memory_mask: Tensor) -> Tensor:
        y = self.n1(x)
        x = x + self.self_attn(y, y, mask)
        x = x + self.src_attn(self.n2(x), memory, memory_mask)
        return x + self.ff(self.n3(x))


class Transformer(nn.Module):
    """DCP-v2's pointer: ``phi_x = f_x + decoder(f_x, encoder(f_y))`` and symmetrically
    for ``y`` (one shared encoder-decoder, ``blocks`` layers each, final layer norms)."""

    def __init__(self, d: int, blocks: int = 1, heads: int = 4, ff: int = 1024):
        super().__init__()
        self.enc = nn.ModuleList(EncoderLayer(d, heads, ff) for _ in range(int(blocks)))
        self.dec = nn.ModuleList(DecoderLayer(d, heads, ff) for _ in range(int(blocks)))
        self.enc_norm, self.dec_norm = nn.LayerNorm(d), nn.LayerNorm(d)

    def attend(self, x: Tensor, mx: Tensor, y: Tensor, my: Tensor) -> Tensor:
        """``x``'s update from attending to itself and to ``y``: ``(B, N, d)``."""
        mem = y
        for layer in self.enc:
            mem = layer(mem, my)
        mem = self.enc_norm(mem)
        out = x
        for layer in self.dec:
            out = layer(out, mx, mem, my)
        return self.dec_norm(out)

    def forward(self, fx: Tensor, mx: Tensor, fy: Tensor, my: Tensor) -> tuple[Tensor, Tensor]:
        return fx + self.attend(fx, mx, fy, my), fy + self.attend(fy, my, fx, mx)
