"""PredatorLite's settings, one typed group each (the flat keys of
``bench/conf/method/predator_lite.yaml``; :func:`bench.methods.learned.take` deals them out)."""
from __future__ import annotations

from dataclasses import dataclass

MATCHING = ("mutual", "both")


@dataclass(frozen=True)
class PredatorNetConfig:
    """The network (:class:`~.model.PredatorNet`) and its neighbourhood radius."""

    #: first KPFCNN width (doubles per stage)
    hidden: int = 32
    stages: int = 2
    #: resnetb blocks after each "strided" one (the original: 2)
    blocks: int = 1
    gnn_dim: int = 64
    #: the final descriptor's width (the paper: 32)
    out_dim: int = 32
    gnn_layers: tuple[str, ...] = ("self", "cross", "self")
    gnn_k: int = 10
    heads: int = 4
    num_kernel: int = 15
    #: kernel sphere radius / neighbourhood radius
    kp_ratio: float = 0.6
    #: kernel point influence / neighbourhood radius
    sigma_ratio: float = 0.5
    #: neighbourhood radius = ``radius_mult`` x the median nearest-neighbour spacing
    radius_mult: float = 2.5
    #: the radius's growth per stage (the original's subsampling doubled it)
    radius_growth: float = 2.0
    #: ``batch`` (KPConv's, masked) or ``instance`` (masked, per cloud)
    norm: str = "batch"

    def model_args(self, feat_dim: int) -> dict:
        """The JSON-able arguments stored with the weights: PredatorNet's, plus ``radius_mult``."""
        return {"hidden": self.hidden, "stages": self.stages, "blocks": self.blocks, "gnn_dim": self.gnn_dim,
                "out_dim": self.out_dim, "gnn_layers": list(self.gnn_layers), "gnn_k": self.gnn_k,
                "heads": self.heads, "num_kernel": self.num_kernel, "kp_ratio": self.kp_ratio,
                "sigma_ratio": self.sigma_ratio, "radius_growth": self.radius_growth, "norm": self.norm,
                "radius_mult": self.radius_mult, "feat_dim": feat_dim}


@dataclass(frozen=True)
class PredatorLoss:
    """Circle loss on the descriptors plus the overlap and saliency BCEs (:mod:`.losses`)."""

    w_circle: float = 1.0
    w_overlap: float = 1.0
    w_saliency: float = 1.0
    log_scale: float = 24.0
    pos_margin: float = 0.1
    neg_margin: float = 1.4
    pos_optimal: float = 0.1
    neg_optimal: float = 1.4
    #: negatives lie beyond the closest match + ``safe_ratio`` x the point spacing
    safe_ratio: float = 0.25


@dataclass(frozen=True)
class PredatorInference:
    """Sampling, matching and the weighted Procrustes + IRLS that stand in for RANSAC."""

    #: points sampled by ``overlap * saliency``; clouds with fewer keep every point
    num_samples: int = 256
    #: ``mutual`` descriptor matches (both directions' where fewer than 3) or ``both`` directions always
    matching: str = "mutual"
    #: a correspondence's weight = (``overlap * saliency`` of both points) ** ``score_power`` (0: uniform)
    score_power: float = 0.5
    #: Geman-McClure reweightings after the weighted fit
    robust_iters: int = 5
    #: the IRLS scale's floor, x the point spacing
    robust_min_ratio: float = 0.05

    def __post_init__(self) -> None:
        if self.matching not in MATCHING:
            raise ValueError(f"predator_lite: matching must be 'mutual' or 'both', got {self.matching!r}")
