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

from typing import Any, Mapping

import torch

from bench import geometry as G
from bench.api import PairBatch, Registration
from bench.methods.learned import LearnedMethod

from .losses import circle_loss, gt_correspondences, matching_nll
from .matching import best_matches
from .model import GeoTransformerLiteNet, sanitise

Tensor = torch.Tensor

MODEL_KEYS = ("backbone_hidden", "backbone_out", "hidden", "out_dim", "num_heads", "blocks", "sigma_d", "sigma_a",
              "angle_k", "embed_units", "dropout", "sinkhorn_iterations")
LOSS_KEYS = ("circle_weight", "matching_weight", "positive_radius_m", "negative_radius_m", "pos_margin",
             "neg_margin", "log_scale")


class GeoTransformerLite(LearnedMethod):
    """GeoTransformer adapted to object centroids (module docstring). Config keys: the model's
    (:data:`MODEL_KEYS`), the loss's (:data:`LOSS_KEYS`), inference settings, ``use_features``
    and the training keys of :class:`bench.train.TrainConfig`."""

    name = "geotransformer_lite"
    kind = "learned"
    teacher = None
    prepares = ("each cloud normalised on its own (centroid, RMS radius) for the network; transform solved on the "
                "input coordinates (metres); fixed node count, padding masked")

    def __init__(self, hidden: int = 128, backbone_hidden: int = 64, backbone_out: int = 256, out_dim: int = 256,
                 num_heads: int = 8, blocks: int = 8, sigma_d: float = 3.0, sigma_a: float = 8.0, angle_k: int = 5,
                 embed_units: str = "normalised", dropout: float = 0.1, sinkhorn_iterations: int = 100,
                 circle_weight: float = 1.0, matching_weight: float = 1.0, positive_radius_m: float = 1.0,
                 negative_radius_m: float = 2.0, pos_margin: float = 0.1, neg_margin: float = 1.4,
                 log_scale: float = 24.0, confidence_threshold: float = 0.05, mutual: bool = True,
                 min_matches: int = 3, acceptance_radius_m: float = 1.0, refine_steps: int = 5,
                 fallback_steps: int = 5, svd_reg: float = 1e-6, use_features: bool = False, **train: Any):
        super().__init__(use_features=use_features, **train)
        if embed_units not in ("normalised", "metres"):
            raise ValueError(f"embed_units must be 'normalised' or 'metres', got {embed_units!r}")
        self.hparams = {
            "backbone_hidden": int(backbone_hidden), "backbone_out": int(backbone_out), "hidden": int(hidden),
            "out_dim": int(out_dim), "num_heads": int(num_heads), "blocks": int(blocks), "sigma_d": float(sigma_d),
            "sigma_a": float(sigma_a), "angle_k": int(angle_k), "embed_units": str(embed_units),
            "dropout": float(dropout), "sinkhorn_iterations": int(sinkhorn_iterations),
            "circle_weight": float(circle_weight), "matching_weight": float(matching_weight),
            "positive_radius_m": float(positive_radius_m), "negative_radius_m": float(negative_radius_m),
            "pos_margin": float(pos_margin), "neg_margin": float(neg_margin), "log_scale": float(log_scale),
        }
        self.confidence_threshold = float(confidence_threshold)
        self.mutual = bool(mutual)
        self.min_matches = max(3, int(min_matches))
        self.acceptance_radius_m = float(acceptance_radius_m)
        self.refine_steps = int(refine_steps)
        self.fallback_steps = int(fallback_steps)
        self.svd_reg = float(svd_reg)
        #: pairs per forward pass in register
        self.chunk = 16

    # ------------------------------------------------------------------ model
    def model_args(self, train) -> dict[str, Any]:
        return {**{k: self.hparams[k] for k in MODEL_KEYS}, "feat_dim": self.feature_dim(train)}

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
        h = self.hparams
        src, tgt = sanitise(b.src.to(fs.dtype), sm), sanitise(b.tgt.to(fs.dtype), tm)
        pos, overlap, res = gt_correspondences(src, tgt, sm, tm, b.T_gt, b.adj_gt, h["positive_radius_m"])
        neg = sm[:, :, None] & tm[:, None, :] & (res > h["negative_radius_m"])
        lc = circle_loss(fs, ft, pos, neg, overlap, h["pos_margin"], h["neg_margin"], h["log_scale"])
        lm = matching_nll(log_plan, pos, sm, tm)
        loss = h["circle_weight"] * lc + h["matching_weight"] * lm
        return loss, {"loss": float(loss.detach()), "circle": float(lc.detach()), "nll": float(lm.detach())}

    # ------------------------------------------------------------------ inference
    def _solve(self, src: Tensor, tgt: Tensor, w: Tensor) -> tuple[Tensor, Tensor]:
        T, ok = G.regularized_procrustes(src, tgt, w, self.svd_reg)
        return T, ok & G.is_proper_rotation(T)

    def _proximity(self, src: Tensor, tgt: Tensor, sm: Tensor, tm: Tensor) -> tuple[Tensor, Tensor]:
        """Geometric-proximity fallback: centroids aligned, then nearest-neighbour Procrustes steps."""
        w = sm.to(src.dtype)
        cs = (src * w[..., None]).sum(1) / w.sum(1, keepdim=True).clamp_min(1)
        wt = tm.to(src.dtype)
        ct = (tgt * wt[..., None]).sum(1) / wt.sum(1, keepdim=True).clamp_min(1)
        T = G.make_transform(torch.eye(3, dtype=src.dtype).expand(src.shape[0], 3, 3), ct - cs)
        ok = torch.ones(src.shape[0], dtype=torch.bool)
        for _ in range(self.fallback_steps):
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
        idx, conf = best_matches(plan, sm, tm, self.mutual)
        tgt_m = G.gather_points(tgt, idx)
        w = conf * (conf >= self.confidence_threshold)
        n_conf = (w > 0).sum(1)
        T, ok = self._solve(src, tgt_m, w)
        for _ in range(self.refine_steps):  # local-to-global refinement: re-weight the inliers
            r = (G.apply_transform(T, src) - tgt_m).norm(dim=-1)
            w_in = conf * (r < self.acceptance_radius_m)
            T_new, ok_new = self._solve(src, tgt_m, w_in)
            take = ok_new & ((w_in > 0).sum(1) >= self.min_matches)
            T = torch.where(take[:, None, None], T_new, T)
        T_fb, ok_fb = self._proximity(src, tgt, sm, tm)
        use_fb = (n_conf < self.min_matches) | ~ok | ~G.is_proper_rotation(T) | failed
        T = torch.where(use_fb[:, None, None], T_fb, T)
        ok = torch.where(use_fb, ok_fb, ok) & G.is_proper_rotation(T) & good
        T = torch.where(ok[:, None, None], T, G.identity(B, dtype=T.dtype, device=T.device))
        return Registration(T_tgt_src=T.to(dtype), ok=ok, adj=plan.to(dtype),
                            info={"matches": n_conf, "fallback": use_fb, "forward_failed": failed})
