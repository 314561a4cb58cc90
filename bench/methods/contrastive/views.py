"""SimCLR's two views of an object's points: each a random copy of ``points (B, P, 3)`` (relative to the
object's centroid, z up), in this order:

1. point dropout: each point dropped with probability ``drop`` and replaced by a copy of one of the object's
   kept points (the count stays ``P``; an object that would keep none keeps all);
2. scaling: one isotropic factor per object, uniform in ``[scale_lo, scale_hi]``;
3. a small tilt: a turn by up to ``tilt_deg`` about a random horizontal axis;
4. a turn about the vertical axis, uniform in ``[0, 360)`` deg (``yaw``);
5. jitter: Gaussian, ``jitter_m`` per axis, clipped at 3 sigma.

Turns and scaling are about the object's frame's origin (its centroid), so they keep a centred object centred.
Every step draws from the caller's generator only, so a view is a function of the generator's state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from ... import geometry as G

Tensor = torch.Tensor


@dataclass(frozen=True)
class ViewAugmentation:
    yaw: bool = True
    tilt_deg: float = 5.0
    jitter_m: float = 0.01
    drop: float = 0.2
    scale_lo: float = 0.9
    scale_hi: float = 1.1

    def __post_init__(self) -> None:
        if not 0.0 <= self.drop < 1.0:
            raise ValueError(f"contrastive_drop must be in [0, 1), got {self.drop!r}")
        if not 0.0 < self.scale_lo <= self.scale_hi:
            raise ValueError(f"contrastive scale range must be 0 < lo <= hi, got [{self.scale_lo}, {self.scale_hi}]")


def turn(x: Tensor, axis: Tensor, angle: Tensor) -> Tensor:
    """``x (B, P, 3)`` turned about the origin by ``angle (B,)`` radians about ``axis (B, 3)``."""
    R = G.axis_angle_to_matrix(axis.double(), angle.double()).to(x.dtype)
    return x @ R.transpose(1, 2)


def yaw(x: Tensor, gen: torch.Generator) -> Tensor:
    B = x.shape[0]
    axis = torch.zeros(B, 3, dtype=torch.float64)
    axis[:, 2] = 1.0
    return turn(x, axis, torch.rand(B, generator=gen, dtype=torch.float64) * 2 * math.pi)


def tilt(x: Tensor, max_deg: float, gen: torch.Generator) -> Tensor:
    B = x.shape[0]
    a = torch.rand(B, generator=gen, dtype=torch.float64) * 2 * math.pi
    axis = torch.stack([torch.cos(a), torch.sin(a), torch.zeros_like(a)], 1)
    return turn(x, axis, torch.rand(B, generator=gen, dtype=torch.float64) * math.radians(max_deg))


def drop_points(x: Tensor, p: float, gen: torch.Generator) -> Tensor:
    """Each point dropped with probability ``p``, its slot filled by a random kept point of its object."""
    B, P, _ = x.shape
    keep = torch.rand(B, P, generator=gen) >= p
    keep[~keep.any(1)] = True
    # each slot's stand-in: a random kept point (the k-th kept one, k uniform over the kept)
    rank = torch.rand(B, P, generator=gen)
    order = torch.where(keep, rank, rank + 2.0).argsort(1)  # kept points first, in random order
    k = (torch.rand(B, P, generator=gen) * keep.sum(1, keepdim=True)).long()
    stand_in = torch.gather(order, 1, k)
    idx = torch.where(keep, torch.arange(P).expand(B, P), stand_in)
    return torch.gather(x, 1, idx.to(x.device)[..., None].expand(B, P, 3))


def view(x: Tensor, aug: ViewAugmentation, gen: torch.Generator) -> Tensor:
    """One random view of the objects ``x (B, P, 3)`` (see the module docstring) ``(B, P, 3)``."""
    B = x.shape[0]
    if aug.drop > 0:
        x = drop_points(x, aug.drop, gen)
    s = aug.scale_lo + (aug.scale_hi - aug.scale_lo) * torch.rand(B, generator=gen)
    x = x * s.to(x)[:, None, None]
    if aug.tilt_deg > 0:
        x = tilt(x, aug.tilt_deg, gen)
    if aug.yaw:
        x = yaw(x, gen)
    if aug.jitter_m > 0:
        x = x + (aug.jitter_m * torch.randn(x.shape, generator=gen).clamp(-3, 3)).to(x)
    return x


def two_views(x: Tensor, aug: ViewAugmentation, gen: torch.Generator) -> tuple[Tensor, Tensor]:
    return view(x, aug, gen), view(x, aug, gen)
