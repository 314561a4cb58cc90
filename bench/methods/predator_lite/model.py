"""PredatorNet: KPFCNN encoder -> overlap-attention GNN -> KPFCNN decoder with skips ->
descriptor (``out_dim``), overlap score and saliency (matchability) score per point.

Kept from Predator (Huang et al. 2021): constant input features (ones, plus the node
features when used); the encoder ``simple, resnetb, [resnetb_strided, resnetb, resnetb] x
(stages - 1)`` with widths doubling per stage; a bottleneck to the GNN width; the GNN
(``self, cross, self``); ``proj_gnn`` / ``proj_score`` heads and the cross-overlap score
(each point's softmax-weighted average, over the other cloud, of its overlap logit, with a
learned temperature ``exp(eps) + 0.03``); the decoder taking ``[score, cross score, GNN
features]`` and the encoder's skip features; last unary to ``out_dim + 2``; descriptors
L2-normalised, scores through a sigmoid.

Adapted to tens of points: repeated points (``fixed_nodes: repeat``) count once (as
neighbours, attention keys and in norm statistics: :func:`layers.distinct_points`); no
subsampling (the paper's "finer subsampling": every point is kept), so a "strided" block
is a resnet block whose neighbourhood radius grows by ``radius_growth`` (the receptive
field the original's pooling gave) and "nearest upsampling" is the identity. The radius
is ``radius_mult`` x the median nearest-neighbour distance of each pair's real points
(see :func:`normalise_pair`).
"""
from __future__ import annotations

import torch
from torch import nn

from ...geometry import nn_spacing
from .gnn import OverlapGNN
from .layers import (ResnetBottleneck, SimpleBlock, Unary, distinct_points, kernel_correlations, kernel_points,
                     radius_neighbours)

Tensor = torch.Tensor


