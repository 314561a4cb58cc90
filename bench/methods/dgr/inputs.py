"""How DGR's stand-in prepares a pair: sanitise, de-duplicate, normalise (no voxels).

* Padding (mask False) and non-finite coordinates are zeroed before anything else, so
  they cannot reach a k-NN, a pooling or a Procrustes weight; a pair with a non-finite
  real point or fewer than 3 distinct real points on a side is flagged ``bad``.
* Exact duplicate points (``fixed_nodes.mode: repeat`` pads by repeating real points)
  count once: only the first copy is ``valid`` for neighbourhoods and matching, so the
  random repetition pattern, which differs between source and target, changes nothing.
* Each cloud is centred on its own centroid; one scale per pair (the mean RMS radius of
  the two clouds) keeps the pair rigid. The transform is solved in these units and
  returned in metres (:func:`to_metric`).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from ... import geometry as G
from ...api import PairBatch

Tensor = torch.Tensor


@dataclass(frozen=True)
class Prepared:
    """A normalised batch. ``xs (B, N, 3)``, ``xt (B, M, 3)`` normalised points (0 off
    ``valid``); ``vs (B, N)``, ``vt (B, M)`` valid = real, finite, first copy;
    ``fs``/``ft`` node features ``(B, N, F)`` or None; ``cs (B, 3)``, ``ct (B, 3)`` the
    centroids and ``scale (B,)`` in metres; ``bad (B,)`` pairs that cannot be registered."""

    xs: Tensor
    xt: Tensor
    vs: Tensor
    vt: Tensor
    fs: Tensor | None
    ft: Tensor | None
    cs: Tensor
    ct: Tensor
    scale: Tensor
    bad: Tensor


def first_copies(x: Tensor, mask: Tensor) -> Tensor:
    """``(B, N)`` bool: real points of ``x (B, N, 3)`` with no identical real point before them."""
    same = (x[:, :, None, :] == x[:, None, :, :]).all(-1) & mask[:, :, None] & mask[:, None, :]
    earlier = torch.ones(x.shape[1], x.shape[1], dtype=torch.bool, device=x.device).tril(-1)
    return mask & ~(same & earlier).any(-1)


def _centre_scale(x: Tensor, valid: Tensor) -> tuple[Tensor, Tensor]:
    w = valid.to(x.dtype)[..., None]
    n = w.sum(1).clamp_min(1.0)
    c = (x * w).sum(1) / n
    r2 = ((x - c[:, None]).square().sum(-1, keepdim=True) * w).sum(1) / n
    return c, r2[:, 0].sqrt()


def _clean(x: Tensor, mask: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    finite = torch.isfinite(x).all(-1)
    real_bad = (mask & ~finite).any(-1)
    keep = mask & finite
    return torch.where(keep[..., None], x, torch.zeros_like(x)), keep, real_bad


def prepare(batch: PairBatch, dtype: torch.dtype = torch.float32) -> Prepared:
    """Normalise every pair of ``batch`` (see the module docstring)."""
    sm, tm = batch.masks()
    src, sm, bad_s = _clean(batch.src.double(), sm)
    tgt, tm, bad_t = _clean(batch.tgt.double(), tm)
    vs, vt = first_copies(src, sm), first_copies(tgt, tm)
    cs, rs = _centre_scale(src, vs)
    ct, rt = _centre_scale(tgt, vt)
    scale = 0.5 * (rs + rt)
    bad = bad_s | bad_t | (vs.sum(-1) < 3) | (vt.sum(-1) < 3) | ~(scale > 1e-9) | ~torch.isfinite(scale)
    scale = torch.where(bad, torch.ones_like(scale), scale)
    xs = torch.where(vs[..., None], (src - cs[:, None]) / scale[:, None, None], torch.zeros_like(src))
    xt = torch.where(vt[..., None], (tgt - ct[:, None]) / scale[:, None, None], torch.zeros_like(tgt))

    def feats(f, m):
        if f is None:
            return None
        f = torch.nan_to_num(f.to(dtype), nan=0.0, posinf=0.0, neginf=0.0)
        return torch.where(m[..., None], f, torch.zeros_like(f))

    return Prepared(xs=xs.to(dtype), xt=xt.to(dtype), vs=vs & ~bad[:, None], vt=vt & ~bad[:, None],
                    fs=feats(batch.src_feat, sm), ft=feats(batch.tgt_feat, tm), cs=cs, ct=ct, scale=scale, bad=bad)


def normalised_gt(T_gt: Tensor, p: Prepared) -> Tensor:
    """The ground truth in normalised units: ``(B, 4, 4)`` mapping ``xs`` onto ``xt``."""
    T = T_gt.double()
    R, t = T[:, :3, :3], T[:, :3, 3]
    t_n = ((R @ p.cs[..., None])[..., 0] + t - p.ct) / p.scale[:, None]
    return G.make_transform(R, t_n)


def to_metric(T_n: Tensor, p: Prepared) -> Tensor:
    """A transform between normalised clouds ``(B, 4, 4)`` -> the one between the clouds in metres (float64)."""
    T_n = T_n.double()
    R, t_n = T_n[:, :3, :3], T_n[:, :3, 3]
    t = p.ct + p.scale[:, None] * t_n - (R @ p.cs[..., None])[..., 0]
    return G.make_transform(R, t)
