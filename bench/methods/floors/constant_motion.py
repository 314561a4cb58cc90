"""A constant-motion prior: every test pair gets the mean ground-truth transform of the
training split (rotation: the SVD projection of the mean rotation matrix onto SO(3)).
It reads no cloud at all, so it says how much of a learned model's win over ICP the
dataset's motion prior alone explains (a sensor driving forward moves about the same
way between scans)."""
from __future__ import annotations

from typing import Any, Mapping

import torch

from ... import geometry as G
from ...api import FitContext, PairBatch, Registration, Trainable

Tensor = torch.Tensor


def mean_transform(T: Tensor) -> Tensor:
    """``(P, 4, 4)`` -> ``(4, 4)``: mean translation, rotation = SVD projection of the mean rotation."""
    R = T[:, :3, :3].double().mean(0)
    U, _, Vh = torch.linalg.svd(R)
    d = torch.sign(torch.linalg.det(U @ Vh))
    R = U @ torch.diag(torch.stack([torch.ones_like(d), torch.ones_like(d), d])) @ Vh
    out = torch.eye(4, dtype=torch.float64)
    out[:3, :3] = R
    out[:3, 3] = T[:, :3, 3].double().mean(0)
    return out.to(T.dtype)


class ConstantMotion(Trainable):
    name = "constant_motion"
    kind = "floor"
    prepares = "reads no cloud: the training split's mean ground-truth motion for every pair"

    def __init__(self) -> None:
        self.T: Tensor | None = None

    def fit(self, train, val, ctx: FitContext) -> dict[str, float]:
        self.T = mean_transform(train.T_gt)
        return {"translation_m": float(self.T[:3, 3].norm()),
                "rotation_deg": float(G.rotation_angle_deg(self.T[None, :3, :3])[0])}

    def register(self, batch: PairBatch) -> Registration:
        if self.T is None:
            raise RuntimeError(f"{self.name}: register before fit/load_state_dict")
        T = self.T.to(batch.src.dtype).to(batch.device).expand(batch.batch_size, 4, 4).clone()
        return Registration(T_tgt_src=T, steps=torch.zeros(batch.batch_size, dtype=torch.long))

    def num_parameters(self) -> int:
        """The fitted numbers: the 3x4 ``[R | t]`` of the mean motion."""
        return 0 if self.T is None else 12

    def state_dict(self) -> dict[str, Any]:
        if self.T is None:
            raise RuntimeError(f"{self.name}: no prior yet (fit first)")
        return {"T": self.T.clone()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.T = state["T"].clone()
