"""NAR-*ICP on contrastive object embeddings: the paper's integration experiment (its section "Integration of
NAR-*ICP in Learning Pipelines").

Each node's input is the embedding of its object's points (:mod:`bench.methods.contrastive`: SimCLR, an EdgeConv
encoder), not its coordinates (``use_coords: false``; ``true`` keeps both); the teacher still runs on the
centroids, so the trajectories, the hints and the losses are those of the coordinate model of the same name
without ``_contrastive``. Training (:class:`NARICPContrastive`) first fits the encoder on the training split's
objects (the shared training loop, logged under ``contrastive/``, checkpointed in ``encoder/`` beside the
model's), then the NAR model on its embeddings: frozen (``contrastive_finetune: false``) or trained on with it.
The datasets must carry object points (their ``object_points`` option).
"""
from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any, Mapping

import torch
from torch import nn

from ...api import FitContext, InputError, PairBatch
from ..contrastive.encoder import PointEncoder
from ..contrastive.training import PREFIX, ContrastiveConfig, distinct_objects, fit_encoder
from ..learned import take
from .config import NARConfig
from .method import NARICP
from .model import NARModel

Tensor = torch.Tensor


def require_points(pairs, who: str) -> None:
    """``pairs`` (a batch or a split) must carry object points."""
    if pairs.src_points is None or pairs.tgt_points is None:
        raise InputError(f"{who} reads each node's object points, and these pairs have none: use a dataset with "
                         "object_points (e.g. +data_overrides.kitti_objects.object_points=32)")


class ContrastiveNAR(nn.Module):
    """A NAR model whose node features are its encoder's embeddings of the nodes' object points: the batch's
    ``src_feat``/``tgt_feat`` become ``(B, N, dim)`` unit embeddings (zero on padding). A frozen encoder stays in
    eval mode and out of the gradients."""

    def __init__(self, nar: NARModel, encoder: PointEncoder, finetune: bool = False):
        super().__init__()
        self.nar, self.encoder, self.finetune = nar, encoder, bool(finetune)
        self.cfg = nar.cfg
        if not self.finetune:
            self.encoder.requires_grad_(False)

    def train(self, mode: bool = True) -> "ContrastiveNAR":
        super().train(mode)
        if not self.finetune:
            self.encoder.eval()
        return self

    def _embed(self, points: Tensor, mask: Tensor) -> Tensor:
        out = points.new_zeros(*mask.shape, self.encoder.dim)
        if mask.any():
            out[mask] = self.encoder.embed(points[mask])
        return out

    def embedded(self, batch: PairBatch) -> PairBatch:
        """``batch`` with the embeddings as its node features, and its padded nodes' coordinates zeroed: the
        nearest-neighbour search centres the reference cloud on the mean of all its nodes, padding included
        (``bench.geometry.nearest_neighbor``), so what padding held reached the distances by rounding (~1e-6 m);
        the coordinate models keep that, their outputs being held bit-equal (tests/test_probe_specs.py)."""
        require_points(batch, "a contrastive NAR-*ICP model")
        sm, tm = batch.masks()
        with torch.set_grad_enabled(self.finetune and torch.is_grad_enabled()):
            feats = {"src_feat": self._embed(batch.src_points.to(batch.src), sm),
                     "tgt_feat": self._embed(batch.tgt_points.to(batch.tgt), tm)}
        zero = {k: torch.where(m[..., None], getattr(batch, k), torch.zeros_like(getattr(batch, k)))
                for k, m in (("src", sm), ("tgt", tm))}
        return batch.replace(**feats, **zero)

    def training_loss(self, batch: PairBatch, traj, tf_prob: float = 0.0, generator: torch.Generator | None = None):
        return self.nar.training_loss(self.embedded(batch), traj, tf_prob, generator)

    @torch.no_grad()
    def rollout(self, batch: PairBatch, max_steps: int = 30, n_steps: Tensor | None = None) -> dict[str, Tensor]:
        return self.nar.rollout(self.embedded(batch), max_steps, n_steps)


class NARICPContrastive(NARICP):
    """:class:`NARICP` with contrastive object embeddings as its input nodes. Constructor keys: NARICP's, plus
    :class:`~bench.methods.contrastive.training.ContrastiveConfig`'s with the prefix ``contrastive_``
    (``bench/conf/base/contrastive.yaml``)."""

    prepares = ("fixed node count; each node's object points embedded by a contrastive (SimCLR) EdgeConv encoder "
                "trained on the training split's objects; coordinates min-max scaled per pair for the hints")
    #: what a dataset must carry for this method (the conformance tests give it)
    needs_object_points = True

    def __init__(self, **kw: Any):
        self.contrastive = take(ContrastiveConfig, kw, PREFIX)
        super().__init__(**kw)
        self.hparams["contrastive"] = asdict(self.contrastive)
        self._encoder_state: dict[str, Tensor] | None = None
        self._encoder_figures: dict[str, float] = {}

    def model_args(self, train) -> dict[str, Any]:
        nar = {**super().model_args(train), "feat_dim": self.contrastive.dim}
        net = self.contrastive.network()
        return {"nar": nar, "encoder": {"dim": net["dim"], "channels": list(net["channels"]), "k": net["k"]},
                "finetune": self.contrastive.finetune}

    def make_model(self, args: Mapping[str, Any]) -> ContrastiveNAR:
        nar = NARModel(NARConfig(**args["nar"]))
        enc = args["encoder"]
        encoder = PointEncoder(int(enc["dim"]), tuple(enc["channels"]), int(enc["k"]))
        if self._encoder_state is not None:  # fit: the encoder trained in prepare
            encoder.load_state_dict(self._encoder_state)
        return ContrastiveNAR(nar, encoder, bool(args["finetune"]))

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self._encoder_state = None
        super(NARICP, self).load_state_dict(state)

    def prepare(self, train, val, ctx: FitContext) -> None:
        """The teacher's trajectories (NARICP's), then the encoder, trained on the training split's distinct
        objects and validated on the validation split's."""
        require_points(train, self.name)
        super().prepare(train, val, ctx)
        objects = torch.cat([distinct_objects(train.src_points, train.src_mask),
                             distinct_objects(train.tgt_points, train.tgt_mask)])
        held = None
        if val is not None and val.src_points is not None and len(val):
            held = distinct_objects(val.src_points, val.src_mask)
        log = None if ctx.log is None else (lambda m, step: ctx.log({f"contrastive/{k}": v for k, v in m.items()}, step))
        ckpt = None if ctx.checkpoint_dir is None else Path(ctx.checkpoint_dir) / "encoder"
        simclr, figures = fit_encoder(objects, held, self.contrastive, ctx.seed, log, ckpt, ctx.progress)
        self._encoder_state = {k: v.detach().clone() for k, v in simclr.encoder.state_dict().items()}
        self._encoder_figures = {f"contrastive_{k.replace('/', '_')}": v for k, v in figures.items()}
        self._encoder_figures["contrastive_objects"] = float(len(objects))

    def fit(self, train, val, ctx: FitContext) -> dict[str, float]:
        out = super().fit(train, val, ctx)
        self._encoder_state = None
        return {**out, **self._encoder_figures}