def normalise_pair(src: Tensor, tgt: Tensor, sm: Tensor, tm: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Each cloud centred on its own real points, both divided by one pair scale (the mean
    of their RMS radii), so that the two stay congruent. ``src (B, N, 3)``, ``tgt (B, M, 3)``,
    masks ``(B, N)`` / ``(B, M)`` -> normalised ``src``, ``tgt`` (padding set to 0), the
    pair's median nearest-neighbour spacing in normalised units ``(B,)`` and the scale ``(B,)``
    (metres per normalised unit)."""
    def centre(x, m):
        x = torch.where(m[..., None], x, torch.zeros_like(x))
        mu = x.sum(1, keepdim=True) / m.sum(1).clamp_min(1)[:, None, None].to(x.dtype)
        x = torch.where(m[..., None], x - mu, torch.zeros_like(x))
        rms = (x.square().sum(-1).sum(-1) / m.sum(1).clamp_min(1).to(x.dtype)).sqrt()
        return x, rms

    xs, rs = centre(src, sm)
    xt, rt = centre(tgt, tm)
    scale = (0.5 * (rs + rt)).clamp_min(1e-9)
    xs, xt = xs / scale[:, None, None], xt / scale[:, None, None]
    sp = torch.stack([nn_spacing(xs, sm), nn_spacing(xt, tm)], -1)
    sp = torch.nanmean(sp, -1)
    sp = torch.where(torch.isfinite(sp) & (sp > 0), sp, torch.full_like(sp, 0.25))  # fallback: about 64 points
    return xs, xt, sp, scale


class Encoder(nn.Module):
    """KPFCNN encoder without subsampling. Returns the last features and each stage's."""

    def __init__(self, in_dim: int, hidden: int, stages: int, blocks: int, radius_growth: float, norm: str = "batch",
                 **kp):
        super().__init__()
        self.radius_growth = float(radius_growth)
        self.kp = kp
        self.stages = nn.ModuleList()
        widths = [hidden * 2**s for s in range(stages)]
        self.widths = widths
        c = in_dim
        for s, w in enumerate(widths):
            if s == 0:  # simple + resnetb
                layers = [SimpleBlock(c, max(1, w // 2), norm, **kp), ResnetBottleneck(max(1, w // 2), w, norm, **kp)]
            else:  # resnetb "strided" (radius grows instead of subsampling) + `blocks` resnetb (original: 2)
                layers = [ResnetBottleneck(c, w, norm, **kp)]
                layers += [ResnetBottleneck(w, w, norm, **kp) for _ in range(blocks)]
            c = w
            self.stages.append(nn.ModuleList(layers))
        self.out_dim = c
        self.kp_ratio, self.sigma_ratio = kp["kp_ratio"], kp["sigma_ratio"]
        self.register_buffer("kernel", kernel_points(kp["num_kernel"]), persistent=False)

    def forward(self, x: Tensor, f: Tensor, mask: Tensor, distinct: Tensor,
                radius: Tensor) -> tuple[Tensor, list[Tensor]]:
        """``x (B, N, 3)``, ``f (B, N, C)``, ``mask`` / ``distinct (B, N)``, ``radius (B,)``."""
        skips = []
        for s, layers in enumerate(self.stages):
            r = radius * self.radius_growth**s
            # the kernel geometry is shared by every layer of a stage: h (B, N, K, N) once per stage;
            # neighbours: real points, one copy of each repeated point
            nb = radius_neighbours(x, mask, r, distinct)
            h = kernel_correlations(x, nb, r, self.kernel, self.kp_ratio, self.sigma_ratio)
            for layer in layers:
                f = layer(h, f, mask, distinct)
            skips.append(f)
        return f, skips


class PredatorNet(nn.Module):
    """See the module docstring. ``forward(xs (B, N, 3), xt (B, M, 3), ms (B, N), mt (B, M),
    radius (B,), fs_in (B, N, F) | None, ft_in (B, M, F) | None)`` -> dict of ``desc_s (B, N, D)``,
    ``desc_t``, ``overlap_s (B, N)``, ``overlap_t``, ``saliency_s``, ``saliency_t`` (probabilities),
    their logits, and ``distinct_s`` / ``distinct_t`` (one copy of each repeated real point)."""

    def __init__(self, hidden: int = 32, stages: int = 2, blocks: int = 1, gnn_dim: int = 64, out_dim: int = 32,
                 gnn_layers: tuple[str, ...] = ("self", "cross", "self"), gnn_k: int = 10, heads: int = 4,
                 num_kernel: int = 15, kp_ratio: float = 0.6, sigma_ratio: float = 0.5, radius_growth: float = 2.0,
                 norm: str = "batch", feat_dim: int = 0):
        super().__init__()
        kp = {"num_kernel": int(num_kernel), "kp_ratio": float(kp_ratio), "sigma_ratio": float(sigma_ratio)}
        self.feat_dim = int(feat_dim)
        self.encoder = Encoder(1 + self.feat_dim, int(hidden), int(stages), int(blocks), radius_growth, norm, **kp)
        self.bottleneck = nn.Linear(self.encoder.out_dim, gnn_dim)
        self.gnn = OverlapGNN(gnn_dim, tuple(gnn_layers), gnn_k, heads)
        self.proj_gnn = nn.Linear(gnn_dim, gnn_dim)
        self.proj_score = nn.Linear(gnn_dim, 1)
        self.epsilon = nn.Parameter(torch.tensor(-5.0))
        self.decoder = nn.ModuleList()
        c = gnn_dim + 2
        for w in reversed(self.encoder.widths[:-1]):  # nearest upsampling is the identity: concat skip, unary
            self.decoder.append(Unary(c + w, w, norm=norm))
            c = w
        self.last = nn.Linear(c, out_dim + 2)
        self.out_dim = int(out_dim)

    def _inputs(self, m: Tensor, feat: Tensor | None) -> Tensor:
        ones = m[..., None].to(torch.get_default_dtype())
        if self.feat_dim:
            feat = torch.nan_to_num(feat.to(ones.dtype))
            f = torch.where(m[..., None], feat, torch.zeros_like(feat))
            ones = torch.cat([ones, f], -1)
        return ones

    def forward(self, xs, xt, ms, mt, radius, fs_in=None, ft_in=None) -> dict[str, Tensor]:
        B, N, M = xs.shape[0], xs.shape[1], xt.shape[1]
        L = max(N, M)
        pad = lambda a, n: nn.functional.pad(a, (0, 0, 0, L - n)) if a.dim() == 3 else nn.functional.pad(a, (0, L - n))
        x = torch.cat([pad(xs, N), pad(xt, M)])  # both clouds through one encoder: (2B, L, 3)
        m = torch.cat([pad(ms, N), pad(mt, M)])
        u = distinct_points(x, m)  # one copy of each repeated point
        us, ut = u[:B, :N], u[B:, :M]
        f_in = torch.cat([pad(self._inputs(ms, fs_in), N), pad(self._inputs(mt, ft_in), M)])
        f, skips = self.encoder(x, f_in, m, u, torch.cat([radius, radius]))
        g = self.bottleneck(f)
        gs, gt = self.gnn(g[:B, :N], g[B:, :M], xs, xt, ms, mt, us, ut)
        gs, gt = self.proj_gnn(gs), self.proj_gnn(gt)
        ss, st = self.proj_score(gs)[..., 0], self.proj_score(gt)[..., 0]
        ns, nt = nn.functional.normalize(gs, dim=-1), nn.functional.normalize(gt, dim=-1)
        temp = torch.exp(self.epsilon) + 0.03
        sim = ns @ nt.transpose(1, 2) / temp  # (B, N, M)
        a_st = torch.softmax(sim.masked_fill(~ut[:, None, :], float("-inf")), -1)
        a_ts = torch.softmax(sim.transpose(1, 2).masked_fill(~us[:, None, :], float("-inf")), -1)
        cs = (torch.nan_to_num(a_st) @ st[..., None])[..., 0]  # cross-overlap score of each source point
        ct = (torch.nan_to_num(a_ts) @ ss[..., None])[..., 0]
        x_s = torch.cat([ss[..., None], cs[..., None], gs], -1)
        x_t = torch.cat([st[..., None], ct[..., None], gt], -1)
        y = torch.cat([pad(x_s, N), pad(x_t, M)])
        for layer, skip in zip(self.decoder, reversed(skips[:-1])):
            y = layer(torch.cat([y, skip], -1), m, u)
        y = self.last(y)
        y = torch.where(m[..., None], y, torch.zeros_like(y))
        desc = nn.functional.normalize(y[..., : self.out_dim], dim=-1)
        over, sal = torch.sigmoid(y[..., self.out_dim]), torch.sigmoid(y[..., self.out_dim + 1])
        out = {}
        for key, v in (("desc", desc), ("overlap", over), ("saliency", sal),
                       ("overlap_logit", y[..., self.out_dim]), ("saliency_logit", y[..., self.out_dim + 1])):
            out[f"{key}_s"], out[f"{key}_t"] = v[:B, :N], v[B:, :M]
        out["distinct_s"], out["distinct_t"] = us, ut
        return out
