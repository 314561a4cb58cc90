"""DGR (Choy et al. 2020) for tens of points; point-based k-NN features stand in for FCGF (no MinkowskiEngine).

The pipeline of Deep Global Registration, as the NAR-*ICP paper adapts it:

1. per-point descriptors (:class:`~.model.PointFeatureNet`, in FCGF's role: 32-d,
   L2-normalised, residual blocks; FCGF's sparse 3-D convolutions are replaced by
   PointNet-style masked max aggregation over k-NN neighbourhoods, because
   MinkowskiEngine does not install here and tens of centroids have no voxel grid),
   trained with FCGF's hardest-contrastive loss on the ground-truth correspondences
   (nearest target of the GT-moved source, within ``pos_radius``);
2. mutual nearest neighbours in feature space, topped up with the most similar one-way
   matches to at least ``max(min_matches, ceil(min_fraction * n))`` (the original: 200);
3. DGR's inlier classifier on the 6-D coordinates ``[x_src, x_tgt]`` of each match
   (:class:`~.model.InlierNet`, point-based in place of the 6-D sparse ConvNet: k-NN in
   6-D + global context), trained with class-balanced BCE against "the match lies within
   ``inlier_threshold`` (normalised units) of the GT-moved source";
4. weighted Procrustes (``bench.geometry.procrustes``) on the clipped probabilities with
   a weight floor, a uniform fallback confidence when few matches exist, and the
   safeguard (degenerate solve or weight sum < ``safeguard_wsum``: unweighted Procrustes
   over all matches, no radius filter). Optionally DGR's transform loss
   (``transform_weight``), differentiable through Procrustes.

Inputs: each pair normalised (own centroids, one shared scale, :mod:`.inputs`), no voxel
downsampling, exact duplicates counted once; the transform is returned in metres.
"""
from __future__ import annotations

from dataclasses import asdict, fields
from typing import Any, Mapping

import torch
import torch.nn.functional as F

from ... import geometry as G
from ...api import PairBatch, Registration
from ..augment import PREFIX, Augmentation, augment
from ..learned import LearnedMethod, take
from .config import DGRLoss, DGRNetConfig, DGRRegistration
from .inputs import Prepared, normalised_gt, prepare, to_metric
from .matching import mutual_matches, registration_weights, weighted_registration
from .model import DGRNet

Tensor = torch.Tensor


def _nan_to_zero_grad(g: Tensor) -> Tensor:
    return torch.nan_to_num(g, nan=0.0, posinf=0.0, neginf=0.0)


