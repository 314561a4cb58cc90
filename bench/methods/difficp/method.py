"""DiffICP: the paper's own small, one-shot differentiable ICP baseline.

Kept from the paper ("Learned Baselines", DiffICP; about 25k parameters, Table
learned_runtime_params): one forward pass, no iterations; a registration network of
shared per-point MLPs of widths 64 and 128 (``hidden``, ``2 * hidden``) on normalised
clouds; differentiable correspondence selection by softmax similarity matching (each
source point's soft target is the probability-weighted mix of the real target points);
a differentiable weighted SVD (:func:`bench.geometry.procrustes`, the benchmark's one
Procrustes); a dual loss, MSE on the transform plus BCE on the correspondences; Adam,
lr 1e-3, weight decay 1e-4.

Adapted (the paper only says "normalised input point clouds"):

* Inputs (``inputs``, :mod:`.inputs`). An MLP of xyz alone is not rotation invariant:
  under the synthetic set's rotations of up to 45 deg a point's coordinates differ in the
  two clouds, so xyz features only match for small rotations; and on a street pair ~10 m
  apart each cloud's own centroid moves with the view, so centred xyz of corresponding
  objects differ by metres. The default ``xyz+dist+knn+rel`` keeps xyz (a coarse
  orientation cue; dropping it lets mirrored matches through) and adds channels computed
  with :func:`bench.geometry.knn` over the valid points: the distance to the centroid, the
  sorted distances to the ``k`` nearest points (rotation and translation invariant) and the
  offsets to them (translation invariant). Each cloud is centred on its own centroid; both
  are divided by one pair scale (the mean of their RMS radii) so that distances compare.
  Repeated points (``fixed_nodes.mode: repeat``) count once everywhere.
* Confidence: ``P_ij = c_i * softmax_j(s_ij / tau)``; ``c_i`` (a linear layer and a sigmoid over
  the point's feature and the evidence of its match: best probability, best similarity,
  cycle score, and the pairwise-length consistency of the soft correspondences, the last not
  in the paper) is the point's Procrustes weight. ``tau`` is learned.
* Loss: ``mse`` = mean squared distance between the source moved by the estimate and by
  ``T_gt`` over the pair scale squared, plus ``bce_weight`` x the BCE of ``P`` (its two factors:
  ``c_i`` against "point i has a counterpart", ``p_ij`` against the correspondences on those rows).
  The BCE target is ``PairBatch.adj_gt`` (folded onto first copies), or without it the nearest
  target of each source point moved by ``T_gt`` (:func:`bench.geometry.nearest_neighbor`);
  pairs further apart than ``corr_gate_m`` after the GT motion are dropped (``adj_gt`` has no
  radius: on partial views it also pairs objects seen in one cloud only).
* Training augmentation (:mod:`bench.methods.augment`): the source turned about its centroid by
  up to ``augment_rotation_deg`` and points dropped with probability ``augment_drop`` (200
  training pairs per street band otherwise overfit).
* Procrustes' SVD has no finite gradient where the soft targets collapse (e.g. uniform matches
  at initialisation): non-finite gradients into its inputs are zeroed (:func:`_finite_grad`).
  The transform is solved on metre coordinates.
"""
from __future__ import annotations

from dataclasses import asdict
from typing import Any, Mapping

import torch

from bench import geometry as G
from bench.api import PairBatch, Registration
from bench.methods.augment import PREFIX, Augmentation, augment
from bench.methods.learned import LearnedMethod, take

from . import inputs as I
from .config import DiffICPLoss, DiffICPNetConfig
from .model import DiffICPNet

Tensor = torch.Tensor


def _finite_grad(x: Tensor) -> Tensor:
    """``x`` unchanged forward; its gradient with NaN/inf entries set to 0."""
    if x.requires_grad:
        x.register_hook(lambda g: torch.nan_to_num(g, nan=0.0, posinf=0.0, neginf=0.0))
    return x


def fold(adj: Tensor, rep_src: Tensor, rep_tgt: Tensor) -> Tensor:
    """Move the correspondences of repeated points onto their first copies:
    ``adj (B, N, M)`` bool, ``rep_* (B, N)/(B, M)`` -> ``(B, N, M)`` bool."""
    a = adj.to(torch.float32)
    out = torch.zeros_like(a).scatter_reduce(-1, rep_tgt[:, None, :].expand_as(a), a, "amax")
    out = torch.zeros_like(a).scatter_reduce(1, rep_src[:, :, None].expand_as(a), out, "amax")
    return out > 0


