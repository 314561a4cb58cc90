"""GeoTransformerLite: the paper's GeoTransformer baseline (Qin et al. 2022) for tens of points.

Kept from the original: the geometric structure embedding (pair-wise distance + triplet-wise
angular embedding, max over the angular neighbours) inside RPE self-attention, alternating with
cross-attention; learnable-dustbin log-Sinkhorn on ``f_s f_t^T / sqrt(D)``; training by the
overlap-aware circle loss on the features plus the NLL of the GT assignment under the plan (the
original's coarse and fine losses); mutual, confidence-thresholded correspondences, weighted SVD
and the local-to-global refinement (re-weighting inliers within ``acceptance_radius_m``).

Adapted, as the paper says: every point is a superpoint and points are matched directly (no
coarse-to-fine, no patches); a 3-layer linear encoder (LN, ReLU, dropout) replaces KPConv-FPN;
each cloud is normalised on its own (centroid, RMS radius) before the network, while the
transform is solved on the input coordinates, so it is in metres without undoing anything;
Procrustes (:func:`bench.geometry.regularized_procrustes`) gets a Tikhonov regulariser ``svd_reg`` on its
input matrix (six symmetric virtual pairs about the weighted centroids add ``~svd_reg * I`` to
``H`` and move neither centroid), every rotation is validated (finite, orthonormal, det +1),
and with fewer than ``min_matches`` confident matches a geometric-proximity fallback (centroid
alignment, then nearest-neighbour Procrustes steps) replaces the network's matches.

Units: ``sigma_d`` is in units of the cloud's RMS radius when ``embed_units: normalised``
(the frame the network sees; the paper's "3"), in metres with ``embed_units: metres``;
``sigma_a`` is in degrees (the paper's "8"; the original's 15 deg); radii ``*_m`` in metres.
"""
from __future__ import annotations

from dataclasses import asdict
from typing import Any, Mapping

import torch

from bench import geometry as G
from bench.api import PairBatch, Registration
from bench.methods.learned import LearnedMethod, take

from .config import GeoInference, GeoLoss, GeoNetConfig
from .losses import circle_loss, gt_correspondences, matching_nll
from .matching import best_matches
from .model import GeoTransformerLiteNet, sanitise

Tensor = torch.Tensor


