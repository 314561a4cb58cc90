"""DiffICP's settings, one typed group each (the flat keys of ``bench/conf/method/difficp.yaml``;
:func:`bench.methods.learned.take` deals them out)."""
from __future__ import annotations

from dataclasses import dataclass

from . import inputs as I


@dataclass(frozen=True)
class DiffICPNetConfig:
    """The registration network (:class:`~.model.DiffICPNet`) and its input channels."""

    #: MLP widths ``hidden`` / ``2 * hidden`` (the paper: 64 / 128)
    hidden: int = 64
    #: neighbours of the k-NN channels
    k: int = 8
    #: channel groups joined by ``+`` (:mod:`.inputs`)
    inputs: str = "xyz+dist+knn+rel"
    #: the head also sees the cloud's max-pooled feature
    global_feat: bool = False
    #: initial softmax temperature
    temperature: float = 0.1
    learn_temperature: bool = True
    #: pairwise-length consistency as confidence evidence (pair-scale units); 0: off
    consistency_sigma: float = 0.1

    def __post_init__(self) -> None:
        I.channels(self.inputs, self.k)  # validates the channel groups


@dataclass(frozen=True)
class DiffICPLoss:
    """``MSE(moved source, pair-scale units) + bce_weight * BCE(correspondences)``."""

    bce_weight: float = 0.05
    #: ground-truth correspondences further apart than this (metres) after ``T_gt`` are dropped; None keeps all
    corr_gate_m: float | None = 1.0
