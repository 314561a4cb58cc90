"""The dynamic bipartite graph of one hint step, in the model's (scaled) units.

Scaling: every coordinate of a pair is min-max scaled with one isotropic factor
(``x_s = (x - lo) / span``; ``lo (B, 3)`` the per-axis minimum over both clouds'
real points, ``span (B,)`` the largest per-axis range), so rigid motions stay
rigid and the transform can be recovered after unscaling. Distances are divided by
``span``. The error probe uses the paper's sigmoid ``f_e(e) = 1 / (1 + exp(-log e + c))``,
``c = 5``; the iteration counter is divided by the teacher's ``max_iterations``.
"""
from __future__ import annotations

from dataclasses import dataclass, make_dataclass

import torch

from ...api import PairBatch
from ...geometry import correspondences
from ...icp.hints import ERROR_C, error_sigmoid as _f_e
from ...icp.specs import HINTS

Tensor = torch.Tensor


def error_sigmoid(error: Tensor, c: float = ERROR_C) -> Tensor:
    """The paper's error normalisation; ``inf -> 1``, ``0 -> 0``."""
    return _f_e(error, c)


@dataclass(frozen=True)
class Scale:
    lo: Tensor  # (B, 3)
    span: Tensor  # (B,)

    def fwd(self, x: Tensor) -> Tensor:
        """``(B, N, 3)`` metres -> scaled."""
        return (x - self.lo[:, None]) / self.span[:, None, None]

    def inv(self, x: Tensor) -> Tensor:
        return x * self.span[:, None, None] + self.lo[:, None]

    @staticmethod
    def of(batch: PairBatch) -> "Scale":
        sm, tm = batch.masks()
        big = torch.finfo(batch.src.dtype).max
        pts = torch.cat([batch.src, batch.tgt], 1)
        m = torch.cat([sm, tm], 1)[..., None]
        lo = torch.where(m, pts, torch.full_like(pts, big)).amin(1)
        hi = torch.where(m, pts, torch.full_like(pts, -big)).amax(1)
        span = (hi - lo).amax(-1).clamp_min(1e-6)
        return Scale(lo, span)


@dataclass
class _Ctx:
    scale: Scale
    src_s: Tensor
    tgt_s: Tensor
    static: Tensor
    static_edges: Tensor | None
    src_mask: Tensor
    tgt_mask: Tensor
    emask: Tensor
    pdist_scale: Tensor  # (B,): multiplies pdist in scaled units


class _StateOps:
    """All hint probes of one step, scaled; the fields are the table's hint probes
    (:data:`bench.icp.specs.HINTS`): ``src_h (B, N, 3)``, ``corr (B, N, M)`` in [0, 1] (each query's
    distribution over its candidates), ``dist (B, N, M)`` (correspondence distances, 0 elsewhere),
    ``error (B,)`` (sigmoid space), ``iter (B,)`` (scaled), ``phase (B, 2)``, ``stop (B, 2)``
    (probabilities)."""

    def detach(self) -> "HintState":
        return HintState(*(getattr(self, f).detach() for f in self.__dataclass_fields__))

    def where(self, take_other: Tensor, other: "HintState") -> "HintState":
        """Per pair (``take_other (B,)`` bool): ``other``'s probes where True."""
        out = {}
        for f in self.__dataclass_fields__:
            a, b = getattr(self, f), getattr(other, f)
            sel = take_other.reshape(-1, *([1] * (a.dim() - 1)))
            out[f] = torch.where(sel, b, a)
        return HintState(**out)


HintState = make_dataclass("HintState", [(p.name, Tensor) for p in HINTS], bases=(_StateOps,), frozen=True)
HintState.__module__, HintState.__doc__ = __name__, _StateOps.__doc__


