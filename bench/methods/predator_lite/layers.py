"""KPConv building blocks (Thomas et al. 2019) for clouds of tens of points, in plain torch.

Kept from the original: rigid kernel points, the linear correlation
``h(y, x_k) = max(0, 1 - |y - x_k| / sigma)`` and the convolution
``f_i = sum_{j in N(i)} sum_k h(x_j - x_i, x_k) W_k f_j`` over radius neighbourhoods
(the point itself included), and KPFCNN's ``simple`` / ``resnetb`` blocks.

Adapted: neighbourhoods are dense ``(B, N, N)`` masks (tens of points: no neighbour
lists, no subsampling); only real points are neighbours, and padded points have no
neighbours (their features are exact zeros). The kernel is a fixed symmetric
arrangement (centre + octahedron + cube corners for 15 points) instead of KPConv's
optimised dispositions. Batch norm is replaced by a *masked instance norm* (per cloud,
per channel, over real points only): batch statistics would mix padding and depend on
the batch.
"""
from __future__ import annotations

import math

import torch
from torch import nn

Tensor = torch.Tensor


def kernel_points(k: int) -> Tensor:
    """``(k, 3)`` unit-radius rigid kernel: the centre, then points on the unit sphere.

    15: centre + 6 octahedron vertices + 8 cube corners (KPConv's default count);
    7: centre + octahedron; otherwise centre + a Fibonacci sphere of ``k - 1`` points."""
    if k < 1:
        raise ValueError(f"kernel_points: k must be >= 1, got {k}")
    pts = [torch.zeros(3, dtype=torch.float64)]
    octa = torch.cat([torch.eye(3), -torch.eye(3)]).double()
    cube = torch.tensor([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], dtype=torch.float64)
    cube = cube / math.sqrt(3.0)
    if k == 15:
        return torch.cat([pts[0][None], octa, cube]).float()
    if k == 7:
        return torch.cat([pts[0][None], octa]).float()
    n = k - 1
    i = torch.arange(n, dtype=torch.float64) + 0.5
    phi = torch.acos(1 - 2 * i / max(n, 1))
    theta = math.pi * (1 + math.sqrt(5.0)) * i
    sph = torch.stack([torch.cos(theta) * torch.sin(phi), torch.sin(theta) * torch.sin(phi), torch.cos(phi)], -1)
    return torch.cat([pts[0][None], sph]).float()


def radius_neighbours(x: Tensor, mask: Tensor, radius: Tensor, candidates: Tensor | None = None) -> Tensor:
    """``(B, N, N)`` bool: ``j`` is a neighbour of ``i`` when both are real (``mask (B, N)``),
    ``j`` is a candidate (``candidates (B, N)``, default ``mask``: e.g. one copy of each repeated
    point) and ``|x_j - x_i| <= radius[b]``. ``x (B, N, 3)``, ``radius (B,)``."""
    d = torch.cdist(x, x)
    nb = d <= radius[:, None, None]
    cand = mask if candidates is None else candidates & mask
    return nb & mask[:, :, None] & cand[:, None, :]


def distinct_points(x: Tensor, mask: Tensor, tol: float = 1e-6) -> Tensor:
    """``(B, N)`` bool: real points of ``x (B, N, 3)`` with no real point at the same place
    (within ``tol``) at a lower index: one copy of each repeated point (``fixed_nodes: repeat``)."""
    same = (torch.cdist(x, x) <= tol) & mask[:, :, None] & mask[:, None, :]
    earlier = torch.ones_like(same[0]).tril(-1)  # (N, N): j < i
    return mask & ~(same & earlier).any(-1)


def masked_mean(x: Tensor, mask: Tensor, dim: int) -> Tensor:
    """Mean of ``x`` over ``dim`` where ``mask`` (broadcastable) is True; padding ignored."""
    m = mask.to(x.dtype)
    return torch.where(mask, x, torch.zeros_like(x)).sum(dim, keepdim=True) / m.sum(dim, keepdim=True).clamp_min(1.0)


