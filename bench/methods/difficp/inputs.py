"""DiffICP's input channels: masks, per-cloud normalisation and k-NN shape descriptors.

No parameters here. Everything respects two masks per cloud:

* ``mask`` (the dataset's): True for a real point;
* ``valid`` = real *and* the first copy of its coordinates. ``fixed_nodes.mode: repeat``
  pads a cloud with exact repetitions of its real points; a repetition says nothing
  new, so it is left out of every statistic, k-NN search, softmax and Procrustes weight
  (the model's answer then does not depend on which points the padding repeated).

Channels (``inputs``: groups joined by ``+``, e.g. ``"xyz+dist+knn"``), all over the pair scale:

* ``xyz`` (3): the cloud centred on its own centroid;
* ``dist`` (1): the distance to the cloud's own centroid (rotation invariant);
* ``knn`` (k): the sorted distances to the ``k`` nearest other points (rotation and
  translation invariant; continuous under the swap of two neighbours);
* ``mean`` (3): the mean offset to those neighbours (translation invariant);
* ``cov`` (6): the upper triangle of the covariance of those offsets (translation invariant);
* ``rel`` (3k): the offsets themselves in order of distance (translation invariant, but
  discontinuous where two neighbours swap order).

The neighbours come from :func:`bench.geometry.knn` over the valid points only.
"""
from __future__ import annotations

import torch

from bench import geometry as G

Tensor = torch.Tensor

GROUPS = ("xyz", "dist", "knn", "mean", "cov", "rel")


def parse(inputs: str) -> tuple[str, ...]:
    """The channel groups of ``inputs`` (``"xyz+dist+knn"``), validated."""
    groups = tuple(g.strip() for g in str(inputs).split("+") if g.strip())
    bad = [g for g in groups if g not in GROUPS]
    if bad or not groups or len(set(groups)) != len(groups):
        raise ValueError(f"inputs={inputs!r}: join distinct groups of {', '.join(GROUPS)} with '+'")
    return groups


def channels(inputs: str, k: int) -> int:
    """Number of geometric input channels of ``inputs`` with ``k`` neighbours."""
    width = {"xyz": 3, "dist": 1, "knn": k, "mean": 3, "cov": 6, "rel": 3 * k}
    return sum(width[g] for g in parse(inputs))


def sanitize(x: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
    """Zero every padded coordinate (padding may hold NaN/garbage) and flag the pairs
    whose *real* points are not finite. ``x (B, N, 3)``, ``mask (B, N)`` ->
    clean ``(B, N, 3)`` (bad pairs zeroed entirely) and ``bad (B,)`` bool."""
    finite = torch.isfinite(x).all(-1)
    bad = (mask & ~finite).any(-1)
    keep = mask & ~bad[:, None]
    return torch.where(keep[..., None], x, torch.zeros_like(x)), bad


def first_copies(x: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
    """Representatives of repeated points. ``x (B, N, 3)``, ``mask (B, N)`` ->
    ``valid (B, N)`` (real and the first point with these coordinates) and
    ``rep (B, N)`` long: the index of each point's first real copy (itself for
    padded points)."""
    B, N = mask.shape
    same = (x[:, :, None, :] == x[:, None, :, :]).all(-1) & mask[:, :, None] & mask[:, None, :]  # (B, N, N)
    rep = same.to(torch.uint8).argmax(1)  # first i with x_i == x_j
    own = torch.arange(N, device=x.device).expand(B, N)
    rep = torch.where(mask, rep, own)
    return mask & (rep == own), rep


def centre_scale(x: Tensor, valid: Tensor) -> tuple[Tensor, Tensor]:
    """Centroid ``(B, 3)`` and RMS radius ``(B,)`` of the valid points of ``x (B, N, 3)``."""
    w = valid.to(x.dtype)
    n = w.sum(1).clamp_min(1.0)
    c = (x * w[..., None]).sum(1) / n[:, None]
    r2 = ((x - c[:, None]).square().sum(-1) * w).sum(1) / n
    return c, r2.clamp_min(0).sqrt()


def pair_scale(s_src: Tensor, s_tgt: Tensor) -> Tensor:
    """One length scale per pair ``(B,)``: the mean RMS radius of the two clouds, so
    that distances stay comparable between source and target."""
    return (0.5 * (s_src + s_tgt)).clamp_min(1e-6)


def descriptors(x: Tensor, valid: Tensor, centre: Tensor, scale: Tensor, inputs: str, k: int) -> Tensor:
    """The input channels of one cloud. ``x (B, N, 3)`` metres, ``valid (B, N)``,
    ``centre (B, 3)``, ``scale (B,)`` -> ``(B, N, channels(inputs, k))``, zero at
    invalid points. The k-NN search (``bench.geometry.knn``) sees valid points only;
    the first neighbour (the point itself, or its first copy) is dropped."""
    groups = parse(inputs)
    xn = (x - centre[:, None]) / scale[:, None, None]
    parts = {"xyz": xn, "dist": xn.square().sum(-1, keepdim=True).clamp_min(0).sqrt()}
    if {"knn", "mean", "cov", "rel"} & set(groups):
        d2, idx = G.knn(xn.detach(), k + 1, ref_mask=valid)
        d2 = torch.where(torch.isfinite(d2), d2, torch.zeros_like(d2))
        parts["knn"] = d2[..., 1:].clamp_min(0).sqrt()
        rel = G.gather_points(xn, idx[..., 1:]) - xn[:, :, None, :]  # (B, N, k, 3)
        parts["rel"] = rel.flatten(-2)
        parts["mean"] = rel.mean(-2)
        dev = rel - parts["mean"][..., None, :]
        cov = dev.transpose(-1, -2) @ dev / k  # (B, N, 3, 3)
        iu = torch.triu_indices(3, 3, device=x.device)
        parts["cov"] = cov[..., iu[0], iu[1]]
    out = torch.cat([parts[g] for g in groups], -1)
    return torch.where(valid[..., None], out, torch.zeros_like(out))

