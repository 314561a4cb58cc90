"""The recorded hint trajectory of the paper's Algorithm 2, batched and padded.

This dataclass is the contract between the teachers (``bench.icp``) and the
NAR-*ICP models (``bench.methods.naricp``). Storage is compact: correspondences
are kept as indices, not as dense ``(N, M)`` masks; :meth:`Trajectory.adj`
densifies one step on demand.

Correspondence direction (``direction``):
  * ``"tgt_to_src"`` (the paper's default): every real target point ``j`` is
    matched to its nearest moved source point; ``corr`` is ``(P, H, M)`` with
    values in ``[0, N)``.
  * ``"src_to_tgt"``: every real source point is matched to its nearest target
    point; ``corr`` is ``(P, H, N)`` with values in ``[0, M)``.
  Padded query points hold index 0 and are ignored through the masks.

Hint steps (``H`` of them, ``lengths[p]`` valid for pair ``p``) carry every hint
probe at every step; which algorithmic events become steps depends on the hint
configuration (``P2``, ``P12``, ``P1I``, ``P1I2``; see ``bench.icp.hints``).
"""
from __future__ import annotations

from dataclasses import field, fields, make_dataclass
from typing import Any, Sequence

import torch

from .specs import INDEX_FIELDS, SPECS, STEP_FIELDS  # noqa: F401  (re-exported)

Tensor = torch.Tensor

from .config import DIRECTIONS  # noqa: E402,F401  (re-exported; defined where TeacherConfig checks it, torch-free)

#: the fields that are not probes: (name, type, default or ``...`` for required), after the probes' own
_EXTRA_REQUIRED = (("lengths", Tensor), ("T_final", Tensor), ("iterations", Tensor), ("degenerate", Tensor))
_EXTRA_OPTIONAL = (("direction", str, "tgt_to_src"), ("hints", str, "P12"), ("meta", dict, None),
                   ("T_h", Tensor | None, None), ("degenerate_h", Tensor | None, None))
#: probe fields that a trajectory may lack (the ground-truth outputs of ``GetGT``, without ``T_gt``)
_OPTIONAL_PROBE_FIELDS = ("src_final_gt", "corr_final_gt")


