"""Training augmentation: one function and one vocabulary for every learned method.

A method's YAML turns each on by the key ``augment_<field>`` of :class:`Augmentation`
(``augment_rotation_deg: 20.0``); all are off by default, and validation (no generator)
is never augmented. The steps, in this order, each drawing from the training step's
generator only when it is on:

1. ``mirror``: with probability 1/2 the whole pair mirrored (``y -> -y``): ``F src``,
   ``F tgt``, ``T_gt -> F T_gt F`` (still a proper rigid transform);
2. ``yaw_deg``: the whole pair turned about ``z`` by up to that angle (``Q src``, ``Q tgt``,
   ``T_gt -> Q T_gt Q^T``): the same relative motion seen in another frame;
3. ``rotation_deg``: the source alone turned about its centroid (the mean of its real
   points) by up to that angle, about a uniformly random axis (``rotation_axis: any``) or
   about ``z`` (``rotation_axis: z``, upright scenes), ``T_gt -> T_gt A^-1``: larger
   relative rotations;
4. ``noise``: Gaussian jitter on both clouds, ``noise`` x the source's median
   nearest-neighbour spacing (:func:`bench.geometry.nn_spacing`);
5. ``drop``: each real point masked out with probability ``drop`` (missed detections); a
   cloud that would keep fewer than 3 points keeps them all.

Conventions: the source turns, never the target (``T_gt`` maps the source into the
target's frame, which stays put); about its own centroid, so that it stays where it was
(every learned method here centres each cloud on its centroid, for which the centre of the
turn makes no difference but rounding); everything in the batch's dtype.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from .. import geometry as G
from ..api import PairBatch

Tensor = torch.Tensor

#: the YAML keys of :class:`Augmentation` are its field names with this prefix
PREFIX = "augment_"
ROTATION_AXES = ("any", "z")


@dataclass(frozen=True)
class Augmentation:
    """What :func:`augment` does to a training batch (see the module docstring)."""

    mirror: bool = False
    yaw_deg: float = 0.0
    rotation_deg: float = 0.0
    rotation_axis: str = "any"
    noise: float = 0.0
    drop: float = 0.0

    def __post_init__(self) -> None:
        if self.rotation_axis not in ROTATION_AXES:
            raise ValueError(f"{PREFIX}rotation_axis must be one of {', '.join(ROTATION_AXES)}, "
                             f"got {self.rotation_axis!r}")
        if not 0.0 <= self.drop < 1.0:
            raise ValueError(f"{PREFIX}drop must be in [0, 1), got {self.drop!r}")

    @property
    def active(self) -> bool:
        return bool(self.mirror or self.yaw_deg > 0 or self.rotation_deg > 0 or self.noise > 0 or self.drop > 0)


def augment(batch: PairBatch, aug: Augmentation, gen: torch.Generator | None) -> PairBatch:
    """``batch`` augmented as ``aug`` says, with random numbers from ``gen`` (the training step's
    generator); ``batch`` itself when ``gen`` is None (validation) or nothing is on."""
    if gen is None or not aug.active:
        return batch
    B, dtype, dev = batch.batch_size, batch.src.dtype, batch.device
    src, tgt, T_gt = batch.src, batch.tgt, batch.T_gt
    if T_gt is None and (aug.mirror or aug.yaw_deg > 0 or aug.rotation_deg > 0):
        raise ValueError("augmentation that moves the clouds needs the training pairs' T_gt")
    sm, tm = batch.masks()
    zero = torch.zeros(B, 3, dtype=dtype, device=dev)
    if aug.mirror or aug.yaw_deg > 0:  # the whole pair: A src, A tgt, A T_gt A^-1
        Q = torch.eye(3, dtype=dtype).repeat(B, 1, 1)
        if aug.mirror:
            Q[:, 1, 1] = torch.where(torch.rand(B, generator=gen) < 0.5, -1.0, 1.0).to(dtype)
        if aug.yaw_deg > 0:
            a = torch.deg2rad((torch.rand(B, generator=gen) * 2 - 1) * aug.yaw_deg).to(dtype)
            Q = G.axis_angle_to_matrix(torch.tensor([0.0, 0.0, 1.0], dtype=dtype).expand(B, 3), a) @ Q
        A = G.make_transform(Q.to(dev), zero)  # det -1 where mirrored: A T A^-1 stays proper
        A_inv = G.make_transform(A[:, :3, :3].transpose(1, 2), zero)
        src, tgt, T_gt = G.apply_transform(A, src), G.apply_transform(A, tgt), A @ T_gt @ A_inv
    if aug.rotation_deg > 0:  # the source alone, about its centroid
        if aug.rotation_axis == "z":
            ang = (torch.rand(B, generator=gen, dtype=torch.float64) * 2 - 1) * math.pi * aug.rotation_deg / 180
            axis = torch.zeros(B, 3, dtype=torch.float64)
            axis[:, 2] = 1.0
            R = G.axis_angle_to_matrix(axis, ang).to(dev, dtype)
        else:
            R = G.random_rotation(B, aug.rotation_deg, generator=gen, dtype=dtype).to(dev)
        mu = torch.where(sm[..., None], src, torch.zeros_like(src)).sum(1) / sm.sum(1).clamp_min(1)[:, None].to(dtype)
        TA = G.make_transform(R, mu - (R @ mu[..., None])[..., 0])
        src, T_gt = G.apply_transform(TA, src), G.compose(T_gt, G.invert(TA))
    if aug.noise > 0:
        spacing = torch.nan_to_num(G.nn_spacing(torch.where(sm[..., None], src, torch.zeros_like(src)), sm), nan=1.0)
        sigma = (aug.noise * spacing)[:, None, None].to(dtype)
        src = src + sigma * torch.randn(src.shape, generator=gen, dtype=dtype).to(dev)
        tgt = tgt + sigma * torch.randn(tgt.shape, generator=gen, dtype=dtype).to(dev)
    if aug.drop > 0:
        def drop(m: Tensor) -> Tensor:
            keep = m & ~(m & (torch.rand(m.shape, generator=gen).to(dev) < aug.drop))
            return torch.where((keep.sum(-1) >= 3)[:, None], keep, m)

        sm, tm = drop(sm), drop(tm)
    return batch.replace(src=src, tgt=tgt, T_gt=T_gt, src_mask=sm, tgt_mask=tm)
