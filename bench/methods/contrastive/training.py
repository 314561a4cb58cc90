"""Training the object encoder: SimCLR through the shared training loop (:func:`bench.train.train`: its
optimiser, clipping, seeded per-step generators, checkpoints and logging), on a set of objects' points.

Every step draws ``batch_size`` objects (the loop's seeded epochs of permutations), two views of each from the
step's generator (:mod:`.views`) and takes NT-Xent (:func:`.encoder.nt_xent`) of their projections. Validation
is the top-1 view retrieval of held-out objects (:func:`.retrieval.view_top1`, seeded, so every validation sees
the same views). The settings are :class:`ContrastiveConfig`'s, the ``contrastive_*`` keys of a method's YAML.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import torch

from ...api import LogFn
from ...cache import config_hash
from ...train import TrainConfig, sample_indices, train
from .encoder import SimCLR, nt_xent
from .retrieval import view_top1
from .views import ViewAugmentation, two_views

Tensor = torch.Tensor

#: the YAML keys of :class:`ContrastiveConfig` are its field names with this prefix
PREFIX = "contrastive_"
#: the views' defaults, declared once (:class:`.views.ViewAugmentation`)
_VIEWS = ViewAugmentation()


@dataclass(frozen=True)
class ContrastiveConfig:
    """The encoder (``dim``, EdgeConv ``channels``, ``k`` neighbours), its projection head (``proj_dim``), the
    NT-Xent ``temperature``, the views (:class:`.views.ViewAugmentation`'s fields) and the encoder's own training
    (``steps``, ``batch_size`` objects, Adam ``lr``, ``weight_decay``); ``finetune``: train the encoder further
    with the model that reads its embeddings (False: frozen after its own training)."""

    dim: int = 32
    channels: tuple[int, ...] = (32, 32, 64)
    k: int = 8
    proj_dim: int = 32
    temperature: float = 0.2
    steps: int = 300
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-4
    yaw: bool = _VIEWS.yaw
    tilt_deg: float = _VIEWS.tilt_deg
    jitter_m: float = _VIEWS.jitter_m
    drop: float = _VIEWS.drop
    scale_lo: float = _VIEWS.scale_lo
    scale_hi: float = _VIEWS.scale_hi
    finetune: bool = False

    def network(self) -> dict[str, Any]:
        return {"dim": self.dim, "channels": tuple(self.channels), "k": self.k, "proj_dim": self.proj_dim}

    def views(self) -> ViewAugmentation:
        return ViewAugmentation(**{f.name: getattr(self, f.name) for f in fields(ViewAugmentation)})


def make_simclr(cfg: ContrastiveConfig, seed: int) -> SimCLR:
    """A fresh encoder and head, initialised from ``seed`` (the global generator is left as it was)."""
    with torch.random.fork_rng():
        torch.manual_seed(int(seed))
        return SimCLR(**cfg.network())


def fit_encoder(objects: Tensor, val_objects: Tensor | None, cfg: ContrastiveConfig, seed: int = 0,
                log: LogFn | None = None, checkpoint_dir: str | Path | None = None,
                progress: bool = False) -> tuple[SimCLR, dict[str, float]]:
    """SimCLR on ``objects (R, P, 3)``; validation on ``val_objects (V, P, 3)``. Returns the trained model and
    the loop's last figures, with ``val/top1_untrained`` (the freshly initialised encoder's retrieval)."""
    model = make_simclr(cfg, seed)
    aug = cfg.views()
    objects = objects.float()
    val_fn = None
    figures: dict[str, float] = {}
    if val_objects is not None and len(val_objects) > 1:
        val_objects = val_objects.float()
        figures["val/top1_untrained"] = view_top1(model.encoder, val_objects, aug, seed)

        def val_fn(m):
            return {"top1": view_top1(m.encoder, val_objects, aug, seed)}

    tc = TrainConfig(steps=int(cfg.steps), lr=float(cfg.lr), weight_decay=float(cfg.weight_decay),
                     batch_size=int(cfg.batch_size), seed=int(seed), progress=progress,
                     val_every=max(1, int(cfg.steps) // 2), checkpoint_every=max(1, int(cfg.steps) // 2),
                     key=config_hash({"contrastive": asdict(cfg), "objects": int(len(objects)), "seed": int(seed)}))

    def loss(m: SimCLR, idx: Tensor, gen: torch.Generator):
        v1, v2 = two_views(objects[idx], aug, gen)
        value = nt_xent(m(v1), m(v2), cfg.temperature)
        return value, {"loss": float(value.detach())}

    figures.update(train(model, loss, lambda step: sample_indices(len(objects), tc.batch_size, tc.seed, step),
                         val_fn, tc, log, checkpoint_dir))
    model.eval()
    return model, figures


def distinct_objects(points: Tensor, mask: Tensor) -> Tensor:
    """The distinct real objects ``(R, P, 3)`` of node object points ``points (B, N, P, 3)`` with ``mask (B, N)``
    (padding by repetition copies a node's object: one copy is kept)."""
    real = points[mask]
    if len(real) == 0:
        return real
    return torch.unique(real.reshape(len(real), -1), dim=0).reshape(-1, *real.shape[1:])
