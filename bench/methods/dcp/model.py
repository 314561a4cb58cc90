"""The DCP network: DGCNN embeddings, the Transformer pointer, soft correspondences and
weighted Procrustes, applied circularly (the source moved by the running estimate).

Kept from DCP-v2: ``phi = f + transformer(f_x, f_y)``; each source point's match is the
softmax(``phi_x phi_y^T / sqrt(d)``)-weighted mix of target points; the transform is the
Procrustes (SVD) solution between the source and its matches.

Adapted (the NAR-*ICP paper's DCP): soft instead of hard assignment, masked padding,
``iterations`` circular passes (each predicts a correction ``dT`` of the source already
moved by ``T``; ``T <- dT @ T``), no cycle consistency. Coordinates are normalised per pair
(:func:`normalise`): each cloud centred on its own centroid, both divided by one shared
scale, so the transform found in normalised units maps back to metres exactly.

Not in DCP, all measured on street_sim@10 (benchmarks_cpu, quick preset; reports/baselines/dcp.md):

* ``weighting`` (how much each source point counts in Procrustes). ``mask`` is DCP's: every
  real source point alike, made for full overlap. On the street about a third of the source
  points have no counterpart in the target, and even perfect nearest-neighbour matches at the
  true pose, weighed alike, leave a 2.9 deg mean rotation error (identity: 2.5 deg); the same
  matches with the unmatched points left out: 0.5 deg. ``slack``: a learned "no match" logit
  (one scalar) joins each source point's softmax, its Procrustes weight the matched mass; the
  oracle says it can work, but trained it does nothing: the feature logits grow to ~16-19
  while the slack stays near 0, every point keeps a matched mass of 1.000 and its gradient
  vanishes (RRE 2.6 deg, no better than the identity). ``confidence`` (the default): DCP's
  soft match, each source point weighted by a learned sigmoid of ``[phi_x, log |x - match|^2,
  max_j p_ij]`` (a two-layer MLP, 32 hidden); its gradient never vanishes and the residual
  to the match tells the later passes which points found nothing (mean weight 0.55 on points
  with a target within 1 m, 0.16 on the others, after pass 5).
* ``proximity``: ``-beta_k |x_i - y_j|^2`` added to pass ``k``'s match logits, ``beta_k``
  learned per pass (init 10, normalised units): nearer targets score higher, so the later
  passes sharpen the soft match towards the closest point (the mean probability on the true
  target rose from 0.57 to 0.86), which the softmax otherwise blurs over neighbours.
"""
from __future__ import annotations

import torch
from torch import nn

from bench import geometry as G

from .layers import DGCNN, Transformer

Tensor = torch.Tensor


def _masked_mean(x: Tensor, mask: Tensor) -> Tensor:
    m = mask.to(x.dtype)[..., None]
    return (x * m).sum(1) / m.sum(1).clamp_min(1.0)


def normalise(src: Tensor, tgt: Tensor, sm: Tensor, tm: Tensor):
    """Centre each cloud on its real points' centroid, divide both by one scale (the
    RMS radius of the two clouds). ``src (B, N, 3)``, ``tgt (B, M, 3)`` (padding already
    zeroed), masks ``(B, N)``/``(B, M)``. Returns the normalised clouds (padding zero) and
    ``(c_src (B, 3), c_tgt (B, 3), scale (B,))``."""
    c_s, c_t = _masked_mean(src, sm), _masked_mean(tgt, tm)
    xs = (src - c_s[:, None]) * sm[..., None]
    xt = (tgt - c_t[:, None]) * tm[..., None]
    ms = xs.square().sum(-1).sum(-1) / sm.sum(-1).clamp_min(1)
    mt = xt.square().sum(-1).sum(-1) / tm.sum(-1).clamp_min(1)
    scale = (0.5 * (ms + mt)).sqrt().clamp_min(1e-6)
    return xs / scale[:, None, None], xt / scale[:, None, None], (c_s, c_t, scale)


def to_metres(T_n: Tensor, frame) -> Tensor:
    """A transform between normalised clouds ``(B, 4, 4)`` -> the one between the
    clouds in metres: ``R = R_n``, ``t = s t_n + c_tgt - R_n c_src``."""
    c_s, c_t, s = frame
    R = T_n[:, :3, :3]
    t = s[:, None] * T_n[:, :3, 3] + c_t - (R @ c_s[..., None])[..., 0]
    return G.make_transform(R, t)


def to_normalised(T: Tensor, frame) -> Tensor:
    """Inverse of :func:`to_metres`: a metric ``T_tgt_src (B, 4, 4)`` in normalised units."""
    c_s, c_t, s = frame
    R = T[:, :3, :3]
    t = (T[:, :3, 3] + (R @ c_s[..., None])[..., 0] - c_t) / s[:, None]
    return G.make_transform(R, t)


def _finite_grad(t: Tensor) -> Tensor:
    """Zero NaN/inf gradients reaching ``t``: Procrustes' SVD backward is undefined where
    singular values coincide (e.g. all soft matches at the target centroid at init)."""
    if t.requires_grad:
        t.register_hook(lambda g: torch.nan_to_num(g, nan=0.0, posinf=0.0, neginf=0.0))
    return t


