"""``DCP``: Deep Closest Point (Wang & Solomon 2019) as the NAR-*ICP paper adapts it
to object centroids, on the learned-method base.

Kept: DGCNN (EdgeConv) embeddings, DCP-v2's Transformer pointer, the SVD head on
feature-similarity correspondences, DCP's loss ``||R^T R_gt - I||_F^2 + ||t - t_gt||^2``
(weight decay from the optimiser config standing in for the paper's ``lambda ||theta||^2``).
Adapted (the paper's "Learned Baselines"): input-aware k (never above a padded cloud's
real points), soft correspondences, ``iterations`` circular passes on the progressively
moved source with the loss on every accumulated transform, no cycle consistency;
per-pair normalised inputs (shared scale, translation in normalised units in the loss),
the final transform in metres. Beyond the paper, all measured on street_sim (see
``model.py``, ``layers.py`` and reports/baselines/dcp.md): per-pair instead of batch
statistics in DGCNN's norms (``norm``), a learned per-point confidence as each source point's
Procrustes weight (``weighting: confidence``; DCP weighs every point alike, which partial
overlap punishes), a learned per-pass proximity term in the match logits (``proximity``),
training augmentation (``augment_*``, :mod:`bench.methods.augment`) and a weight on the loss's
rotation term (``rotation_weight``, 1 as in DCP).
"""
from __future__ import annotations

from dataclasses import asdict
from typing import Any, Mapping

import torch

from bench import geometry as G
from bench.api import PairBatch, Registration
from bench.methods.augment import PREFIX, Augmentation, augment
from bench.methods.learned import LearnedMethod, take

from .config import DCPLoss, DCPNetConfig
from .model import DCPNet, normalise, to_metres, to_normalised

Tensor = torch.Tensor


class DCP(LearnedMethod):
    """Deep Closest Point, adapted. Config: :class:`~.config.DCPNetConfig` (the network),
    :class:`~.config.DCPLoss`, ``augment_*`` (:class:`bench.methods.augment.Augmentation`; DCP draws
    fresh random transforms of ModelNet shapes instead; all off by default), ``use_features`` and
    the keys of :class:`bench.train.TrainConfig`, all flat in ``bench/conf/method/dcp.yaml``."""

    name = "dcp"
    kind = "learned"
    teacher = None
    prepares = ("each pair normalised: each cloud centred on its own centroid, one shared scale; "
                "fixed node count (the dataset's padding/masking)")

    def __init__(self, **cfg: Any):
        self.net = take(DCPNetConfig, cfg)
        self.objective = take(DCPLoss, cfg)
        self.augmentation = take(Augmentation, cfg, PREFIX)
        super().__init__(**cfg)

    def model_args(self, train) -> dict[str, Any]:
        return self.net.model_args(self.feature_dim(train))

    def key_parts(self) -> Mapping[str, Any]:
        return {**asdict(self.net), **asdict(self.objective), "augment": asdict(self.augmentation)}

    def make_model(self, args: Mapping[str, Any]) -> torch.nn.Module:
        return DCPNet(**args)

    # ------------------------------------------------------------------ inputs
    def _inputs(self, b: PairBatch):
        """Padding zeroed, bad pairs (non-finite real input, < 3 real points) blanked out,
        clouds normalised. Returns ``(src, tgt, sm, tm, sf, tf, frame, good (B,))``."""
        sm, tm = b.masks()
        good = self.registrable(b)
        src = torch.where(sm[..., None], b.src, torch.zeros_like(b.src))
        tgt = torch.where(tm[..., None], b.tgt, torch.zeros_like(b.tgt))
        sf = tf = None
        if b.src_feat is not None and b.tgt_feat is not None:
            sf = torch.where(sm[..., None], b.src_feat, torch.zeros_like(b.src_feat)).to(src.dtype)
            tf = torch.where(tm[..., None], b.tgt_feat, torch.zeros_like(b.tgt_feat)).to(src.dtype)
            sf = torch.where(good[:, None, None], sf, torch.zeros_like(sf))
            tf = torch.where(good[:, None, None], tf, torch.zeros_like(tf))
        src = torch.where(good[:, None, None], src, torch.zeros_like(src))
        tgt = torch.where(good[:, None, None], tgt, torch.zeros_like(tgt))
        src_n, tgt_n, frame = normalise(src, tgt, sm, tm)
        return src_n, tgt_n, sm, tm, sf, tf, frame, good

    # ------------------------------------------------------------------ training
    def loss(self, model, b: PairBatch, gen):
        b = augment(b, self.augmentation, gen)
        src, tgt, sm, tm, sf, tf, frame, good = self._inputs(b)
        Ts, _, _ = model(src, tgt, sm, tm, sf, tf)
        gt = to_normalised(b.T_gt.to(src.dtype), frame)
        R_gt, t_gt = gt[:, :3, :3], gt[:, :3, 3]
        eye = torch.eye(3, dtype=src.dtype, device=src.device)
        w = good.to(src.dtype) / good.sum().clamp_min(1)
        total = src.new_zeros(())
        figures: dict[str, float] = {}
        for i, T in enumerate(Ts):
            rot = (T[:, :3, :3].transpose(1, 2) @ R_gt - eye).square().sum((-1, -2))
            tr = (T[:, :3, 3] - t_gt).square().sum(-1)
            total = total + ((self.objective.rotation_weight * rot + tr) * w).sum()
            if i == len(Ts) - 1:
                figures = {"loss_rot": float((rot * w).sum().detach()), "loss_trans": float((tr * w).sum().detach())}
        return total, {"loss": float(total.detach()), **figures}

    # ------------------------------------------------------------------ inference
    def infer(self, model: DCPNet, b: PairBatch) -> Registration:
        b = self.in_model_dtype(b, model)
        src, tgt, sm, tm, sf, tf, frame, good = self._inputs(b)
        Ts, ok, _ = model(src, tgt, sm, tm, sf, tf)
        T = to_metres(Ts[-1], frame)
        finite = torch.isfinite(T).all(-1).all(-1)
        ok = ok & good & finite
        eye = G.identity(T.shape[0], dtype=T.dtype, device=T.device)
        T = torch.where((good & finite)[:, None, None], T, eye)
        steps = torch.full((T.shape[0],), len(Ts), dtype=torch.long, device=T.device)
        sm = b.masks()[0]
        moved = G.apply_transform(T, torch.where(sm[..., None], torch.nan_to_num(b.src), torch.zeros_like(b.src)))
        return Registration(T_tgt_src=T, ok=ok, src_final=moved,
                            steps=steps)
