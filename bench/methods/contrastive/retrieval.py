"""How well embeddings separate objects (no training here; plain tensors in, numbers out).

* :func:`view_top1`: held-out objects, two augmented views each; the fraction of views whose nearest view of
  the other set (cosine) is the same object's (both directions, averaged). Chance: one over the objects.
* :func:`match_top1`: the objects two scans share (``pairs (K, 2)`` of source and target indices, e.g.
  :func:`bench.data.stats.mutual_matches`); the fraction of matched source objects whose nearest target
  embedding is their match. :func:`class_top1` is what the class alone gives (the match among the target's
  objects of its class, drawn at random: one over their number) and :func:`chance_top1` what random features
  give (one over the target's objects).
"""
from __future__ import annotations

import numpy as np
import torch

from .encoder import PointEncoder
from .views import ViewAugmentation, two_views

Tensor = torch.Tensor


@torch.no_grad()
def embed(encoder: PointEncoder, points: Tensor, batch: int = 1024) -> Tensor:
    """Unit embeddings ``(R, dim)`` of objects ``points (R, P, 3)``, the encoder in eval mode."""
    was = encoder.training
    encoder.eval()
    out = [encoder.embed(points[s:s + batch].float()) for s in range(0, len(points), batch)]
    encoder.train(was)
    return torch.cat(out) if out else points.new_zeros(0, encoder.dim)


def top1(a: Tensor, b: Tensor) -> float:
    """Fraction of rows ``i`` of ``a (K, d)`` whose most similar row of ``b (K, d)`` is row ``i``, and the
    other way round, averaged."""
    sim = a @ b.T
    ar = torch.arange(len(a))
    return 0.5 * float((sim.argmax(1) == ar).double().mean() + (sim.argmax(0) == ar).double().mean())


def view_top1(encoder: PointEncoder, points: Tensor, aug: ViewAugmentation, seed: int = 0) -> float:
    """Top-1 retrieval of the other view among ``points (R, P, 3)``'s views (seeded)."""
    v1, v2 = two_views(points.float(), aug, torch.Generator().manual_seed(int(seed)))
    return top1(embed(encoder, v1), embed(encoder, v2))


def match_top1(e_src: Tensor, e_tgt: Tensor, pairs: np.ndarray) -> float:
    """Fraction of ``pairs (K, 2)`` whose source embedding's most similar target (``e_src (N, d)``,
    ``e_tgt (M, d)``) is its match."""
    if len(pairs) == 0:
        return float("nan")
    best = (e_src[pairs[:, 0]] @ e_tgt.T).argmax(1).numpy()
    return float((best == pairs[:, 1]).mean())


def class_top1(src_cls: np.ndarray, tgt_cls: np.ndarray, pairs: np.ndarray) -> float:
    """The expected :func:`match_top1` of the one-hot class: a tie among the target's objects of the class,
    broken at random."""
    if len(pairs) == 0:
        return float("nan")
    same = (tgt_cls[None, :] == src_cls[pairs[:, 0], None]).sum(1)
    return float((1.0 / np.maximum(same, 1)).mean())


def chance_top1(num_tgt: int, pairs: np.ndarray) -> float:
    """The expected :func:`match_top1` of random features: one over the target's objects."""
    return float("nan") if len(pairs) == 0 else 1.0 / max(1, num_tgt)
