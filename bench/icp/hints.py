"""Hint configurations and probe normalisation (pure; no I/O).

Step layout of a :class:`~bench.icp.trajectory.Trajectory` (what ``run_icp`` records)
------------------------------------------------------------------------------------
Step 0 is always the **initial state** (CLRS convention: hints start from the
inputs): ``src_h = src``, ``corr``/``dist`` = the nearest-neighbour correspondences
of the unmoved source (what the first phase 1 will find), ``error = inf`` (Algorithm
2 line 2; ``error_sigmoid(inf) == 1``), ``iter = 0``, ``phase = 1`` (the state a
phase 2 leaves behind, so phases alternate in ``P12``), ``stop = 0``.

Then, for every ICP iteration ``k = 0 .. iterations-1`` (Algorithm 2 lines 4-16), the
configuration decides which events become steps:

* ``P2``   : one step per iteration, the phase-2 output.
* ``P12``  : two steps per iteration, phase 1 then phase 2 (the paper's default).
* ``P1I``  : ``p1i_chunks`` phase-1 steps per iteration and no phase-2 step.
* ``P1I2`` : the ``p1i_chunks`` phase-1 steps, then the phase-2 step.

A **phase-1 step** (``phase = 0``) of iteration ``k``: ``src_h`` unchanged (the source
moved by iterations ``< k``), ``corr`` the new correspondences ``adj_h``, ``dist`` their
Euclidean lengths (line 6), ``error`` still the previous iteration's (``inf`` at
``k = 0``), ``iter = k``.

A **phase-2 step** (``phase = 1``): ``src_h`` moved by this iteration's transform,
``corr`` unchanged, ``dist`` recomputed after the move (line 10), ``error`` the new
error (line 9), ``iter = k + 1``. Departure from a literal reading of Algorithm 2,
chosen so that every phase-2 step means the same thing: at the **stop** step the
paper leaves ``src_h`` and ``iter`` as they were and only writes ``src_final =
T(src_h)``; we record the moved source (so ``src_h`` of the last step equals
``src_final``) and count the iteration. ``stop = 1`` only on the last valid step.

**P1I's intermediate steps** (the paper: "the correspondence-finding iterations",
each target point "iteratively compared to the points in src_h"): the reference
cloud's real points are split, in index order, into ``p1i_chunks`` equal runs; chunk
step ``c`` holds, for every query point, the nearest reference point among the runs
``0..c`` (a running arg-min), with its distance. The last chunk step is the complete
phase-1 result. Run 0 always holds the first real point, so every step's ``corr``
is a valid match.

Padding after ``lengths[p]`` repeats the pair's last valid step (``stop = 0`` there).

Normalisation
-------------
``error``: the paper's sigmoid ``f(e) = 1 / (1 + exp(-log(e) + c))``, ``c = 5``
(:func:`error_sigmoid`, inverse :func:`error_sigmoid_inverse`). Other scalars
(coordinates, ``dist``, ``iter``) are min-max scaled by :class:`HintScaler`, fit on a
training trajectory and kept (``state_dict``) so predictions map back. Coordinates
share one isotropic scale (per-axis offset, one span) so rigid motions stay rigid up
to a scale.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import torch

Tensor = torch.Tensor

HINT_CONFIGS = ("P2", "P12", "P1I", "P1I2")
ERROR_C = 5.0


def steps_per_iteration(hints: str, p1i_chunks: int) -> int:
    """Hint steps one ICP iteration adds under configuration ``hints``."""
    return {"P2": 1, "P12": 2, "P1I": p1i_chunks, "P1I2": p1i_chunks + 1}[hints]


def error_sigmoid(e: Tensor, c: float = ERROR_C) -> Tensor:
    """``f(e) = 1 / (1 + exp(-log(e) + c)) = e / (e + exp(c))``, elementwise; ``f(0) = 0``,
    ``f(inf) = 1``. Computed as ``sigmoid(log e - c)``, exact at both ends."""
    return torch.sigmoid(torch.log(e.clamp_min(0)) - c)


def error_sigmoid_inverse(f: Tensor, c: float = ERROR_C) -> Tensor:
    """Inverse of :func:`error_sigmoid`: ``e = exp(c) * f / (1 - f)`` (``f`` clamped to [0, 1])."""
    f = f.clamp(0.0, 1.0)
    return math.exp(c) * f / (1.0 - f)


@dataclass(frozen=True)
class MinMax:
    """``x' = (x - lo) / span`` with ``lo (…)`` and ``span (…)`` broadcastable to ``x``."""

    lo: Tensor
    span: Tensor

    def transform(self, x: Tensor) -> Tensor:
        return (x - self.lo.to(x)) / self.span.to(x)

    def inverse(self, y: Tensor) -> Tensor:
        return y * self.span.to(y) + self.lo.to(y)

    @classmethod
    def fit(cls, values: Tensor, dim: int | None = None, eps: float = 1e-12) -> "MinMax":
        """Fit on ``values``; ``dim=None`` -> scalar range; ``dim=-1`` -> one range per last axis."""
        v = values.double()
        if dim is None:
            lo, hi = v.min(), v.max()
        else:
            flat = v.reshape(-1, v.shape[-1])
            lo, hi = flat.min(0).values, flat.max(0).values
        return cls(lo=lo, span=(hi - lo).clamp_min(eps))


