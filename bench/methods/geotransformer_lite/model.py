"""The GeoTransformer-lite network: per-point encoder, geometric transformer, Sinkhorn.

``forward(src (B, N, 3), tgt (B, M, 3), masks, features)``:

1. each cloud normalised on its own (:func:`normalise`: centred on its real points'
   centroid, divided by their RMS distance to it), padding zeroed;
2. :class:`~.layers.LinearEncoder` of ``[normalised xyz, node features]`` (``backbone_hidden``
   -> ``backbone_out``), then ``in_proj`` to the transformer width ``hidden``;
3. ``blocks`` alternating blocks, self first: a self block is GeoTransformer's RPE
   self-attention with each cloud's geometric structure embedding
   (:class:`~.embedding.GeometricStructureEmbedding`); a cross block updates the source from
   the target, then the target from the updated source, with shared weights (as the original);
4. ``out_proj`` to ``out_dim``: the point features ``f_s (B, N, D)``, ``f_t (B, M, D)``;
5. scores ``f_s f_t^T / sqrt(D)`` (the original's fine-level scores) -> log-Sinkhorn with a
   learnable dustbin -> ``log_plan (B, N + 1, M + 1)``.

``embed_units`` picks the frame of the geometric embedding: ``normalised`` (the clouds the
network sees, the paper's ``sigma_d = 3`` read in units of the cloud's RMS radius) or
``metres`` (the raw coordinates, the original's unit).
"""
from __future__ import annotations

import torch
from torch import nn

from .embedding import GeometricStructureEmbedding
from .layers import LinearEncoder, TransformerLayer
from .matching import LearnableSinkhorn

Tensor = torch.Tensor


def sanitise(x: Tensor, mask: Tensor) -> Tensor:
    """``x (B, N, C)`` with padded slots (and any non-finite value) set to 0."""
    return torch.where(mask[..., None], torch.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0), torch.zeros_like(x))


def normalise(x: Tensor, mask: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Centre and scale one cloud per pair on its real points: ``x (B, N, 3)`` ->
    ``(x - c) / s`` (padding 0), centre ``c (B, 1, 3)``, scale ``s (B, 1, 1)`` (RMS radius)."""
    x = sanitise(x, mask)
    m = mask.to(x.dtype)[..., None]
    cnt = m.sum(1, keepdim=True).clamp_min(1)
    c = (x * m).sum(1, keepdim=True) / cnt
    s = (((x - c).square().sum(-1, keepdim=True) * m).sum(1, keepdim=True) / cnt).sqrt().clamp_min(1e-6)
    return torch.where(mask[..., None], (x - c) / s, torch.zeros_like(x)), c, s


class GeoTransformerLiteNet(nn.Module):
    def __init__(self, feat_dim: int = 0, backbone_hidden: int = 64, backbone_out: int = 256, hidden: int = 128,
                 out_dim: int = 256, num_heads: int = 8, blocks: int = 8, sigma_d: float = 3.0,
                 sigma_a: float = 8.0, angle_k: int = 5, embed_units: str = "normalised", dropout: float = 0.1,
                 sinkhorn_iterations: int = 100):
        super().__init__()
        if embed_units not in ("normalised", "metres"):
            raise ValueError(f"embed_units must be 'normalised' or 'metres', got {embed_units!r}")
        self.feat_dim, self.embed_units, self.out_dim = int(feat_dim), embed_units, int(out_dim)
        self.encoder = LinearEncoder(3 + self.feat_dim, backbone_hidden, backbone_out, dropout)
        self.in_proj = nn.Linear(backbone_out, hidden)
        self.embedding = GeometricStructureEmbedding(hidden, sigma_d, sigma_a, angle_k)
        self.kinds = ["self" if b % 2 == 0 else "cross" for b in range(int(blocks))]
        self.layers = nn.ModuleList(TransformerLayer(hidden, num_heads, rpe=(k == "self")) for k in self.kinds)
        self.out_proj = nn.Linear(hidden, out_dim)
        self.sinkhorn = LearnableSinkhorn(sinkhorn_iterations)

    def features(self, src: Tensor, tgt: Tensor, src_mask: Tensor, tgt_mask: Tensor,
                 src_feat: Tensor | None = None, tgt_feat: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Point features ``(B, N, D)``, ``(B, M, D)`` of ``src (B, N, 3)`` and ``tgt (B, M, 3)``."""
        xs, cs, _ = normalise(src, src_mask)
        xt, ct, _ = normalise(tgt, tgt_mask)
        if self.embed_units == "normalised":
            es, et = xs, xt
        else:
            es, et = sanitise(src, src_mask) - cs, sanitise(tgt, tgt_mask) - ct
            es, et = sanitise(es, src_mask), sanitise(et, tgt_mask)
        pos_s, pos_t = self.embedding(es, src_mask), self.embedding(et, tgt_mask)
        in_s, in_t = xs, xt
        if self.feat_dim:
            if src_feat is None or tgt_feat is None:
                raise ValueError("this model was built with node features; the batch has none")
            in_s = torch.cat([xs, sanitise(src_feat.to(xs.dtype), src_mask)], -1)
            in_t = torch.cat([xt, sanitise(tgt_feat.to(xt.dtype), tgt_mask)], -1)
        fs, ft = self.in_proj(self.encoder(in_s)), self.in_proj(self.encoder(in_t))
        for kind, layer in zip(self.kinds, self.layers):
            if kind == "self":
                fs, ft = layer(fs, fs, src_mask, pos_s), layer(ft, ft, tgt_mask, pos_t)
            else:
                fs = layer(fs, ft, tgt_mask)
                ft = layer(ft, fs, src_mask)
        return self.out_proj(fs), self.out_proj(ft)

    def forward(self, src: Tensor, tgt: Tensor, src_mask: Tensor, tgt_mask: Tensor,
                src_feat: Tensor | None = None, tgt_feat: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor]:
        """-> ``f_s (B, N, D)``, ``f_t (B, M, D)``, ``log_plan (B, N + 1, M + 1)``."""
        fs, ft = self.features(src, tgt, src_mask, tgt_mask, src_feat, tgt_feat)
        scores = fs @ ft.transpose(1, 2) / self.out_dim ** 0.5
        return fs, ft, self.sinkhorn(scores, src_mask, tgt_mask)
