"""DGR's two networks, point-based: the feature network in FCGF's role and the 6-D
inlier classifier in the role of DGR's 6-D sparse ConvNet.

Kept from the original: FCGF's output (one L2-normalised 32-d descriptor per point,
residual blocks over local neighbourhoods, trained by a hardest-contrastive loss);
DGR's inlier network (a per-correspondence logit from the 6-D coordinates
``[x_src, x_tgt]`` alone, with local 6-D context and residual blocks).
Adapted: sparse convolutions (MinkowskiEngine, which does not install here) are
replaced by PointNet-style masked max aggregation over k-NN neighbourhoods in 3-D
(features) and in 6-D (inliers), plus a global context pooling in the inlier
network; clouds of tens of points have no voxel grid to convolve over.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .layers import LocalAggregation, ResidualBlock, mlp, neighbourhood

Tensor = torch.Tensor


class PointFeatureNet(nn.Module):
    """FCGF stand-in: stem (local aggregation of relative coordinates, and of the node
    features when given) -> ``blocks`` residual k-NN blocks -> linear -> L2 norm.

    ``forward(x (B, N, 3) normalised points, valid (B, N) bool, feat (B, N, F) or None)``
    -> ``(B, N, out_dim)`` unit descriptors."""

    def __init__(self, hidden: int = 32, blocks: int = 2, out_dim: int = 32, k: int = 16, feat_dim: int = 0):
        super().__init__()
        self.k, self.feat_dim = int(k), int(feat_dim)
        self.stem = LocalAggregation(self.feat_dim, 3, hidden)
        self.blocks = nn.ModuleList(ResidualBlock(hidden, 3) for _ in range(blocks))
        self.head = nn.Sequential(nn.LayerNorm(hidden), nn.Linear(hidden, hidden), nn.ReLU(),
                                  nn.Linear(hidden, out_dim))

    def forward(self, x: Tensor, valid: Tensor, feat: Tensor | None = None) -> Tensor:
        idx, rel, nb_mask = neighbourhood(x, valid, self.k)
        h = self.stem(feat if self.feat_dim else None, idx, rel, nb_mask)
        for blk in self.blocks:
            h = blk(h, idx, rel, nb_mask, valid)
        return F.normalize(self.head(h), dim=-1, eps=1e-8)


class InlierNet(nn.Module):
    """DGR's 6-D inlier classifier, point-based: embed ``[x_src, x_tgt]`` -> ``blocks``
    residual blocks (k-NN in the 6-D correspondence space + global masked max/mean
    context) -> one logit per correspondence.

    ``forward(corr (B, K, 6), mask (B, K) bool)`` -> logits ``(B, K)``."""

    def __init__(self, hidden: int = 64, blocks: int = 2, k: int = 8):
        super().__init__()
        self.k = int(k)
        self.embed = mlp([6, hidden, hidden])
        self.blocks = nn.ModuleList(ResidualBlock(hidden, 6, global_context=True) for _ in range(blocks))
        self.head = nn.Sequential(nn.LayerNorm(hidden), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, corr: Tensor, mask: Tensor) -> Tensor:
        idx, rel, nb_mask = neighbourhood(corr, mask, self.k)
        h = self.embed(corr)
        for blk in self.blocks:
            h = blk(h, idx, rel, nb_mask, mask)
        return self.head(h)[..., 0]


class DGRNet(nn.Module):
    """The two networks of DGR in one module (one state dict)."""

    def __init__(self, hidden: int = 32, blocks: int = 2, feat_out: int = 32, k: int = 16,
                 inlier_hidden: int = 64, inlier_blocks: int = 2, inlier_k: int = 8, feat_dim: int = 0):
        super().__init__()
        self.features = PointFeatureNet(hidden, blocks, feat_out, k, feat_dim)
        self.inlier = InlierNet(inlier_hidden, inlier_blocks, inlier_k)