def _normalised(raw: dict[str, Tensor], adj: Tensor, scale: Scale, max_iterations: int, direction: str,
                like: Tensor) -> HintState:
    """The hint state from one step's raw probe values (a trajectory's fields at that step: indices,
    per-query distances, raw error, ...), each normalised as its spec says; ``adj (B, N, M)`` the step's
    correspondences, dense."""
    out = {}
    for p in HINTS:
        v = raw[p.name]
        if p.type == "pointer":
            out[p.name] = adj.to(like.dtype)
            continue
        if p.type == "categorical":
            out[p.name] = _onehot(v.clamp(0, int(p.width) - 1), like, int(p.width))
            continue
        if p.location == "edge":
            v = _dense_dist(adj, v, direction)
        if p.norm == "coords":
            v = scale.fwd(v)
        elif p.norm == "span":
            v = v / scale.span[:, None, None]
        elif p.norm == "error_sigmoid":
            v = error_sigmoid(v.to(like.dtype))
        elif p.norm == "none":
            v = v.to(like.dtype)
        elif p.norm == "iterations":
            v = v.to(like.dtype) / max(1, max_iterations)
        else:
            raise ValueError(f"hint probe {p.name!r}: no normalisation {p.norm!r} in the model")
        out[p.name] = v
    return HintState(**out)


def initial_state(batch: PairBatch, scale: Scale, direction: str = "tgt_to_src") -> HintState:
    """Step 0, computed from the inputs only (identically in training and inference) as the teachers
    record it (``bench.icp.hints``): the source where it is, its nearest-neighbour correspondences,
    error ``inf`` (``f_e = 1``), iteration 0, phase 1 (the state a phase 2 leaves), stop False."""
    sm, tm = batch.masks()
    idx, dist, adj = correspondences(batch.src, batch.tgt, sm, tm, direction)
    B = batch.batch_size
    long = torch.zeros(B, dtype=torch.long, device=batch.src.device)
    raw = {"src_h": batch.src, "corr": idx, "dist": dist, "error": torch.full_like(batch.src[:, 0, 0], float("inf")),
           "iter": long, "phase": long + 1, "stop": long}
    return _normalised(raw, adj, scale, 1, direction, batch.src)


def _onehot(idx: Tensor, like: Tensor, width: int = 2) -> Tensor:
    return torch.nn.functional.one_hot(idx.long(), width).to(like.dtype).to(like.device)


def _dense_dist(adj: Tensor, dist_q: Tensor, direction: str) -> Tensor:
    """Per-query distances ``(B, K)`` spread onto the dense ``(B, N, M)`` adjacency."""
    if direction == "tgt_to_src":
        return adj.to(dist_q.dtype) * dist_q[:, None, :]
    return adj.to(dist_q.dtype) * dist_q[:, :, None]


def teacher_state(traj, step: int, scale: Scale, max_iterations: int) -> HintState:
    """Hint step ``step`` of a :class:`bench.icp.Trajectory` (already restricted to the
    batch's pairs), scaled like the model's inputs."""
    raw = {p.name: getattr(traj, p.fields[0])[:, step] for p in HINTS}
    return _normalised(raw, traj.adj(step), scale, max_iterations, traj.direction, traj.src)


def pairwise_dist(src_h: Tensor, tgt: Tensor) -> Tensor:
    """``(B, N, 3)``, ``(B, M, 3)`` -> ``(B, N, M)`` Euclidean distances (scaled units)."""
    return torch.cdist(src_h, tgt)


def shape_descriptor(x: Tensor, mask: Tensor, k: int, span: Tensor) -> Tensor:
    """Rotation- and translation-invariant node features of one cloud (optional input
    probe, ``descriptor_k > 0``; not in the paper): the distance of every point to its
    cloud's centroid and its ``k`` sorted nearest-neighbour distances, divided by
    ``span``. ``x (B, N, 3)``, ``mask (B, N)`` -> ``(B, N, k + 1)``; padding gives 0."""
    from ...geometry import knn

    m = mask[..., None].to(x.dtype)
    mu = (x * m).sum(1, keepdim=True) / m.sum(1, keepdim=True).clamp_min(1)
    d_c = (x - mu).norm(dim=-1, keepdim=True)
    d2, _ = knn(x, k + 1, mask=mask)
    d_nn = d2[..., 1:].clamp_min(0).sqrt()
    out = torch.cat([d_c, d_nn], -1) / span[:, None, None]
    return out * m