def kernel_correlations(x: Tensor, neighbours: Tensor, radius: Tensor, kernel: Tensor, kp_ratio: float,
                        sigma_ratio: float) -> Tensor:
    """``h (B, N, K, N)``: ``h[b, i, k, j] = max(0, 1 - |x_j - x_i - x_k| / sigma)`` for neighbours
    ``j`` of ``i`` (0 elsewhere), kernel points ``x_k = kp_ratio * radius * kernel[k]`` and
    ``sigma = sigma_ratio * radius``. ``x (B, N, 3)``, ``neighbours (B, N, N)``, ``radius (B,)``,
    ``kernel (K, 3)`` unit kernel points. (Layout ``i, k, j``: one matmul per layer applies it.)"""
    kp = kernel.to(x.dtype)[None] * (kp_ratio * radius)[:, None, None]  # (B, K, 3)
    sigma = (sigma_ratio * radius).clamp_min(1e-12)[:, None, None, None]
    # |x_j - x_i - x_k|^2 = |x_j - x_i|^2 - 2 (x_j - x_i).x_k + |x_k|^2, without a (B, N, N, K, 3) tensor
    xx = (x * x).sum(-1)
    d2 = (xx[:, :, None] + xx[:, None, :] - 2.0 * x @ x.transpose(1, 2)).clamp_min(0.0)  # (B, i, j)
    xk = x @ kp.transpose(1, 2)  # (B, N, K): x_n . x_k
    kk = (kp * kp).sum(-1)  # (B, K)
    dist2 = d2[:, :, None, :] - 2.0 * (xk.transpose(1, 2)[:, None, :, :] - xk[:, :, :, None]) + kk[:, None, :, None]
    h = (1.0 - dist2.clamp_min(0.0).sqrt() / sigma).clamp_min(0.0)
    return h * neighbours[:, :, None, :].to(h.dtype)


def _mask_like(mask: Tensor, x: Tensor) -> Tensor:
    return mask.reshape(*mask.shape, *([1] * (x.dim() - mask.dim()))).to(x.dtype)  # (B, N[, 1], 1)