def correspondence_target(batch: PairBatch, valid_src: Tensor, valid_tgt: Tensor, rep_src: Tensor,
                          rep_tgt: Tensor, gate_m: float | None = None) -> Tensor:
    """The BCE target ``(B, N, M)`` bool: ``adj_gt`` folded onto first copies, or (no
    ``adj_gt``) each valid source point's nearest valid target after moving it by ``T_gt``.
    ``gate_m``: drop the pairs further apart than this (metres) once the source is moved by
    ``T_gt`` (nearest-neighbour ground truth without a radius matches points that have no
    counterpart in a partial view); None keeps them all."""
    moved = G.apply_transform(batch.T_gt.to(batch.src.dtype), batch.src)
    if batch.adj_gt is not None:
        y = fold(batch.adj_gt.to(torch.bool), rep_src, rep_tgt)
    else:
        _, idx = G.nearest_neighbor(moved, batch.tgt, ref_mask=valid_tgt)
        y = torch.zeros(batch.src.shape[0], batch.src.shape[1], batch.tgt.shape[1], dtype=torch.bool,
                        device=batch.src.device)
        y.scatter_(-1, idx[..., None], True)
    if gate_m is not None:
        y = y & (torch.cdist(moved, batch.tgt) <= float(gate_m))
    return y & valid_src[:, :, None] & valid_tgt[:, None, :]


def correspondence_bce(log_p: Tensor, conf: Tensor, y: Tensor, valid_src: Tensor, valid_tgt: Tensor) -> Tensor:
    """BCE of the predicted correspondences ``P_ij = conf_i * p_ij`` against ``y (B, N, M)``
    bool, per pair ``(B,)``, in its two factors: the confidence ``conf (B, N)`` against "source
    point i has a counterpart" (``y`` has a True in row i), plus, on the rows that have one, the
    match probabilities ``p = exp(log_p) (B, N, M)`` against ``y`` summed over the valid
    targets. Averaged over the valid source points ``valid_src (B, N)``."""
    pair = valid_src[:, :, None] & valid_tgt[:, None, :]
    has = (y & pair).any(-1)
    c = conf.clamp(1e-6, 1 - 1e-6)
    conf_bce = -torch.where(has, torch.log(c), torch.log1p(-c))
    lp = log_p.clamp(min=-30.0, max=-1e-7)
    ll = torch.where(pair, torch.where(y, lp, torch.log1p(-lp.exp())), torch.zeros_like(lp))
    match_bce = -ll.sum(-1)
    per_point = conf_bce + torch.where(has, match_bce, torch.zeros_like(match_bce))
    w = valid_src.to(per_point.dtype)
    return (per_point * w).sum(-1) / w.sum(-1).clamp_min(1.0)


