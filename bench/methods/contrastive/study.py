"""The contrastive encoder's measurements (issue 27), as plain functions of objects and encoders: no files here
(``bench contrastive``, :mod:`bench.report.contrastive`, reads the data, trains and writes the page).

* :func:`view_rows`: held-out objects, top-1 retrieval of each object's other augmented view, per encoder
  (averaged over a few seeded view draws), with chance beside it;
* :func:`pair_rows`: scan pairs, the objects both scans share (:func:`bench.data.stats.mutual_matches`: mutual
  nearest neighbours of their class under the ground truth, within 1 m); per encoder the fraction of matched
  source objects whose nearest target embedding is their match, against random features and the one-hot class
  (their expected values), and the class with the embedding (the nearest embedding among the target's objects of
  the source's class).
"""
from __future__ import annotations

from typing import Callable, Mapping

import numpy as np
import torch

from ...data.pairset import PairSet
from ...data.stats import mutual_matches
from .encoder import PointEncoder
from .retrieval import chance_top1, class_top1, embed, match_top1, view_top1
from .views import ViewAugmentation

Tensor = torch.Tensor


def _encoder(enc, name: str) -> PointEncoder | None:
    """An encoder, or a set's own (``enc`` a function of the set's name; None: it has none)."""
    return enc if isinstance(enc, torch.nn.Module) else enc(name)


def view_rows(sets: Mapping[str, Tensor], encoders: Mapping[str, PointEncoder | Callable[[str], PointEncoder]],
              aug: ViewAugmentation, seeds: tuple[int, ...] = (0, 1, 2)) -> list[dict]:
    """One row per held-out set (``name -> points (R, P, 3)``): objects, chance and each encoder's top-1 (an
    encoder may be a function of the set's name, a leave-one-out encoder: None where the set has none)."""
    rows = []
    for name, pts in sets.items():
        row = {"set": name, "objects": int(len(pts)), "chance": 1.0 / max(1, len(pts))}
        for label, enc in encoders.items():
            e = _encoder(enc, name)
            row[label] = None if e is None else float(np.mean([view_top1(e, pts, aug, s) for s in seeds]))
        rows.append(row)
    return rows


def _real(ps: PairSet, k: int, side: str) -> tuple[np.ndarray, np.ndarray, Tensor]:
    m = getattr(ps, f"{side}_mask")[k]
    x = getattr(ps, side)[k][m].double().numpy()
    cls = getattr(ps, f"{side}_feat")[k][m].argmax(-1).numpy()
    return x, cls, getattr(ps, f"{side}_points")[k][m]


def class_gated_top1(e_src: Tensor, e_tgt: Tensor, src_cls: np.ndarray, tgt_cls: np.ndarray, pairs: np.ndarray) -> float:
    """:func:`match_top1` among the target's objects of the source's class only."""
    if len(pairs) == 0:
        return float("nan")
    sim = e_src[pairs[:, 0]] @ e_tgt.T
    other = torch.as_tensor(tgt_cls[None, :] != src_cls[pairs[:, 0], None])
    return float((sim.masked_fill(other, -2.0).argmax(1).numpy() == pairs[:, 1]).mean())


def pair_rows(groups: Mapping[str, PairSet], encoders: Mapping[str, PointEncoder | Callable[[str], PointEncoder]],
              gate_m: float = 1.0) -> list[dict]:
    """One row per group of pairs (``name -> PairSet`` with object points, one-hot classes and nodes padded by
    masking): pairs, matched objects, target objects, the random-feature and one-hot top-1 and each encoder's (and
    each with the class, ``<label>+class``), pooled over the group's matched objects."""
    rows = []
    for name, ps in groups.items():
        hits: dict[str, list[float]] = {}
        n_match = n_tgt = 0
        for k in range(len(ps)):
            s, s_cls, s_pts = _real(ps, k, "src")
            t, t_cls, t_pts = _real(ps, k, "tgt")
            pairs = mutual_matches(s, s_cls, t, t_cls, ps.T_gt[k].double().numpy(), gate_m)
            if not len(pairs):
                continue
            n_match += len(pairs)
            n_tgt += len(t) * len(pairs)
            w = len(pairs)
            hits.setdefault("random features", []).append(chance_top1(len(t), pairs) * w)
            hits.setdefault("one-hot class", []).append(class_top1(s_cls, t_cls, pairs) * w)
            for label, enc in encoders.items():
                e = _encoder(enc, name)
                if e is None:
                    continue
                es, et = embed(e, s_pts), embed(e, t_pts)
                hits.setdefault(label, []).append(match_top1(es, et, pairs) * w)
                hits.setdefault(f"{label}+class", []).append(class_gated_top1(es, et, s_cls, t_cls, pairs) * w)
        row = {"set": name, "pairs": len(ps), "matched": n_match, "targets": n_tgt / max(1, n_match)}
        row.update({k: sum(v) / max(1, n_match) for k, v in hits.items()})
        rows.append(row)
    return rows


def pca_2d(e: Tensor) -> np.ndarray:
    """``(R, 2)``: embeddings ``e (R, d)`` on their first two principal axes."""
    x = e.double() - e.double().mean(0)
    _, _, v = torch.linalg.svd(x, full_matrices=False)
    return (x @ v[:2].T).numpy()
