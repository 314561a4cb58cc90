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
(:func:`error_sigmoid`). Other scalars (coordinates, ``dist``, ``iter``) are min-max
scaled by the model, per pair (``bench.methods.naricp.graph.Scale``): coordinates share
one isotropic scale (per-axis offset, one span) so rigid motions stay rigid up to a scale.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # torch is imported where a tensor is made: TeacherConfig (via HINT_CONFIGS) stays torch-free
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
    import torch

    return torch.sigmoid(torch.log(e.clamp_min(0)) - c)
