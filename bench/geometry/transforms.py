"""Rigid transforms ``T (B, 4, 4)``: build, apply, compose, invert, measure and draw them.
"""
from __future__ import annotations

import math

import torch

Tensor = torch.Tensor


def make_transform(R: Tensor, t: Tensor) -> Tensor:
    """``(B, 3, 3)``, ``(B, 3)`` -> ``(B, 4, 4)``."""
    T = torch.zeros(*R.shape[:-2], 4, 4, dtype=R.dtype, device=R.device)
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def identity(B: int, dtype: torch.dtype = torch.float32, device: torch.device | str | None = None) -> Tensor:
    """``(B, 4, 4)`` identities."""
    return torch.eye(4, dtype=dtype, device=device).expand(B, 4, 4).clone()


def apply_transform(T: Tensor, x: Tensor) -> Tensor:
    """Move points: ``T (B, 4, 4)``, ``x (B, N, 3)`` -> ``(B, N, 3)``."""
    return x @ T[..., :3, :3].transpose(-1, -2) + T[..., None, :3, 3]


def compose(A: Tensor, B: Tensor) -> Tensor:
    """``A @ B``: first ``B``, then ``A``. ``(B, 4, 4)`` each."""
    return A @ B


def invert(T: Tensor) -> Tensor:
    """Inverse of rigid transforms ``(B, 4, 4)`` without a general matrix inverse."""
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    Rt = R.transpose(-1, -2)
    return make_transform(Rt, -(Rt @ t[..., None])[..., 0])


def rotation_angle_deg(R: Tensor) -> Tensor:
    """Angle of rotations ``(B, 3, 3)`` in degrees, ``(B,)``.

    ``atan2(|sin|, cos)`` from the skew and trace parts: the same angle as
    ``arccos((tr R - 1) / 2)`` but accurate near 0 deg and 180 deg, where the arccos
    form loses all precision in float32."""
    tr = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    cos = (tr - 1.0) / 2.0
    skew = torch.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    sin = skew.norm(dim=-1) / 2.0
    return torch.rad2deg(torch.atan2(sin, cos))


def axis_angle_to_matrix(axis: Tensor, angle: Tensor) -> Tensor:
    """Rodrigues: unit ``axis (B, 3)``, ``angle (B,)`` in radians -> ``(B, 3, 3)``."""
    axis = axis / axis.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    x, y, z = axis.unbind(-1)
    zero = torch.zeros_like(x)
    K = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(*axis.shape[:-1], 3, 3)
    s = torch.sin(angle)[..., None, None]
    c = torch.cos(angle)[..., None, None]
    eye = torch.eye(3, dtype=axis.dtype, device=axis.device).expand_as(K)
    return eye + s * K + (1 - c) * (K @ K)


def random_rotation(
    B: int,
    max_angle_deg: float | None = None,
    generator: torch.Generator | None = None,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str | None = None,
) -> Tensor:
    """Random rotations ``(B, 3, 3)``.

    ``max_angle_deg=None``: uniform (Haar) on SO(3), from normalised Gaussian
    quaternions. Otherwise a uniformly random axis and an angle uniform in
    ``[0, max_angle_deg]``.
    """
    if max_angle_deg is None:
        q = torch.randn(B, 4, generator=generator, dtype=torch.float64)
        q = q / q.norm(dim=-1, keepdim=True)
        w, x, y, z = q.unbind(-1)
        R = torch.stack(
            [
                1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
            ],
            dim=-1,
        ).reshape(B, 3, 3)
    else:
        axis = torch.randn(B, 3, generator=generator, dtype=torch.float64)
        angle = torch.rand(B, generator=generator, dtype=torch.float64) * math.radians(max_angle_deg)
        R = axis_angle_to_matrix(axis, angle)
    return R.to(dtype=dtype, device=device)


def dot3(a: Tensor, b: Tensor) -> Tensor:
    """Row-wise dot product of 3-vectors: ``(…, 3)``, ``(…, 3)`` -> ``(…)``. Spelled out
    because torch's reduction over a last axis of length 3 is several times slower."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def is_proper_rotation(T: Tensor, tol: float = 1e-3) -> Tensor:
    """``(B,)`` True where ``T (B, 4, 4)`` is finite and its rotation block orthonormal with det +1
    (both to ``tol``)."""
    R = T[:, :3, :3]
    finite = torch.isfinite(T).flatten(1).all(1)
    Rs = torch.nan_to_num(R)
    ortho = (Rs @ Rs.transpose(1, 2) - torch.eye(3, dtype=R.dtype, device=R.device)).abs().flatten(1).amax(1) < tol
    return finite & ortho & ((torch.det(Rs) - 1).abs() < tol)