class DGR(LearnedMethod):
    """DGR (Choy et al. 2020) for tens of points; point-based k-NN features stand in for FCGF (no MinkowskiEngine).

    Kept from the original: the three stages (FCGF-style 32-d unit descriptors trained
    with the hardest-contrastive loss; mutual feature matches; an inlier classifier on
    the 6-D correspondence coordinates trained with BCE; weighted Procrustes on its
    probabilities, with weight clipping and a safeguard) and the optional loss on the
    final transform.
    Adapted (the paper's changes, and why): no voxel downsampling and per-pair
    normalisation (centroid clouds are sparse); FCGF's sparse-conv ResUNet and DGR's 6-D
    sparse ConvNet are point-based here (MinkowskiEngine does not install; k-NN PointNet
    aggregation plays the convolution's role on tens of points); at least 10 matches or
    10% of the points instead of 200 (top-up with one-way matches); uniform fallback
    confidence for few matches; the safeguard is an unweighted Procrustes over all
    matches with radius filtering disabled (the original: RANSAC).

    Config: :class:`~.config.DGRNetConfig`, :class:`~.config.DGRLoss`, :class:`~.config.DGRRegistration`,
    ``augment_*`` (:class:`bench.methods.augment.Augmentation`; FCGF/DGR train with an extra random
    rotation of the source, ``augment_rotation_deg``), ``use_features`` and the keys of
    :class:`bench.train.TrainConfig`, all flat in the YAML.
    """

    name = "dgr"
    kind = "learned"
    teacher = None
    prepares = ("each pair normalised (each cloud centred on its own centroid, one shared scale), no voxel "
                "downsampling; padding masked and exact duplicate points counted once; fixed node count; "
                "point-based k-NN features stand in for FCGF's sparse convolutions (MinkowskiEngine unavailable)")

    def __init__(self, **cfg: Any):
        self.net = take(DGRNetConfig, cfg)
        self.objective = take(DGRLoss, cfg)
        self.registration = take(DGRRegistration, cfg)
        self.augmentation = take(Augmentation, cfg, PREFIX)
        super().__init__(**cfg)
        self.hparams = asdict(self.net)

    # ------------------------------------------------------------------ hooks
    def make_model(self, args: Mapping[str, Any]) -> DGRNet:
        return DGRNet(**{k: int(args[k]) for k in (*(f.name for f in fields(DGRNetConfig)), "feat_dim")})

    def key_parts(self) -> Mapping[str, Any]:
        return {**self.hparams, **asdict(self.objective), **asdict(self.registration),
                "augment": asdict(self.augmentation)}

    # ------------------------------------------------------------------ stages
    def _dtype(self, model: torch.nn.Module) -> torch.dtype:
        return next(model.parameters()).dtype

    def _features(self, model: DGRNet, p: Prepared) -> tuple[Tensor, Tensor]:
        """Descriptors ``(B, N, C)``, ``(B, M, C)`` of both normalised clouds (one network)."""
        return model.features(p.xs, p.vs, p.fs), model.features(p.xt, p.vt, p.ft)

    def _inliers(self, model: DGRNet, p: Prepared, f_s: Tensor, f_t: Tensor):
        """Mutual matches (+ top-up) and the inlier logits of the selected ones ``(B, N)``."""
        m = mutual_matches(f_s.detach(), f_t.detach(), p.vs, p.vt, self.registration.min_matches,
                           self.registration.min_fraction)
        matched = G.gather_points(p.xt, m.idx)  # (B, N, 3)
        logits = model.inlier(torch.cat([p.xs, matched], -1), m.selected)
        return m, matched, logits

    # ------------------------------------------------------------------ training
    def _feature_loss(self, f_s: Tensor, f_t: Tensor, gt_src: Tensor, p: Prepared,
                      gen: torch.Generator | None) -> Tensor:
        """FCGF's hardest-contrastive loss: GT pairs pulled within ``pos_margin``, the hardest
        negative of each anchor (both directions) pushed beyond ``neg_margin``."""
        c = self.objective
        d2, j = G.nearest_neighbor(gt_src, p.xt, p.vt)
        pos = p.vs & (d2.clamp_min(0).sqrt() < c.pos_radius)
        fd = (2.0 - 2.0 * (f_s @ f_t.transpose(1, 2))).clamp_min(1e-7).sqrt()  # (B, N, M) unit features
        d_pos = torch.gather(fd, 2, j[..., None])[..., 0]
        n_pos = pos.sum().clamp_min(1)
        l_pos = (F.relu(d_pos - c.pos_margin).square() * pos).sum() / n_pos
        geo = torch.cdist(gt_src, p.xt)  # where each source point truly lies vs every target
        neg_ok = (geo > c.neg_radius) & p.vs[:, :, None] & p.vt[:, None, :]
        if c.hn_samples > 0 and gen is not None and fd.shape[2] > c.hn_samples:
            keep = torch.zeros(fd.shape[2], dtype=torch.bool)
            keep[torch.randperm(fd.shape[2], generator=gen)[: c.hn_samples]] = True
            neg_ok = neg_ok & keep.to(fd.device)[None, None, :]
        far = fd.masked_fill(~neg_ok, float("inf"))
        hard_s = far.min(2).values  # each source anchor's hardest target negative
        t_pos = (torch.zeros(p.vt.shape, dtype=torch.long, device=j.device).scatter_add_(1, j, pos.long()) > 0) & p.vt
        hard_t = far.min(1).values  # each target anchor's hardest source negative
        l_s = (F.relu(c.neg_margin - hard_s).square() * pos).sum() / n_pos
        l_t = (F.relu(c.neg_margin - hard_t).square() * t_pos).sum() / t_pos.sum().clamp_min(1)
        return l_pos + 0.5 * (l_s + l_t)

    def loss(self, model: DGRNet, batch: PairBatch, gen: torch.Generator | None):
        if batch.T_gt is None:
            raise ValueError("dgr: training pairs need T_gt")
        batch = augment(batch, self.augmentation, gen)
        c = self.objective
        p = prepare(batch, self._dtype(model))
        T_n = normalised_gt(batch.T_gt, p).to(p.xs.dtype)
        gt_src = G.apply_transform(T_n, p.xs)  # (B, N, 3) the source where it truly lies
        f_s, f_t = self._features(model, p)
        l_feat = self._feature_loss(f_s, f_t, gt_src, p, gen)

        m, matched, logits = self._inliers(model, p, f_s, f_t)
        label = ((gt_src - matched).norm(dim=-1) < c.inlier_threshold).to(logits.dtype)
        sel = m.selected.to(logits.dtype)
        n_pos, n_neg = (label * sel).sum(), ((1 - label) * sel).sum()
        w = sel * torch.where(label > 0, 1.0 / n_pos.clamp_min(1.0), 1.0 / n_neg.clamp_min(1.0))
        bce = F.binary_cross_entropy_with_logits(logits, label, reduction="none")
        l_bce = (w * bce).sum() / w.sum().clamp_min(1e-12)

        total = c.feature_weight * l_feat + c.inlier_weight * l_bce
        figures = {"feature": float(l_feat.detach()), "bce": float(l_bce.detach()),
                   "inlier_ratio": float((n_pos / sel.sum().clamp_min(1)).detach())}
        if c.transform_weight > 0:
            r = self.registration
            wts, _, _ = registration_weights(torch.sigmoid(logits), m.selected, 0.0, r.weight_floor,
                                             r.few_matches, r.fallback_confidence)
            if wts.requires_grad:
                wts.register_hook(_nan_to_zero_grad)  # SVD backward on near-degenerate pairs
            T_p, ok = G.procrustes(p.xs, matched, wts)
            use = (ok & ~p.bad).to(p.xs.dtype)
            err = (G.apply_transform(T_p, p.xs) - gt_src).square().sum(-1)
            err = (err * p.vs).sum(-1) / p.vs.sum(-1).clamp_min(1)
            l_T = (torch.nan_to_num(err, nan=0.0).clamp_max(1.0) * use).sum() / use.sum().clamp_min(1.0)
            total = total + c.transform_weight * l_T
            figures["transform"] = float(l_T.detach())
        figures["loss"] = float(total.detach())
        return total, figures

    # ------------------------------------------------------------------ inference
    def _register_batch(self, model: DGRNet, batch: PairBatch) -> tuple[Tensor, Tensor, dict]:
        p = prepare(batch, self._dtype(model))
        f_s, f_t = self._features(model, p)
        m, matched, logits = self._inliers(model, p, f_s, f_t)
        probs = torch.sigmoid(logits).double()
        r = {k: v for k, v in asdict(self.registration).items() if k not in ("min_matches", "min_fraction")}
        T_n, ok, info = weighted_registration(p.xs.double(), matched.double(), probs, m.selected, m.available, **r)
        T = to_metric(T_n, p)
        good = ~p.bad & torch.isfinite(T).flatten(1).all(-1)
        T = torch.where(good[:, None, None], T, G.identity(T.shape[0], T.dtype, T.device))
        B, N, M = batch.batch_size, batch.src.shape[1], batch.tgt.shape[1]
        adj = torch.zeros(B, N, M, dtype=torch.float32, device=T.device)
        adj.scatter_(2, m.idx[..., None], info["weights"].float()[..., None])
        info = {"safeguard": info["safeguard"], "fallback": info["fallback"],
                "mutual": m.mutual.sum(-1), "selected": m.selected.sum(-1), "adj": adj}
        return T, ok & good, info

    def infer(self, model: DGRNet, b: PairBatch) -> Registration:
        dtype = b.src.dtype if b.src.is_floating_point() else torch.float32
        try:
            T, ok, info = self._register_batch(model, b)
        except Exception as e:  # noqa: BLE001 - one bad pair must not fail the batch: retry pair by pair
            Ts, oks, errors = [], [], [f"batch: {type(e).__name__}: {e}"]
            for i in range(b.batch_size):
                try:
                    Ti, oki, _ = self._register_batch(model, b.select([i]))
                except Exception as e_i:  # noqa: BLE001
                    errors.append(f"pair {i}: {type(e_i).__name__}: {e_i}")
                    Ti, oki = G.identity(1, torch.float64, b.device), torch.zeros(1, dtype=torch.bool, device=b.device)
                Ts.append(Ti)
                oks.append(oki)
            T, ok, info = torch.cat(Ts), torch.cat(oks), {"errors": errors}
        adj = info.pop("adj", None)
        return Registration(T_tgt_src=T.to(dtype), ok=ok, adj=adj, info=info)