class _TrajectoryOps:
    """Probes of ``P`` pairs; the fields are generated from :data:`bench.icp.specs.SPECS`.

    Inputs:
        src ``(P, N, 3)``, tgt ``(P, M, 3)``, src_mask ``(P, N)``, tgt_mask ``(P, M)``.
    Hints (time-major after the pair axis, padded to ``H`` steps):
        src_h ``(P, H, N, 3)``  moved source at each step.
        corr ``(P, H, K)`` long  correspondence indices (see ``direction``).
        dist ``(P, H, K)``  Euclidean distance of each correspondence.
        error ``(P, H)``  raw (unnormalised) error of the algorithm.
        iter ``(P, H)`` long  iteration counter.
        phase ``(P, H)`` long  0 = correspondence finding, 1 = transform + error.
        stop ``(P, H)`` long  1 only at the last valid step.
        lengths ``(P,)`` long  number of valid hint steps.
    Outputs:
        src_final ``(P, N, 3)``, tgt_final ``(P, M, 3)``, corr_final ``(P, K)``,
        T_final ``(P, 4, 4)`` the teacher's final ``T_tgt_src``.
        src_final_gt, corr_final_gt: the ground-truth outputs of ``GetGT`` (or None).
        iterations ``(P,)`` ICP iterations the teacher ran.
        degenerate ``(P,)`` bool: some step's transform was degenerate (flagged, guarded).
    Added by the teachers (optional, None when absent):
        T_h ``(P, H, 4, 4)`` accumulated ``T_tgt_src`` of each step: ``src_h[:, t] = T_h[:, t](src)``.
        degenerate_h ``(P, H)`` bool: the step belongs to an iteration whose transform was degenerate.
    Step layout (step 0 = initial state, what each phase's step holds, P1I's sub-steps,
    padding): see ``bench.icp.hints``.
    """

    def __len__(self) -> int:
        return int(self.src.shape[0])

    @property
    def num_steps(self) -> int:
        return int(self.src_h.shape[1])

    def adj_from_corr(self, corr: Tensor) -> Tensor:
        """Dense ``(…, N, M)`` bool adjacency from indices ``corr (…, K)`` over the
        leading pair axis of this trajectory (masks applied)."""
        P, N, M = self.src.shape[0], self.src.shape[1], self.tgt.shape[1]
        lead = corr.shape[:-1]
        if self.direction == "tgt_to_src":
            out = torch.zeros(*lead, M, N, dtype=torch.bool, device=corr.device)
            out.scatter_(-1, corr[..., None], True)
            valid = self.tgt_mask.reshape(P, *([1] * (len(lead) - 1)), M, 1)
            out = (out & valid).transpose(-1, -2)
        else:
            out = torch.zeros(*lead, N, M, dtype=torch.bool, device=corr.device)
            out.scatter_(-1, corr[..., None], True)
            valid = self.src_mask.reshape(P, *([1] * (len(lead) - 1)), N, 1)
            out = out & valid
        return out

    def adj(self, step: int) -> Tensor:
        """Dense ``(P, N, M)`` bool correspondences of hint step ``step``."""
        return self.adj_from_corr(self.corr[:, step])

    def subset(self, index: slice | Tensor | list[int]) -> "Trajectory":
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = v[index] if isinstance(v, Tensor) else v
        return Trajectory(**out)

    def to_dict(self) -> dict[str, Any]:
        """Tensors, strings and plain containers only (``torch.load(weights_only=True)``)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Trajectory":
        return cls(**d)


def _trajectory_fields() -> list[tuple]:
    probe_fields = [f for p in SPECS for f in p.fields]
    required = [(f, Tensor) for f in probe_fields if f not in _OPTIONAL_PROBE_FIELDS]
    optional = [(f, Tensor | None, field(default=None)) for f in probe_fields if f in _OPTIONAL_PROBE_FIELDS]
    extra = [(n, t, field(default_factory=dict) if n == "meta" else field(default=d)) for n, t, d in _EXTRA_OPTIONAL]
    return required + list(_EXTRA_REQUIRED) + optional + extra


Trajectory = make_dataclass("Trajectory", _trajectory_fields(), bases=(_TrajectoryOps,), frozen=True)
Trajectory.__module__, Trajectory.__doc__ = __name__, _TrajectoryOps.__doc__


def pad_steps(traj: Trajectory, H: int) -> Trajectory:
    """``traj`` with its step axis padded to ``H`` by repeating each pair's last valid step
    (``stop = 0`` on the padding). Column ``H_old - 1`` already holds every pair's last
    valid step, since shorter pairs are padded that way too."""
    H0 = traj.num_steps
    if H == H0:
        return traj
    if H < H0:
        raise ValueError(f"cannot pad {H0} steps down to {H}")
    out = {}
    for f in fields(traj):
        v = getattr(traj, f.name)
        if f.name in STEP_FIELDS and v is not None:
            rep = v[:, H0 - 1 : H0].expand(v.shape[0], H - H0, *v.shape[2:])
            if f.name == "stop":
                rep = torch.zeros_like(rep)
            v = torch.cat([v, rep], 1)
        out[f.name] = v
    return Trajectory(**out)


def trim_steps(traj: Trajectory) -> Trajectory:
    """Drop trailing steps that no pair uses (``H = max(lengths)``)."""
    H = int(traj.lengths.max()) if len(traj) else 0
    out = {f.name: getattr(traj, f.name) for f in fields(traj)}
    for name in STEP_FIELDS:
        if out[name] is not None:
            out[name] = out[name][:, :H]
    return Trajectory(**out)


def concat(parts: Sequence[Trajectory]) -> Trajectory:
    """Concatenate along the pair axis, padding the step axis to the longest part.
    All parts must share direction, hints and point counts."""
    if not parts:
        raise ValueError("concat needs at least one trajectory")
    H = max(p.num_steps for p in parts)
    parts = [pad_steps(p, H) for p in parts]
    first = parts[0]
    out: dict[str, Any] = {}
    for f in fields(first):
        vals = [getattr(p, f.name) for p in parts]
        if isinstance(vals[0], Tensor):
            out[f.name] = torch.cat(vals, 0)
        elif vals[0] is None:
            out[f.name] = None
        else:
            out[f.name] = vals[0]
    return Trajectory(**out)
