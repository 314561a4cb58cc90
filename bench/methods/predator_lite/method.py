"""PredatorLite: Predator (Huang et al. 2021) adapted to object-centroid clouds, as the paper says.

Kept: the KPFCNN encoder (rigid KPConv, simple/resnetb blocks), the overlap-attention GNN
(self/cross/self), per-point overlap and saliency scores, the cross-overlap score, the
decoder with skips, circle loss + overlap BCE + saliency BCE, rotation augmentation (the
source turned about its centroid, :mod:`bench.methods.augment`), and at inference points
sampled by ``overlap * saliency`` and matched by descriptor.

Adapted (see each module's docstring): no subsampling (tens of points); masked norms
(padding never in a statistic); repeated points counted once; closest-match labels instead
of radius filtering; each pair normalised (each cloud centred, one pair scale); a sampler
that keeps every point when a cloud has no more than ``num_samples`` real points; a
point-drop augmentation (missed detections) against overfitting the few training streets;
and RANSAC replaced by the benchmark's weighted Procrustes (``bench.geometry.procrustes``)
over mutual descriptor matches, weighted by the product of the matched points'
``overlap * saliency`` to the power ``score_power`` (0.5: the scores' ranking is kept,
their overconfidence damped), followed by ``robust_iters`` annealed Geman-McClure
reweightings (IRLS; scale from the median residual halving each iteration down to
``robust_min_ratio`` x the point spacing).

Training (``bench/conf/method/predator_lite.yaml``): the paper's lr 0.01 with Predator's
optimiser, SGD with momentum 0.98, cosine decay.
"""
from __future__ import annotations

from dataclasses import asdict
from typing import Any, Mapping

import torch

from ... import geometry as G
from ...api import PairBatch, Registration
from ..augment import PREFIX, Augmentation, augment
from ..learned import LearnedMethod, take
from .config import PredatorInference, PredatorLoss, PredatorNetConfig
from .losses import balanced_bce, circle_loss, closest_match_labels, descriptor_distance, saliency_labels
from .model import PredatorNet, normalise_pair

Tensor = torch.Tensor

def sample_keep(score: Tensor, mask: Tensor, n: int) -> Tensor:
    """Which points to keep, ``(B, N)`` bool: every real point where a cloud has at most ``n``
    (the paper's resampling that retains all points below the target size); otherwise ``n``
    drawn without replacement with probability proportional to ``score (B, N)`` (Gumbel
    top-k with fixed noise: deterministic and independent of the batch's other pairs)."""
    count = mask.sum(-1)
    if n <= 0 or bool((count <= n).all()):
        return mask.clone()
    N = score.shape[-1]
    g = torch.Generator().manual_seed(12345)
    u = torch.rand(N, generator=g, dtype=torch.float64).clamp(1e-12, 1 - 1e-12)
    gumbel = (-torch.log(-torch.log(u))).to(score.device, score.dtype)
    key = torch.log(score.clamp_min(1e-12)) + gumbel
    key = key.masked_fill(~mask, float("-inf"))
    top = key.topk(min(n, N), -1).indices
    keep = torch.zeros_like(mask).scatter_(-1, top, True) & mask
    return torch.where((count <= n)[:, None], mask, keep)


