"""DiffICP's network: shared per-point MLPs (widths ``hidden`` and ``2 * hidden``: the paper's
64 and 128), a masked softmax similarity match over the target and a per-point confidence.

Shapes: ``B`` pairs, ``N`` source and ``M`` target points, ``C`` input channels, ``H = hidden``.
"""
from __future__ import annotations

import math

import torch
from torch import nn

Tensor = torch.Tensor


def masked_max(x: Tensor, mask: Tensor) -> Tensor:
    """Max over the points of ``x (B, N, D)`` where ``mask (B, N)``; zeros for an empty cloud."""
    out = x.masked_fill(~mask[..., None], float("-inf")).amax(1)
    return torch.where(torch.isfinite(out), out, torch.zeros_like(out))


def pairwise_lengths(x: Tensor) -> Tensor:
    """``x (B, N, 3)`` -> ``(B, N, N)`` distances, with a finite gradient at zero length."""
    d = x[:, :, None, :] - x[:, None, :, :]
    return (d.square().sum(-1) + 1e-12).sqrt()


def length_consistency(src: Tensor, soft_tgt: Tensor, valid: Tensor, weight: Tensor, sigma: float) -> Tensor:
    """Pairwise-length consistency of the soft correspondences ``src_i -> soft_tgt_i`` (a rigid
    motion keeps every length): ``score_i = sum_k a_k exp(-(|s_i - s_k| - |t_i - t_k|)^2 / (2 sigma^2))
    / sum_k a_k`` over the other valid points ``k``, with weights ``a = weight (B, N)``.
    ``src``/``soft_tgt`` ``(B, N, 3)`` in the same (normalised) units as ``sigma`` -> ``(B, N)``."""
    kappa = torch.exp(-(pairwise_lengths(src) - pairwise_lengths(soft_tgt)).square() / (2 * sigma ** 2))
    N = src.shape[1]
    other = valid[:, None, :] & ~torch.eye(N, dtype=torch.bool, device=src.device)
    a = torch.where(other, weight[:, None, :].expand_as(kappa), torch.zeros_like(kappa))
    return (a * kappa).sum(-1) / a.sum(-1).clamp_min(1e-6)


class PointEncoder(nn.Module):
    """Per-point features, shared by source and target: the paper's MLPs of widths 64 and 128.

    ``C -> H -> 2H`` (Linear, LayerNorm, ReLU each), then a linear ``2H -> 2H`` head whose output,
    L2-normalised, is the matching feature. With ``global_feat`` the head also sees the cloud's
    masked max-pool of the ``2H`` features (PointNet-style context; ``4H -> 2H``)."""

    def __init__(self, in_dim: int, hidden: int, global_feat: bool = False):
        super().__init__()
        H = int(hidden)
        self.global_feat = bool(global_feat)
        self.local = nn.Sequential(
            nn.Linear(in_dim, H), nn.LayerNorm(H), nn.ReLU(),
            nn.Linear(H, 2 * H), nn.LayerNorm(2 * H), nn.ReLU(),
        )
        self.head = nn.Linear(4 * H if self.global_feat else 2 * H, 2 * H)

    def forward(self, x: Tensor, valid: Tensor) -> Tensor:
        """``x (B, N, C)``, ``valid (B, N)`` -> unit features ``(B, N, 2H)`` (zero where invalid)."""
        h = self.local(x)
        if self.global_feat:
            g = masked_max(h, valid)
            h = torch.cat([h, g[:, None].expand_as(h)], -1)
        f = nn.functional.normalize(self.head(h), dim=-1)
        return torch.where(valid[..., None], f, torch.zeros_like(f))


class DiffICPNet(nn.Module):
    """Encoder + soft correspondence selection.

    ``forward(x_src, x_tgt, valid_src, valid_tgt, pos_src=None, pos_tgt=None)``: input channels
    ``(B, N, C)`` / ``(B, M, C)``, validity masks ``(B, N)`` / ``(B, M)``, and (for the
    length-consistency evidence) the normalised coordinates ``(B, N, 3)`` / ``(B, M, 3)``. Returns

    * ``log_p (B, N, M)``: log-softmax over the valid target points of the cosine similarity of
      the features divided by a temperature (learned, initialised at ``temperature``); ``-inf``
      (probability exactly 0) at invalid targets;
    * ``conf (B, N)`` in (0, 1): each source point's confidence of having a counterpart, a linear
      layer and a sigmoid over its feature and the evidence of its match: the best match
      probability, the best similarity, the cycle score ``sum_j p_ij q_ji`` (``q``: the softmax over
      the valid sources) and, with ``consistency_sigma > 0``, the pairwise-length consistency of its
      soft correspondence with the others' (:func:`length_consistency`; not in the paper); zero at
      invalid source points. It is the point's Procrustes weight.
    """

    def __init__(self, in_dim: int, hidden: int = 64, global_feat: bool = False, temperature: float = 0.1,
                 learn_temperature: bool = True, consistency_sigma: float = 0.0):
        super().__init__()
        self.encoder = PointEncoder(in_dim, hidden, global_feat)
        self.consistency_sigma = float(consistency_sigma)
        self.confidence = nn.Linear(2 * int(hidden) + 3 + int(self.consistency_sigma > 0), 1)
        log_t = torch.tensor(math.log(float(temperature)))
        if learn_temperature:
            self.log_temperature = nn.Parameter(log_t)
        else:
            self.register_buffer("log_temperature", log_t)

    def temperature(self) -> Tensor:
        return self.log_temperature.clamp(math.log(1e-3), math.log(10.0)).exp()

    def forward(self, x_src: Tensor, x_tgt: Tensor, valid_src: Tensor, valid_tgt: Tensor,
                pos_src: Tensor | None = None, pos_tgt: Tensor | None = None) -> tuple[Tensor, Tensor]:
        f_s = self.encoder(x_src, valid_src)
        f_t = self.encoder(x_tgt, valid_tgt)
        sim = f_s @ f_t.transpose(1, 2)  # (B, N, M) cosine similarity
        pair = valid_src[:, :, None] & valid_tgt[:, None, :]
        logits = sim / self.temperature()
        log_p = torch.log_softmax(logits.masked_fill(~valid_tgt[:, None, :], float("-inf")), -1)
        # a pair with no valid target: every row -inf -> NaN; make it "no mass anywhere"
        log_p = torch.where(valid_tgt.any(-1)[:, None, None], log_p, torch.full_like(log_p, float("-inf")))
        p = log_p.exp()
        # evidence of a counterpart: the best match probability, the best similarity and the cycle
        # score sum_j p_ij q_ji (q: the softmax the other way, over the valid source points)
        best = p.amax(-1, keepdim=True)
        top = sim.masked_fill(~pair, -1.0).amax(-1, keepdim=True)
        q = torch.softmax(logits.masked_fill(~valid_src[:, :, None], -1e9), 1)
        cycle = torch.where(pair, p * q, torch.zeros_like(p)).sum(-1, keepdim=True)
        evidence = [f_s, best, top, cycle]
        if self.consistency_sigma > 0:
            if pos_src is None or pos_tgt is None:
                raise ValueError("consistency_sigma > 0 needs pos_src (B, N, 3) and pos_tgt (B, M, 3)")
            evidence.append(length_consistency(pos_src, p @ pos_tgt, valid_src, best[..., 0],
                                               self.consistency_sigma)[..., None])
        conf = torch.sigmoid(self.confidence(torch.cat(evidence, -1)))[..., 0]
        return log_p, torch.where(valid_src, conf, torch.zeros_like(conf))