class GeoTransformerLite(LearnedMethod):
    """GeoTransformer adapted to object centroids (module docstring). Config: :class:`~.config.GeoNetConfig`,
    :class:`~.config.GeoLoss`, :class:`~.config.GeoInference`, ``use_features`` and the keys of
    :class:`bench.train.TrainConfig`, all flat in the YAML."""

    name = "geotransformer_lite"
    kind = "learned"
    teacher = None
    prepares = ("each cloud normalised on its own (centroid, RMS radius) for the network; transform solved on the "
                "input coordinates (metres); fixed node count, padding masked")

    def __init__(self, **cfg: Any):
        self.net = take(GeoNetConfig, cfg)
        self.objective = take(GeoLoss, cfg)
        self.inference = take(GeoInference, cfg)
        super().__init__(**cfg)
        self.hparams = {**asdict(self.net), **asdict(self.objective)}
        #: pairs per forward pass in register
        self.chunk = 16

    # ------------------------------------------------------------------ model
    def model_args(self, train) -> dict[str, Any]:
        return {**asdict(self.net), "feat_dim": self.feature_dim(train)}

    def make_model(self, args: Mapping[str, Any]) -> GeoTransformerLiteNet:
        return GeoTransformerLiteNet(**args)

    def _forward(self, model: GeoTransformerLiteNet, b: PairBatch):
        sm, tm = b.masks()
        dt = next(model.parameters()).dtype
        sf = b.src_feat if model.feat_dim else None
        tf = b.tgt_feat if model.feat_dim else None
        return model(b.src.to(dt), b.tgt.to(dt), sm, tm, sf, tf), sm, tm

    # ------------------------------------------------------------------ training
    def loss(self, model, b: PairBatch, gen):
        if b.T_gt is None:
            raise ValueError(f"{self.name}: training pairs need T_gt")
        (fs, ft, log_plan), sm, tm = self._forward(model, b)
        h = self.objective
        src, tgt = sanitise(b.src.to(fs.dtype), sm), sanitise(b.tgt.to(fs.dtype), tm)
        pos, overlap, res = gt_correspondences(src, tgt, sm, tm, b.T_gt, b.adj_gt, h.positive_radius_m)
        neg = sm[:, :, None] & tm[:, None, :] & (res > h.negative_radius_m)
        lc = circle_loss(fs, ft, pos, neg, overlap, h.pos_margin, h.neg_margin, h.log_scale)
        lm = matching_nll(log_plan, pos, sm, tm)
        loss = h.circle_weight * lc + h.matching_weight * lm
        return loss, {"loss": float(loss.detach()), "circle": float(lc.detach()), "nll": float(lm.detach())}

    # ------------------------------------------------------------------ inference
    def _solve(self, src: Tensor, tgt: Tensor, w: Tensor) -> tuple[Tensor, Tensor]:
        T, ok = G.regularized_procrustes(src, tgt, w, self.inference.svd_reg)
        return T, ok & G.is_proper_rotation(T)

    def _proximity(self, src: Tensor, tgt: Tensor, sm: Tensor, tm: Tensor) -> tuple[Tensor, Tensor]:
        """Geometric-proximity fallback: centroids aligned, then nearest-neighbour Procrustes steps."""
        w = sm.to(src.dtype)
        cs = (src * w[..., None]).sum(1) / w.sum(1, keepdim=True).clamp_min(1)
        wt = tm.to(src.dtype)
        ct = (tgt * wt[..., None]).sum(1) / wt.sum(1, keepdim=True).clamp_min(1)
        T = G.make_transform(torch.eye(3, dtype=src.dtype).expand(src.shape[0], 3, 3), ct - cs)
        ok = torch.ones(src.shape[0], dtype=torch.bool)
        for _ in range(self.inference.fallback_steps):
            _, idx = G.nearest_neighbor(G.apply_transform(T, src), tgt, ref_mask=tm)
            T_new, ok_new = self._solve(src, G.gather_points(tgt, idx), w)
            T = torch.where(ok_new[:, None, None], T_new, T)
            ok = ok_new
        return T, ok

    def infer(self, model: GeoTransformerLiteNet, b: PairBatch) -> Registration:
        sm, tm = b.masks()
        B, dtype = b.batch_size, b.src.dtype
        good = self.registrable(b)
        # bad pairs are sanitised (NaN -> 0) so that they run with the rest, then get the identity
        b = b.replace(src=sanitise(b.src, sm), tgt=sanitise(b.tgt, tm),
                      src_feat=None if b.src_feat is None else sanitise(b.src_feat, sm),
                      tgt_feat=None if b.tgt_feat is None else sanitise(b.tgt_feat, tm))
        plan = torch.zeros(B, sm.shape[1], tm.shape[1], dtype=torch.float64, device=b.device)
        failed = torch.zeros(B, dtype=torch.bool, device=b.device)
        for s in range(0, B, self.chunk):  # the (K, B, N, N, C) angular block bounds the chunk
            idx = torch.arange(s, min(B, s + self.chunk), device=b.device)
            try:
                (_, _, log_plan), _, _ = self._forward(model, b.select(idx))
                plan[idx] = torch.nan_to_num(log_plan[:, :-1, :-1].double().exp())
            except Exception:  # never raise for a batch: these pairs fall back to proximity
                failed[idx] = True
        src, tgt = b.src.double(), b.tgt.double()
        idx, conf = best_matches(plan, sm, tm, self.inference.mutual)
        tgt_m = G.gather_points(tgt, idx)
        w = conf * (conf >= self.inference.confidence_threshold)
        n_conf = (w > 0).sum(1)
        T, ok = self._solve(src, tgt_m, w)
        for _ in range(self.inference.refine_steps):  # local-to-global refinement: re-weight the inliers
            r = (G.apply_transform(T, src) - tgt_m).norm(dim=-1)
            w_in = conf * (r < self.inference.acceptance_radius_m)
            T_new, ok_new = self._solve(src, tgt_m, w_in)
            accept = ok_new & ((w_in > 0).sum(1) >= self.inference.min_matches)
            T = torch.where(accept[:, None, None], T_new, T)
        T_fb, ok_fb = self._proximity(src, tgt, sm, tm)
        use_fb = (n_conf < self.inference.min_matches) | ~ok | ~G.is_proper_rotation(T) | failed
        T = torch.where(use_fb[:, None, None], T_fb, T)
        ok = torch.where(use_fb, ok_fb, ok) & G.is_proper_rotation(T) & good
        T = torch.where(ok[:, None, None], T, G.identity(B, dtype=T.dtype, device=T.device))
        return Registration(T_tgt_src=T.to(dtype), ok=ok, adj=plan.to(dtype),
                            info={"matches": n_conf, "fallback": use_fb, "forward_failed": failed})
