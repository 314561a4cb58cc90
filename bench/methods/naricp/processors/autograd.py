"""Autograd functions that keep the full graph's memory at ``O(B L^2 H)``
(:mod:`bench.methods.naricp.processors`): the chunked max-plus product of the target-target
triplets, and the first message layer that recomputes its input in backward."""
from __future__ import annotations

import torch
from torch.nn import functional as Fn

from .common import NEG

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
    def _pre(send: Tensor, recv: Tensor, cross: Tensor, N: int, out: Tensor | None = None) -> Tensor:
        pre = torch.add(send[:, :, None], recv[:, None, :], out=out)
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
        gr = _relu_grad_(g @ weight, r)
        del r
        return gr.sum(2), gr.sum(1), gr[:, :N, N:].contiguous(), g_w, g_b, None


class _MaxMessages(torch.autograd.Function):
    """The full graph's message layers and their max over the senders in one function:
    ``out[b, j] = max_i lin2(relu(lin1(relu(pre[b, i, j]))))`` without ``lin2``'s bias (it commutes with
    the max: the caller adds it to the ``(B, L, H)`` result), ``pre`` as :class:`_FirstMessageLayer`'s;
    senders ``i`` outside ``amask (B, L, L)`` (``None``: every pair) are left out. The same products as
    autograd's layers, with less memory traffic: the ReLUs and masks are applied in place, the second
    layer writes into the first's dead input, backward reuses the forward's buffers, recomputes ``pre``
    and runs the gradients of both ReLUs as one masking pass each. Kept for backward: the inputs, the
    hidden ``(B, L, L, H)`` activation and the arg-max indices (as before)."""

    @staticmethod
    def forward(ctx, send: Tensor, recv: Tensor, cross: Tensor, w1: Tensor, b1: Tensor, w2: Tensor,
                amask: Tensor | None, N: int) -> Tensor:
        B, L, H = send.shape
        buf = _FirstMessageLayer._pre(send, recv, cross, N).view(-1, H)
        hid = torch.relu_(torch.addmm(b1, buf, w1.t()))
        msgs = torch.mm(hid, w2.t(), out=buf).view(B, L, L, -1)  # pre is dead: its memory takes the messages
        if amask is not None:
            msgs.masked_fill_(~amask[..., None], NEG)
        out, idx = msgs.max(1)
        ctx.save_for_backward(send, recv, cross, w1, w2, hid, idx)
        ctx.N = N
        return out

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, g: Tensor):
        send, recv, cross, w1, w2, hid, idx = ctx.saved_tensors
        N = ctx.N
        B, L, H = send.shape
        # the max's gradient: each output's to its arg-max sender
        buf = g.new_zeros(B, L, L, g.shape[-1]).scatter_(1, idx[:, None], g[:, None]).view(-1, g.shape[-1])
        g_w2 = buf.t() @ hid
        g_hid = _relu_grad_(buf @ w2, hid)
        pre = _FirstMessageLayer._pre(send, recv, cross, N, out=buf.view(B, L, L, H)).view(-1, H)  # buf is dead
        g_w1, g_b1 = g_hid.t() @ pre, g_hid.sum(0)
        g_pre = _relu_grad_(torch.mm(g_hid, w1, out=hid), pre).view(B, L, L, H)  # hid is dead: its memory
        return g_pre.sum(2), g_pre.sum(1), g_pre[:, :N, N:].contiguous(), g_w1, g_b1, g_w2, None, None


def _relu_grad_(g: Tensor, out: Tensor) -> Tensor:
    """``g`` zeroed in place where ``out`` (a ReLU's output) is not positive: the ReLU's gradient."""
    return torch.ops.aten.threshold_backward.grad_input(g, out, 0, grad_input=g)


def max_messages(send: Tensor, recv: Tensor, cross: Tensor, w1: Tensor, b1: Tensor, w2: Tensor,
                 amask: Tensor | None, N: int) -> Tensor:
    """``(B, L, H)``: the max over the real senders of the full graph's messages (:class:`_MaxMessages`);
    ``send``, ``recv (B, L, H)``, ``cross (B, N, M, H)``, ``amask (B, L, L)`` or ``None`` for all pairs."""
    return _MaxMessages.apply(send, recv, cross, w1, b1, w2, amask, N)