class PredatorLite(LearnedMethod):
    """Predator with a KPConv encoder and overlap attention for tens of points (see module docstring).
    Config: :class:`~.config.PredatorNetConfig`, :class:`~.config.PredatorLoss`,
    :class:`~.config.PredatorInference`, ``augment_*`` (:class:`bench.methods.augment.Augmentation`),
    ``use_features`` and the keys of :class:`bench.train.TrainConfig`, all flat in the YAML."""

    name = "predator_lite"
    kind = "learned"
    teacher = None
    prepares = ("each cloud centred on its own real points, the pair scaled by one factor (mean RMS radius); "
                "KPConv radius from the median nearest-neighbour spacing; fixed node count, padding masked")

    def __init__(self, **cfg: Any):
        self.net = take(PredatorNetConfig, cfg)
        self.objective = take(PredatorLoss, cfg)
        self.inference = take(PredatorInference, cfg)
        self.augmentation = take(Augmentation, cfg, PREFIX)
        super().__init__(**cfg)

    def key_parts(self) -> Mapping[str, Any]:
        return {**asdict(self.net), **asdict(self.objective), "augment": asdict(self.augmentation)}

    # ------------------------------------------------------------------ model
    def model_args(self, train) -> dict[str, Any]:
        return self.net.model_args(self.feature_dim(train))

    def make_model(self, args: Mapping[str, Any]) -> torch.nn.Module:
        net = {k: v for k, v in args.items() if k != "radius_mult"}
        net["gnn_layers"] = tuple(net["gnn_layers"])
        return PredatorNet(**net)

    def _forward(self, model: PredatorNet, src: Tensor, tgt: Tensor, sm: Tensor, tm: Tensor,
                 fs: Tensor | None, ft: Tensor | None) -> tuple[dict[str, Tensor], Tensor]:
        """Network outputs for ``src (B, N, 3)``, ``tgt (B, M, 3)`` in metres, and the pair's point
        spacing in metres ``(B,)``."""
        xs, xt, spacing, scale = normalise_pair(src, tgt, sm, tm)
        radius_mult = float((self.model_args_ or {}).get("radius_mult", self.net.radius_mult))
        if not model.feat_dim:
            fs = ft = None
        out = model(xs, xt, sm, tm, radius_mult * spacing, fs, ft)
        return out, spacing * scale

    # ------------------------------------------------------------------ training
    def loss(self, model, b: PairBatch, gen):
        hp = self.objective
        b = augment(b, self.augmentation, gen)
        sm, tm = b.masks()
        src = torch.where(sm[..., None], b.src, torch.zeros_like(b.src))
        tgt = torch.where(tm[..., None], b.tgt, torch.zeros_like(b.tgt))
        out, spacing_m = self._forward(model, src, tgt, sm, tm, b.src_feat, b.tgt_feat)
        sm, tm = out["distinct_s"], out["distinct_t"]  # each repeated point once in every label and loss
        labels = closest_match_labels(src, tgt, sm, tm, b.T_gt, hp.safe_ratio * spacing_m)
        dist = descriptor_distance(out["desc_s"], out["desc_t"])
        circ = circle_loss(dist, labels, hp.log_scale, hp.pos_margin, hp.neg_margin, hp.pos_optimal, hp.neg_optimal)
        over = 0.5 * (balanced_bce(out["overlap_logit_s"], labels["over_s"], sm)
                      + balanced_bce(out["overlap_logit_t"], labels["over_t"], tm))
        sal_s, sal_t = saliency_labels(dist, labels, sm, tm)
        sal = 0.5 * (balanced_bce(out["saliency_logit_s"], sal_s, labels["over_s"])
                     + balanced_bce(out["saliency_logit_t"], sal_t, labels["over_t"]))
        total = hp.w_circle * circ + hp.w_overlap * over + hp.w_saliency * sal
        n_anchor = labels["over_s"].sum().clamp_min(1)
        figures = {"loss": float(total.detach()), "circle": float(circ.detach()), "overlap": float(over.detach()),
                   "saliency": float(sal.detach()),
                   "match_acc": float((sal_s & labels["over_s"]).sum() / n_anchor)}
        return total, figures

    # ------------------------------------------------------------------ inference
    def _estimate(self, out: dict[str, Tensor], src: Tensor, tgt: Tensor, sm: Tensor, tm: Tensor,
                  spacing_m: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Sample, match, weighted Procrustes + IRLS. Returns ``T (B, 4, 4)``, ``ok (B,)`` and
        the number of correspondences used per pair ``(B,)``. ``sm`` / ``tm``: the distinct real points."""
        p_s = torch.where(sm, out["overlap_s"] * out["saliency_s"], torch.zeros_like(out["overlap_s"]))
        p_t = torch.where(tm, out["overlap_t"] * out["saliency_t"], torch.zeros_like(out["overlap_t"]))
        inference = self.inference
        ks, kt = sample_keep(p_s, sm, inference.num_samples), sample_keep(p_t, tm, inference.num_samples)
        D = descriptor_distance(out["desc_s"], out["desc_t"])
        D = D.masked_fill(~(ks[:, :, None] & kt[:, None, :]), float("inf"))
        d_i, j_of_i = D.min(-1)  # (B, N): each kept source's nearest kept target in descriptor space
        d_j, i_of_j = D.min(-2)  # (B, M)
        mutual = ks & (d_i <= d_j.gather(1, j_of_i) + 1e-6)  # repeated points (equal descriptors) tie
        w_s = (p_s * p_t.gather(1, j_of_i)).clamp_min(0).pow(inference.score_power)
        w_t = (p_t * p_s.gather(1, i_of_j)).clamp_min(0).pow(inference.score_power)
        if inference.matching == "mutual":
            few = mutual.sum(-1) < 3  # too few mutual matches: take both directions' matches
            ws = torch.where(few[:, None], torch.where(ks, w_s, torch.zeros_like(w_s)),
                             torch.where(mutual, w_s, torch.zeros_like(w_s)))
            wt = torch.where(few[:, None] & kt, w_t, torch.zeros_like(w_t))
        else:
            ws = torch.where(ks, w_s, torch.zeros_like(w_s))
            wt = torch.where(kt, w_t, torch.zeros_like(w_t))
        cs = torch.cat([src, G.gather_points(src, i_of_j)], 1)  # (B, N + M, 3)
        ct = torch.cat([G.gather_points(tgt, j_of_i), tgt], 1)
        w0 = torch.cat([ws, wt], 1).clamp_min(0)
        w0 = w0 + 1e-12 * (w0 > 0)  # scores may underflow: a chosen match keeps a weight
        T, ok = G.procrustes(cs, ct, w0)
        tau_min = (inference.robust_min_ratio * spacing_m).clamp_min(1e-6)
        tau0 = None
        for it in range(inference.robust_iters):
            r = (G.apply_transform(T, cs) - ct).norm(dim=-1)
            if tau0 is None:
                tau0 = masked_median_residual(r, w0 > 0)
            tau = torch.maximum(tau_min, tau0 * 0.5**it)[:, None]
            w = w0 * (tau.square() / (tau.square() + r.square())).square()
            T_new, ok_new = G.procrustes(cs, ct, w)
            T = torch.where(ok_new[:, None, None], T_new, T)
        return T, ok, (w0 > 0).sum(-1)

    @torch.no_grad()
    def _register(self, model, batch: PairBatch) -> tuple[Tensor, Tensor, Tensor]:
        sm, tm = batch.masks()
        bad = ~self.registrable(batch)
        sm, tm = sm & torch.isfinite(batch.src).all(-1), tm & torch.isfinite(batch.tgt).all(-1)
        src = torch.where(sm[..., None], batch.src, torch.zeros_like(batch.src))
        tgt = torch.where(tm[..., None], batch.tgt, torch.zeros_like(batch.tgt))
        net = next(model.parameters()).dtype  # the network in its own precision, the geometry in the input's
        out, spacing_m = self._forward(model, src.to(net), tgt.to(net), sm, tm, batch.src_feat, batch.tgt_feat)
        out = {k: (v.to(src.dtype) if v.is_floating_point() else v) for k, v in out.items()}
        T, ok, n_corr = self._estimate(out, src, tgt, out["distinct_s"], out["distinct_t"], spacing_m.to(src.dtype))
        good = ~bad & ok & torch.isfinite(T).all(-1).all(-1)  # a degenerate or bad pair: the identity, ok False
        eye = G.identity(T.shape[0], dtype=T.dtype, device=T.device)
        return torch.where(good[:, None, None], T, eye), good, n_corr

    def infer(self, model: PredatorNet, batch: PairBatch) -> Registration:
        fallback = False
        try:
            T, ok, n_corr = self._register(model, batch)
        except Exception:  # one pathological pair must not sink the batch: retry pair by pair
            fallback = True
            Ts, oks, ns = [], [], []
            for i in range(batch.batch_size):
                try:
                    t, o, n = self._register(model, batch.select([i]))
                except Exception:
                    t = G.identity(1, dtype=batch.src.dtype, device=batch.device)
                    o, n = torch.zeros(1, dtype=torch.bool, device=batch.device), torch.zeros(1, dtype=torch.long)
                Ts.append(t), oks.append(o), ns.append(n.to(batch.device))
            T, ok, n_corr = torch.cat(Ts), torch.cat(oks), torch.cat(ns)
        return Registration(T_tgt_src=T, ok=ok,
                            info={"correspondences": n_corr.tolist(), "estimator": "weighted Procrustes + IRLS",
                                  "pair_by_pair_fallback": fallback})


def masked_median_residual(r: Tensor, valid: Tensor) -> Tensor:
    """Median of ``r (B, K)`` over ``valid``; 1.0 where nothing is valid."""
    med = G.masked_median(r, valid)
    return torch.where(torch.isfinite(med), med, torch.ones_like(med))
