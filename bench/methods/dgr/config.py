"""DGR's settings, one typed group each (the flat keys of ``bench/conf/method/dgr.yaml``;
:func:`bench.methods.learned.take` deals them out). Lengths are in normalised units (the pair
scale: the mean RMS radius of the two clouds)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class DGRNetConfig:
    """The feature network (FCGF's role) and the 6-D inlier network (:class:`~.model.DGRNet`)."""

    #: feature network width, residual k-NN blocks, neighbours per point
    hidden: int = 32
    blocks: int = 2
    #: the descriptor's width (FCGF's: 32)
    feat_out: int = 32
    k: int = 16
    inlier_hidden: int = 64
    inlier_blocks: int = 2
    #: neighbours in the 6-D correspondence space
    inlier_k: int = 8


@dataclass(frozen=True)
class DGRLoss:
    """FCGF's hardest-contrastive loss, the inlier BCE and DGR's optional transform loss."""

    #: a source point's GT positive lies within ``pos_radius``; negatives beyond ``neg_radius``
    pos_radius: float = 0.05
    neg_radius: float = 0.1
    #: FCGF's margins
    pos_margin: float = 0.1
    neg_margin: float = 1.4
    #: hardest-negative candidates per step (0: all)
    hn_samples: int = 0
    #: a match is an inlier within this distance of the GT-moved source
    inlier_threshold: float = 0.05
    feature_weight: float = 1.0
    inlier_weight: float = 1.0
    #: DGR's loss on the final transform (through weighted Procrustes); 0: off
    transform_weight: float = 0.0


@dataclass(frozen=True)
class DGRRegistration:
    """The matches and DGR's weighted Procrustes with its safeguard (:mod:`.matching`)."""

    #: at least ``max(min_matches, ceil(min_fraction * n))`` correspondences (the original: 200)
    min_matches: int = 10
    min_fraction: float = 0.1
    #: fewer selected matches than this: the uniform ``fallback_confidence``
    few_matches: int = 10
    fallback_confidence: float = 0.5
    #: inlier probabilities under this count 0 (DGR's weight clipping)
    clip_weight: float = 0.05
    #: added to every selected match's weight
    weight_floor: float = 1e-3
    #: weight sum under this (or a degenerate solve): unweighted Procrustes over all matches
    safeguard_wsum: float = 2.0
