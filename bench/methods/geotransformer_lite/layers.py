"""Encoder and transformer layers.

* :class:`LinearEncoder`: the paper's stand-in for KPConv-FPN, three linear layers with
  layer norm, ReLU and dropout (as NAR-*ICP's encoders), per point.
* :class:`MultiHeadAttention`: GeoTransformer's ``RPEMultiHeadAttention`` when ``rpe``
  (the geometric embedding, projected per head, enters the logits:
  ``(q_i . k_j + q_i . p_ij) / sqrt(d_head)``), else plain attention (cross blocks).
* :class:`TransformerLayer`: attention -> linear -> dropout -> residual + LayerNorm, then
  the feed-forward ``d -> 2d -> d`` with ReLU, residual + LayerNorm (the original's
  ``RPEAttentionLayer`` + ``AttentionOutput``).

Masks: keys at padded slots get a large negative logit (never ``-inf``, so a row without
real keys stays finite): their weight is exactly 0 whenever one real key exists.
"""
from __future__ import annotations

import math

import torch
from torch import nn

Tensor = torch.Tensor

_NEG = -1e9


class LinearEncoder(nn.Module):
    """``(B, N, in_dim)`` -> ``(B, N, out_dim)``: Linear-LN-ReLU-Dropout x2, then Linear."""

    def __init__(self, in_dim: int, hidden: int, out_dim: int, dropout: float = 0.0):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(in_dim, hidden), nn.LayerNorm(hidden), nn.ReLU(), nn.Dropout(dropout),
            nn.Linear(hidden, hidden), nn.LayerNorm(hidden), nn.ReLU(), nn.Dropout(dropout),
            nn.Linear(hidden, out_dim),
        )

    def forward(self, x: Tensor) -> Tensor:
        return self.net(x)


class MultiHeadAttention(nn.Module):
    """Multi-head attention of ``x (B, N, C)`` over ``memory (B, M, C)``; with ``rpe`` the
    embedding ``pos (B, N, M, C)`` adds ``q . proj_p(pos)`` to the logits."""

    def __init__(self, dim: int, heads: int, rpe: bool, dropout: float = 0.0):
        super().__init__()
        if dim % heads:
            raise ValueError(f"hidden width {dim} is not a multiple of {heads} heads")
        self.heads, self.d_head = heads, dim // heads
        self.q, self.k, self.v = nn.Linear(dim, dim), nn.Linear(dim, dim), nn.Linear(dim, dim)
        self.p = nn.Linear(dim, dim) if rpe else None
        self.drop = nn.Dropout(dropout)

    def _split(self, x: Tensor) -> Tensor:  # (B, L, C) -> (B, H, L, c)
        return x.reshape(*x.shape[:2], self.heads, self.d_head).transpose(1, 2)

    def forward(self, x: Tensor, memory: Tensor, key_mask: Tensor, pos: Tensor | None = None) -> Tensor:
        q, k, v = self._split(self.q(x)), self._split(self.k(memory)), self._split(self.v(memory))
        logits = q @ k.transpose(-1, -2)  # (B, H, N, M)
        if self.p is not None:
            if pos is None:
                raise ValueError("RPE attention needs the geometric embedding")
            # q . (W_p r + b_p) = (W_p^T q) . r + q . b_p: the same logits as projecting the
            # (B, N, M, C) embedding per layer, at 1/d_head of the cost
            W = self.p.weight.reshape(self.heads, self.d_head, -1)  # (H, c, C)
            qw = torch.einsum("bhnc,hcC->bhnC", q, W)
            qb = (q * self.p.bias.reshape(self.heads, 1, self.d_head)).sum(-1, keepdim=True)  # (B, H, N, 1)
            logits = logits + torch.einsum("bhnC,bnmC->bhnm", qw, pos) + qb
        logits = logits / math.sqrt(self.d_head)
        logits = logits.masked_fill(~key_mask[:, None, None, :], _NEG)
        attn = self.drop(torch.softmax(logits, -1))
        out = attn @ v  # (B, H, N, c)
        return out.transpose(1, 2).reshape(x.shape)


class TransformerLayer(nn.Module):
    """One self (``rpe=True``) or cross block: ``x (B, N, C)`` attends to ``memory (B, M, C)``."""

    def __init__(self, dim: int, heads: int, rpe: bool, dropout: float = 0.0):
        super().__init__()
        self.attn = MultiHeadAttention(dim, heads, rpe, dropout)
        self.lin = nn.Linear(dim, dim)
        self.norm1 = nn.LayerNorm(dim)
        self.ffn = nn.Sequential(nn.Linear(dim, 2 * dim), nn.ReLU(), nn.Linear(2 * dim, dim))
        self.norm2 = nn.LayerNorm(dim)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: Tensor, memory: Tensor, key_mask: Tensor, pos: Tensor | None = None) -> Tensor:
        x = self.norm1(x + self.drop(self.lin(self.attn(x, memory, key_mask, pos))))
        return self.norm2(x + self.drop(self.ffn(x)))