class DiffICP(LearnedMethod):
    """One-shot differentiable ICP (see the module docstring). Config: :class:`~.config.DiffICPNetConfig`,
    :class:`~.config.DiffICPLoss`, ``augment_*`` (:class:`bench.methods.augment.Augmentation`),
    ``use_features`` and the keys of :class:`bench.train.TrainConfig`, all flat in the YAML."""

    name = "difficp"
    kind = "learned"
    teacher = None
    prepares = ("fixed node count (padding masked; repeated nodes count once); each cloud centred on its own "
                "centroid, both scaled by the pair's mean RMS radius; transform solved in metres")

    def __init__(self, **cfg: Any):
        self.net = take(DiffICPNetConfig, cfg)
        self.objective = take(DiffICPLoss, cfg)
        self.augmentation = take(Augmentation, cfg, PREFIX)
        super().__init__(**cfg)
        self.hparams = asdict(self.net)

    def key_parts(self) -> Mapping[str, Any]:
        return {**self.hparams, **asdict(self.objective), "augment": asdict(self.augmentation)}

    def make_model(self, args: Mapping[str, Any]) -> torch.nn.Module:
        in_dim = I.channels(args["inputs"], args["k"]) + int(args.get("feat_dim", 0))
        return DiffICPNet(in_dim, args["hidden"], args["global_feat"], args["temperature"],
                          args["learn_temperature"], float(args.get("consistency_sigma", 0.0)))

    # ------------------------------------------------------------------ forward
    def forward(self, model: torch.nn.Module, batch: PairBatch) -> dict[str, Tensor]:
        """One pass. Returns ``T (B, 4, 4)``, ``ok``/``bad (B,)``, ``log_p (B, N, M)``, ``conf (B, N)``,
        the masks ``valid_src (B, N)``, ``valid_tgt (B, M)``, ``rep_src``, ``rep_tgt``, ``scale (B,)``."""
        args = self.model_args_ or {}
        k, inputs = int(args.get("k", self.net.k)), args.get("inputs", self.net.inputs)
        sm, tm = batch.masks()
        src, bad_s = I.sanitize(batch.src, sm)
        tgt, bad_t = I.sanitize(batch.tgt, tm)
        bad = bad_s | bad_t
        sm, tm = sm & ~bad[:, None], tm & ~bad[:, None]
        valid_s, rep_s = I.first_copies(src, sm)
        valid_t, rep_t = I.first_copies(tgt, tm)
        c_s, r_s = I.centre_scale(src, valid_s)
        c_t, r_t = I.centre_scale(tgt, valid_t)
        scale = I.pair_scale(r_s, r_t)
        x_s = I.descriptors(src, valid_s, c_s, scale, inputs, k)
        x_t = I.descriptors(tgt, valid_t, c_t, scale, inputs, k)
        if batch.src_feat is not None and batch.tgt_feat is not None and int(args.get("feat_dim", 0)) > 0:
            f_s = torch.nan_to_num(batch.src_feat.to(x_s.dtype)) * valid_s[..., None]
            f_t = torch.nan_to_num(batch.tgt_feat.to(x_t.dtype)) * valid_t[..., None]
            x_s, x_t = torch.cat([x_s, f_s], -1), torch.cat([x_t, f_t], -1)
        pos_s = (src - c_s[:, None]) / scale[:, None, None]
        pos_t = (tgt - c_t[:, None]) / scale[:, None, None]
        log_p, conf = model(x_s, x_t, valid_s, valid_t, pos_s, pos_t)
        p = log_p.exp()
        soft_tgt = _finite_grad(p @ tgt)  # (B, N, 3) metres
        w = _finite_grad(conf * valid_s.to(conf.dtype))
        T, ok = G.procrustes(src, soft_tgt, w)
        few = (valid_s.sum(-1) < 3) | (valid_t.sum(-1) < 3)
        ok = ok & ~bad & ~few & torch.isfinite(T).all(-1).all(-1)
        T = torch.where(ok[:, None, None], T, G.identity(T.shape[0], T.dtype, T.device))
        return {"T": T, "ok": ok, "bad": bad | few, "log_p": log_p, "conf": conf, "src": src, "valid_src": valid_s,
                "valid_tgt": valid_t, "rep_src": rep_s, "rep_tgt": rep_t, "scale": scale}

    # ------------------------------------------------------------------ training
    def loss(self, model: torch.nn.Module, batch: PairBatch, gen: torch.Generator | None):
        batch = augment(batch, self.augmentation, gen)  # training only (validation passes no generator)
        out = self.forward(model, batch)
        vs, vt = out["valid_src"], out["valid_tgt"]
        keep = ~out["bad"]
        ws = (vs & keep[:, None]).to(out["src"].dtype)
        n_s = ws.sum(-1).clamp_min(1.0)
        # MSE on the moved source, in units of the pair scale
        T_gt = batch.T_gt.to(out["src"].dtype)
        err = (G.apply_transform(out["T"], out["src"]) - G.apply_transform(T_gt, out["src"])).square().sum(-1)
        mse = ((err * ws).sum(-1) / n_s / out["scale"].square())
        y = correspondence_target(batch.replace(src=out["src"]), vs, vt, out["rep_src"], out["rep_tgt"],
                                  self.objective.corr_gate_m)
        bce = correspondence_bce(out["log_p"], out["conf"], y, vs & keep[:, None], vt)
        n = keep.sum().clamp_min(1)
        mse, bce = (mse * keep).sum() / n, (bce * keep).sum() / n
        total = mse + self.objective.bce_weight * bce
        return total, {"loss": float(total.detach()), "mse": float(mse.detach()), "bce": float(bce.detach()),
                       "temperature": float(model.temperature().detach())}

    # ------------------------------------------------------------------ inference
    def infer(self, model: torch.nn.Module, batch: PairBatch) -> Registration:
        out = self.forward(model, self.in_model_dtype(batch, model))
        P = out["log_p"].exp() * out["conf"][..., None]
        return Registration(T_tgt_src=out["T"], ok=out["ok"], adj=P,
                            info={"temperature": float(model.temperature())})
