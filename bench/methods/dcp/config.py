"""DCP's settings, one typed group each (the flat keys of ``bench/conf/method/dcp.yaml``;
:func:`bench.methods.learned.take` deals them out). Keys marked "not in DCP" are this
adaptation's, measured on street_sim (reports/baselines/dcp.md)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class DCPNetConfig:
    """The network (:class:`~.model.DCPNet`)."""

    #: ``emb_dims``, the DGCNN output and Transformer width (DCP-v2: 512)
    hidden: int = 512
    #: the four EdgeConv widths (DCP: 64, 64, 128, 256)
    channels: tuple[int, ...] = (64, 64, 128, 256)
    #: neighbours per point at most (DCP: 20); each cloud uses ``min(k, real - 1)``
    k: int = 20
    #: Transformer layers, heads (lowered to a divisor of ``hidden`` where it is not one), feed-forward width
    n_blocks: int = 1
    n_heads: int = 4
    ff_dims: int = 1024
    #: circular passes (the paper: 5)
    iterations: int = 5
    #: not in DCP, whose passes are this adaptation's: stop gradients through the previous passes' estimate
    detach: bool = False
    #: each source point's Procrustes weight: ``mask`` (DCP: every real source point alike), ``slack`` (not in
    #: DCP: a learned "no match" logit joins each source point's softmax; its match is the normalised mix of
    #: targets and its weight the mass on real targets; measured ineffective once trained, see ``model.py``) or
    #: ``confidence`` (not in DCP: DCP's soft match, weighted by a learned sigmoid of the point's feature, its
    #: residual to the match and the match's peak)
    weighting: str = "confidence"
    #: DGCNN's norm: ``pair`` (not in DCP: statistics per pair), ``instance`` (not in DCP: per cloud) or
    #: ``batch`` (DCP's batch norm, masked); see ``layers.py``
    norm: str = "pair"
    #: not in DCP: add ``-beta_k |x_i - y_j|^2`` to pass ``k``'s match logits (``beta_k`` learned, normalised
    #: units), so nearer targets score higher
    proximity: bool = False

    def model_args(self, feat_dim: int) -> dict:
        """The JSON-able arguments of :class:`~.model.DCPNet` (stored with the weights)."""
        heads = self.n_heads
        while self.hidden % heads:  # a tiny width (e.g. conformance's hidden=8) keeps a divisor head count
            heads -= 1
        return {"emb_dims": self.hidden, "channels": list(self.channels), "k": self.k, "n_blocks": self.n_blocks,
                "n_heads": heads, "ff_dims": self.ff_dims, "iterations": self.iterations, "detach": self.detach,
                "weighting": self.weighting, "norm": self.norm, "proximity": self.proximity, "feat_dim": feat_dim}


@dataclass(frozen=True)
class DCPLoss:
    """DCP's loss ``rotation_weight ||R^T R_gt - I||_F^2 + ||t - t_gt||^2`` on every pass's estimate."""

    #: weight of the rotation term (DCP: 1)
    rotation_weight: float = 1.0
