"""Autograd functions that keep the full graph's memory at ``O(B L^2 H)``
(:mod:`bench.methods.naricp.processors`): the chunked max-plus product of the target-target
triplets, and the first message layer that recomputes its input in backward."""
from __future__ import annotations

import torch
from torch.nn import functional as Fn

Tensor = torch.Tensor
#: elements of one chunk of the max-plus product (``B * N * chunk * M * F``)
MAX_PLUS_CHUNK = 1 << 22


class _MaxPlus(torch.autograd.Function):
    @staticmethod
    def forward(ctx, a: Tensor, c: Tensor, chunk: int) -> Tensor:
        B, I, J, F = a.shape
        K = c.shape[2]
        step = max(1, chunk // max(1, B * I * K * F))
        out = a.new_empty(B, J, K, F)
        idx = torch.empty(B, J, K, F, dtype=torch.long, device=a.device)
        for j0 in range(0, J, step):
            j1 = min(J, j0 + step)
            v, ix = (a[:, :, j0:j1, None, :] + c[:, :, None, :, :]).max(1)
            out[:, j0:j1], idx[:, j0:j1] = v, ix
        ctx.save_for_backward(idx)
        ctx.I = I
        return out

    @staticmethod
    def backward(ctx, g: Tensor):
        (idx,) = ctx.saved_tensors
        B, J, K, F = g.shape
        ga = gc = None
        if ctx.needs_input_grad[0]:  # ga[b, idx[b,j,k,f], j, f] += g[b, j, k, f]
            ga = g.new_zeros(B, ctx.I, J, F).scatter_add_(1, idx.transpose(1, 2), g.transpose(1, 2))
        if ctx.needs_input_grad[1]:  # gc[b, idx[b,j,k,f], k, f] += g[b, j, k, f]
            gc = g.new_zeros(B, ctx.I, K, F).scatter_add_(1, idx, g)
        return ga, gc, None


def max_plus(a: Tensor, c: Tensor, chunk: int = MAX_PLUS_CHUNK) -> Tensor:
    """``out[b, j, k, f] = max_i a[b, i, j, f] + c[b, i, k, f]`` (``a (B, I, J, F)``, ``c (B,
    I, K, F)``) in chunks of ``j`` of about ``chunk`` elements: peak memory ``O(B (J K + I
    chunk) F)``, never ``B I J K F``. Backward sends each output's gradient to its arg-max
    (one of them on ties). Mask an ``i`` out by filling ``a`` with ``NEG`` there."""
    return _MaxPlus.apply(a, c, chunk)


class _FirstMessageLayer(torch.autograd.Function):
    """``lin1(relu(pre))`` with ``pre[b, i, j] = send[b, i] + recv[b, j] (+ cross[b, i, j - N]
    for a source ``i`` and a target ``j``)``, ``(B, L, L, H)``; backward recomputes ``pre``
    (additions only) instead of keeping it: one ``(B, L, L, H)`` tensor less per step."""

    @staticmethod
    def _pre(send: Tensor, recv: Tensor, cross: Tensor, N: int) -> Tensor:
        pre = send[:, :, None] + recv[:, None, :]
        pre[:, :N, N:] += cross
        return torch.relu_(pre)

    @staticmethod
    def forward(ctx, send: Tensor, recv: Tensor, cross: Tensor, weight: Tensor, bias: Tensor, N: int) -> Tensor:
        ctx.save_for_backward(send, recv, cross, weight)
        ctx.N = N
        return Fn.linear(_FirstMessageLayer._pre(send, recv, cross, N), weight, bias)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, g: Tensor):
        send, recv, cross, weight = ctx.saved_tensors
        N = ctx.N
        r = _FirstMessageLayer._pre(send, recv, cross, N)
        g_w = g.flatten(0, 2).T @ r.flatten(0, 2)
        g_b = g.sum((0, 1, 2))
        gr = (g @ weight).masked_fill_(r <= 0, 0)
        del r
        return gr.sum(2), gr.sum(1), gr[:, :N, N:].contiguous(), g_w, g_b, None
