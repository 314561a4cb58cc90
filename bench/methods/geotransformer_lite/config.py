"""GeoTransformerLite's settings, one typed group each (the flat keys of
``bench/conf/method/geotransformer_lite.yaml``; :func:`bench.methods.learned.take` deals them out).
Radii ``*_m`` in metres."""
from __future__ import annotations

from dataclasses import dataclass

EMBED_UNITS = ("normalised", "metres")


@dataclass(frozen=True)
class GeoNetConfig:
    """The network (:class:`~.model.GeoTransformerLiteNet`)."""

    #: the 3-layer linear encoder's hidden / output widths (the paper: 64 / 256)
    backbone_hidden: int = 64
    backbone_out: int = 256
    #: transformer width and output (the paper: 128 / 256)
    hidden: int = 128
    out_dim: int = 256
    num_heads: int = 8
    #: alternating self (geometric RPE) / cross blocks, self first
    blocks: int = 8
    #: distance temperature: in units of each cloud's RMS radius (``embed_units: normalised``) or metres
    sigma_d: float = 3.0
    #: angle temperature, degrees (the paper's 8; the original GeoTransformer: 15)
    sigma_a: float = 8.0
    #: angular neighbours (the paper: 5; the original: 3)
    angle_k: int = 5
    #: ``normalised`` (the clouds the network sees) or ``metres`` (the original's unit)
    embed_units: str = "normalised"
    dropout: float = 0.1
    sinkhorn_iterations: int = 100

    def __post_init__(self) -> None:
        if self.embed_units not in EMBED_UNITS:
            raise ValueError(f"embed_units must be 'normalised' or 'metres', got {self.embed_units!r}")


@dataclass(frozen=True)
class GeoLoss:
    """The overlap-aware circle loss on the features plus the NLL of the GT assignment under the plan."""

    circle_weight: float = 1.0
    matching_weight: float = 1.0
    #: GT correspondence radius (moved source to target)
    positive_radius_m: float = 1.0
    #: circle-loss negatives: pairs farther apart than this
    negative_radius_m: float = 2.0
    #: the original's margins (= optimal values) and log scale
    pos_margin: float = 0.1
    neg_margin: float = 1.4
    log_scale: float = 24.0


@dataclass(frozen=True)
class GeoInference:
    """Mutual confident matches, weighted Procrustes, local-to-global refinement, proximity fallback."""

    confidence_threshold: float = 0.05
    mutual: bool = True
    #: fewer confident matches: the proximity fallback (at least 3)
    min_matches: int = 3
    acceptance_radius_m: float = 1.0
    refine_steps: int = 5
    fallback_steps: int = 5
    #: Tikhonov regulariser of the Procrustes cross-covariance, relative (:func:`bench.geometry.regularized_procrustes`)
    svd_reg: float = 1e-6

    def __post_init__(self) -> None:
        object.__setattr__(self, "min_matches", max(3, self.min_matches))