@dataclass(frozen=True)
class HintScaler:
    """Min-max scalers for the scalar probes other than ``error``.

    ``coords``: per-axis offset ``lo (3,)``, one isotropic span (shared by src, tgt, src_h);
    ``dist``: scalar range of valid correspondence distances; ``iter``: ``[0, max iter]``."""

    coords: MinMax
    dist: MinMax
    iter: MinMax

    @classmethod
    def fit(cls, traj: Any) -> "HintScaler":
        """Fit on a (training) :class:`Trajectory`: real points and valid steps only."""
        pts = torch.cat([traj.src[traj.src_mask], traj.tgt[traj.tgt_mask]]).double()
        lo = pts.min(0).values
        span = (pts.max(0).values - lo).max().clamp_min(1e-12)
        P, H = traj.error.shape
        valid_t = torch.arange(H, device=traj.lengths.device)[None] < traj.lengths[:, None]  # (P, H)
        qmask = traj.tgt_mask if traj.direction == "tgt_to_src" else traj.src_mask
        vd = traj.dist[valid_t[..., None] & qmask[:, None, :]]
        dist = MinMax(lo=torch.zeros((), dtype=torch.float64), span=vd.double().max().clamp_min(1e-12)) \
            if vd.numel() else MinMax(torch.zeros((), dtype=torch.float64), torch.ones((), dtype=torch.float64))
        it_max = traj.iter[valid_t].max().double().clamp_min(1.0) if valid_t.any() else torch.ones((), dtype=torch.float64)
        return cls(coords=MinMax(lo=lo, span=span), dist=dist,
                   iter=MinMax(lo=torch.zeros((), dtype=torch.float64), span=it_max))

    def state_dict(self) -> dict[str, Tensor]:
        return {f"{name}.{part}": getattr(getattr(self, name), part).clone()
                for name in ("coords", "dist", "iter") for part in ("lo", "span")}

    @classmethod
    def from_state_dict(cls, state: Mapping[str, Tensor]) -> "HintScaler":
        return cls(**{name: MinMax(lo=state[f"{name}.lo"], span=state[f"{name}.span"])
                      for name in ("coords", "dist", "iter")})


def node_positions(N: int, M: int, dtype: torch.dtype = torch.float32,
                   device: torch.device | str | None = None) -> tuple[Tensor, Tensor]:
    """The input probe "node positions" (CLRS: ``pos = index / n``) of the bipartite graph
    of ``N`` source then ``M`` target nodes: ``(N,)`` and ``(M,)`` in ``[0, 1)``. Beware: with
    synthetic pairs whose target order equals the source order, positions leak the answer."""
    n = N + M
    pos = torch.arange(n, dtype=dtype, device=device) / n
    return pos[:N], pos[N:]