class DCPNet(nn.Module):
    """``forward(src, tgt, sm, tm, src_feat, tgt_feat)`` on normalised clouds
    ``(B, N, 3)`` / ``(B, M, 3)`` -> list of accumulated transforms ``(B, 4, 4)`` (one per
    iteration, normalised units), the last ``ok (B,)`` and the last soft matches ``(B, N, M)``."""

    def __init__(self, emb_dims: int = 512, channels=(64, 64, 128, 256), k: int = 20, n_blocks: int = 1,
                 n_heads: int = 4, ff_dims: int = 1024, iterations: int = 5, feat_dim: int = 0,
                 detach: bool = False, weighting: str = "confidence", norm: str = "pair",
                 proximity: bool = False):
        super().__init__()
        if weighting not in ("mask", "slack", "confidence"):
            raise ValueError(f"weighting must be 'mask', 'slack' or 'confidence', got {weighting!r}")
        self.emb_dims, self.iterations, self.detach = int(emb_dims), int(iterations), bool(detach)
        self.weighting = weighting
        self.embed = DGCNN(3 + int(feat_dim), channels, emb_dims, k, norm)
        self.joint = norm == "pair"
        self.pointer = Transformer(emb_dims, n_blocks, n_heads, ff_dims)
        if weighting == "slack":  # the logit of "no match in the target" (one learned scalar)
            self.slack = nn.Parameter(torch.zeros(()))
        if weighting == "confidence":  # per point: [phi_x, log residual to its match, peak match probability] -> logit
            self.confidence = nn.Sequential(nn.Linear(self.emb_dims + 2, 32), nn.ReLU(), nn.Linear(32, 1))
        # per pass, a learned weight exp(10 u) of -|x_i - y_j|^2 in the match logits (init 10)
        self.proximity = nn.Parameter(torch.full((self.iterations,), 0.23)) if proximity else None

    def step(self, x: Tensor, tgt: Tensor, sm: Tensor, tm: Tensor, xf: Tensor | None, fixed: dict, i: int = 0):
        """One DCP pass on the moved source ``x (B, N, 3)`` against the target; ``fixed``
        holds what the passes share (the k-NN graphs, the target's edges or embedding)."""
        h = x if xf is None else torch.cat([x, xf], -1)
        idx, valid = fixed["graph_x"]
        if self.joint:
            fx, fy = self.embed.joint(self.embed.edges(h, idx), valid, sm, fixed["edges_y"], fixed["graph_y"][1], tm)
        else:
            fx, fy = self.embed.layers(self.embed.edges(h, idx), valid, sm), fixed["f_y"]
        px, py = self.pointer(fx, sm, fy, tm)
        logits = px @ py.transpose(1, 2) / self.emb_dims ** 0.5
        if self.proximity is not None:  # closest point: nearer targets score higher, by a learned weight
            d2 = (G.dot3(x, x)[:, :, None] + G.dot3(tgt, tgt)[:, None, :] - 2 * x @ tgt.transpose(1, 2)).clamp_min(0)
            logits = logits - torch.exp(10.0 * self.proximity[i]) * d2  # (no cdist: its gradient is NaN at 0)
        logits = logits.masked_fill(~tm[:, None, :], float("-inf"))
        w = sm.to(x.dtype)
        if self.weighting == "slack":  # softmax over the real targets and "none": w_i = the matched mass
            logits = torch.cat([logits, self.slack.expand(*logits.shape[:2], 1)], -1)
            p = logits.softmax(-1)[..., :-1]
            mass = p.sum(-1)
            corr = (p @ tgt) / mass.clamp_min(1e-12)[..., None]
            w = w * mass
        elif self.weighting == "confidence":  # DCP's soft matches, each weighted by a learned sigmoid confidence
            p = torch.nan_to_num(logits.softmax(-1))
            corr = p @ tgt
            res = (x - corr).square().sum(-1, keepdim=True)
            cue = torch.cat([px, (res + 1e-4).log(), p.max(-1, keepdim=True).values], -1)
            w = w * torch.sigmoid(self.confidence(cue)[..., 0])
        else:  # DCP: every real source point counts alike
            p = torch.nan_to_num(logits.softmax(-1))
            corr = p @ tgt  # (B, N, 3) soft matches
        dT, ok = G.procrustes(_finite_grad(x), _finite_grad(corr), w)
        return dT, ok, p

    def forward(self, src, tgt, sm, tm, src_feat=None, tgt_feat=None):
        hy = tgt if tgt_feat is None else torch.cat([tgt, tgt_feat], -1)
        K = min(self.embed.k, max(src.shape[1], tgt.shape[1]) - 1)
        fixed = {"graph_x": self.embed.graph(src, sm, K), "graph_y": self.embed.graph(tgt, tm, K)}
        ey = self.embed.edges(hy, fixed["graph_y"][0])
        if self.joint:
            fixed["edges_y"] = ey
        else:
            fixed["f_y"] = self.embed.layers(ey, fixed["graph_y"][1], tm)
        T = G.identity(src.shape[0], dtype=src.dtype, device=src.device)
        Ts, ok, p = [], None, None
        for i in range(self.iterations):
            prev = T.detach() if self.detach else T
            dT, ok, p = self.step(G.apply_transform(prev, src), tgt, sm, tm, src_feat, fixed, i)
            T = dT @ prev
            Ts.append(T)
        return Ts, ok, p