class MaskedInstanceNorm(nn.Module):
    """Instance norm of ``x (B, N, C)`` (or ``(B, N, K, C)``: edges) with statistics over the
    points of ``stat_mask`` (default ``mask``) of each cloud, an affine map, and the rows
    outside ``mask`` set to zero."""

    def __init__(self, channels: int, eps: float = 1e-5):
        super().__init__()
        self.eps = eps
        self.weight = nn.Parameter(torch.ones(channels))
        self.bias = nn.Parameter(torch.zeros(channels))

    def forward(self, x: Tensor, mask: Tensor, stat_mask: Tensor | None = None) -> Tensor:
        # x is finite everywhere (padding holds zeros or finite values): masking by a product is exact
        m = _mask_like(mask if stat_mask is None else stat_mask, x)
        dims = tuple(range(1, x.dim() - 1))
        cnt = (m.sum(dims, keepdim=True) * (x[0, 0].numel() // x.shape[-1])).clamp_min(1.0)
        mu = (x * m).sum(dims, keepdim=True) / cnt
        xc = x - mu
        var = (xc * m).square().sum(dims, keepdim=True) / cnt
        return (xc * torch.rsqrt(var + self.eps) * self.weight + self.bias) * _mask_like(mask, x)


class MaskedBatchNorm(nn.Module):
    """KPConv's batch norm over the points of ``stat_mask`` (default ``mask``) of the whole
    batch (running statistics in eval mode); rows outside ``mask`` set to zero."""

    def __init__(self, channels: int, momentum: float = 0.1, eps: float = 1e-5):
        super().__init__()
        self.eps, self.momentum = eps, float(momentum)
        self.weight = nn.Parameter(torch.ones(channels))
        self.bias = nn.Parameter(torch.zeros(channels))
        self.register_buffer("running_mean", torch.zeros(channels))
        self.register_buffer("running_var", torch.ones(channels))

    def forward(self, x: Tensor, mask: Tensor, stat_mask: Tensor | None = None) -> Tensor:
        if self.training:
            m = _mask_like(mask if stat_mask is None else stat_mask, x)
            dims = tuple(range(x.dim() - 1))
            cnt = (m.sum() * (x[0, 0].numel() // x.shape[-1])).clamp_min(1.0)
            mu = (x * m).sum(dims) / cnt
            var = ((x - mu) * m).square().sum(dims) / cnt
            with torch.no_grad():
                self.running_mean.lerp_(mu.detach(), self.momentum)
                self.running_var.lerp_(var.detach(), self.momentum)
        else:
            mu, var = self.running_mean, self.running_var
        return ((x - mu) * torch.rsqrt(var + self.eps) * self.weight + self.bias) * _mask_like(mask, x)


def make_norm(kind: str, channels: int) -> nn.Module:
    """``"batch"`` (KPConv's, masked) or ``"instance"`` (masked, per cloud)."""
    if kind == "batch":
        return MaskedBatchNorm(channels)
    if kind == "instance":
        return MaskedInstanceNorm(channels)
    raise ValueError(f"norm must be 'batch' or 'instance', got {kind!r}")


class KPConv(nn.Module):
    """Rigid kernel point convolution.

    ``kp_ratio``: radius of the kernel sphere as a fraction of the neighbourhood radius;
    ``sigma_ratio``: the kernel points' influence distance ``sigma`` as a fraction of it
    (KPConv: kernel radius 1.8 and extent 1.2 for a 2.5 neighbourhood, ~0.7 / 0.5)."""

    def __init__(self, in_dim: int, out_dim: int, num_kernel: int = 15, kp_ratio: float = 0.6,
                 sigma_ratio: float = 0.5):
        super().__init__()
        self.in_dim, self.out_dim = int(in_dim), int(out_dim)
        self.kp_ratio, self.sigma_ratio = float(kp_ratio), float(sigma_ratio)
        self.register_buffer("kernel", kernel_points(num_kernel), persistent=False)
        self.weight = nn.Parameter(torch.empty(num_kernel, self.in_dim, self.out_dim))
        nn.init.kaiming_uniform_(self.weight.view(num_kernel * self.in_dim, self.out_dim).T, a=math.sqrt(5))

    def correlations(self, x: Tensor, neighbours: Tensor, radius: Tensor) -> Tensor:
        """This layer's ``h (B, N, K, N)`` (see :func:`kernel_correlations`)."""
        return kernel_correlations(x, neighbours, radius, self.kernel, self.kp_ratio, self.sigma_ratio)

    def apply(self, h: Tensor, f: Tensor) -> Tensor:
        """``h (B, N, K, N)`` (:func:`kernel_correlations`), ``f (B, N, C_in)`` -> ``(B, N, C_out)``."""
        B, N, K, _ = h.shape
        agg = h.reshape(B, N * K, N) @ f  # (B, N K, C): sum over neighbours j, per kernel point k
        return agg.reshape(B, N, K * f.shape[-1]) @ self.weight.reshape(K * f.shape[-1], self.out_dim)

    def forward(self, x: Tensor, f: Tensor, mask: Tensor, radius: Tensor) -> Tensor:
        """``x (B, N, 3)``, ``f (B, N, C_in)``, ``mask (B, N)``, ``radius (B,)`` -> ``(B, N, C_out)``."""
        return self.apply(self.correlations(x, radius_neighbours(x, mask, radius), radius), f)


class Unary(nn.Module):
    """KPFCNN's unary block: linear -> norm -> LeakyReLU(0.1) (``act=False``: no activation)."""

    def __init__(self, in_dim: int, out_dim: int, act: bool = True, norm: str = "batch"):
        super().__init__()
        self.lin = nn.Linear(in_dim, out_dim, bias=False)
        self.norm = make_norm(norm, out_dim)
        self.act = act

    def forward(self, f: Tensor, mask: Tensor, stat: Tensor | None = None) -> Tensor:
        y = self.norm(self.lin(f), mask, stat)
        return nn.functional.leaky_relu(y, 0.1) if self.act else y


class SimpleBlock(nn.Module):
    """KPFCNN ``simple``: KPConv -> norm -> LeakyReLU."""

    def __init__(self, in_dim: int, out_dim: int, norm: str = "batch", **kp):
        super().__init__()
        self.conv = KPConv(in_dim, out_dim, **kp)
        self.norm = make_norm(norm, out_dim)

    def forward(self, h: Tensor, f: Tensor, mask: Tensor, stat: Tensor | None = None) -> Tensor:
        return nn.functional.leaky_relu(self.norm(self.conv.apply(h, f), mask, stat), 0.1)


class ResnetBottleneck(nn.Module):
    """KPFCNN ``resnetb``: unary (C/4) -> KPConv -> norm/act -> unary (C, no act), plus a
    unary shortcut when the width changes, then LeakyReLU."""

    def __init__(self, in_dim: int, out_dim: int, norm: str = "batch", **kp):
        super().__init__()
        mid = max(1, out_dim // 4)
        self.down = Unary(in_dim, mid, norm=norm) if in_dim != mid else None
        self.conv = KPConv(mid, mid, **kp)
        self.norm = make_norm(norm, mid)
        self.up = Unary(mid, out_dim, act=False, norm=norm)
        self.shortcut = Unary(in_dim, out_dim, act=False, norm=norm) if in_dim != out_dim else None

    def forward(self, h: Tensor, f: Tensor, mask: Tensor, stat: Tensor | None = None) -> Tensor:
        y = self.down(f, mask, stat) if self.down is not None else f
        y = nn.functional.leaky_relu(self.norm(self.conv.apply(h, y), mask, stat), 0.1)
        y = self.up(y, mask, stat)
        sc = self.shortcut(f, mask, stat) if self.shortcut is not None else f
        return nn.functional.leaky_relu(y + sc, 0.1)
