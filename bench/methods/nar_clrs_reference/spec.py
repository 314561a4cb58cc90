"""The CLRS spec of P2P-ICP's probes, generated from the project's probe table (``bench.icp.specs``;
it is the spec of issue 25's trial), and the project's trajectories as CLRS ``Feedback``.

One graph of ``L = N + M`` nodes, sources first, every node real (CLRS has no node masks, so a batch
must hold no padding: the synthetic set's ``repeat`` mode). Coordinates in the model's units (the
pair's min-max scale, :class:`bench.methods.naricp.graph.Scale`), distances divided by the same span,
the error through the paper's sigmoid.

==========  ======  =====  ========  ===================================================
probe       stage   loc    type      what
==========  ======  =====  ========  ===================================================
x, y, z     input   node   scalar    the input coordinates (targets at theirs)
is_tgt      input   node   mask      1 for a target node
d0          input   edge   scalar    the initial source-target distances (both ways), 0 elsewhere
hx, hy, hz  hint    node   scalar    the moved source at each step (targets stay put)
corr_h      hint    node   pointer   each target points at its source, each source at itself
dist_h      hint    node   scalar    each target's distance to its source (0 for a source)
err_h       hint    graph  scalar    the error, sigmoid-normalised
iter_h      hint    graph  scalar    the iteration over ``max_iterations``
phase_h     hint    graph  mask      1 at a transform step
stop_h      hint    graph  mask      1 at the last step
fx, fy, fz  output  node   scalar    the final moved source (targets at theirs)
corr_out    output  node   pointer   the final correspondences (as corr_h)
==========  ======  =====  ========  ===================================================
"""
from __future__ import annotations

from typing import Any

import numpy as np
import torch

from ...api import InputError, PairBatch

INPUT, HINT, OUTPUT = "input", "hint", "output"
NODE, EDGE, GRAPH = "node", "edge", "graph"
SCALAR, MASK, POINTER = "scalar", "mask", "pointer"

#: CLRS's names of the project's probes (``bench.icp.specs``): one per CLRS probe, three for a 3D node scalar
CLRS_NAMES: dict[str, tuple[str, ...]] = {
    "x": ("x", "y", "z"), "kind": ("is_tgt",), "pdist": ("d0",), "src_h": ("hx", "hy", "hz"), "corr": ("corr_h",),
    "dist": ("dist_h",), "error": ("err_h",), "iter": ("iter_h",), "phase": ("phase_h",), "stop": ("stop_h",),
    "src_final": ("fx", "fy", "fz"), "corr_final": ("corr_out",),
}


def clrs_spec() -> dict[str, tuple[str, str, str]]:
    """CLRS's spec, generated from the project's probe table: the probes every model has (the optional ones
    are off), stage by stage in table order. CLRS has no vector scalars, no per-step inputs and no edge pointers,
    so a 3D node scalar is three node scalars; a 2-class categorical is a mask; the correspondences (an edge
    pointer of the targets) are a node pointer (each target at its source, each source at itself), their
    distances a node scalar; the per-step input ``pdist`` is its initial value, a static edge scalar."""
    from ...icp.specs import STAGES, SPECS

    out: dict[str, tuple[str, str, str]] = {}
    for stage in STAGES:
        for p in SPECS:
            if p.stage != stage or p.option is not None:
                continue
            if p.name not in CLRS_NAMES:
                raise ValueError(f"probe {p.name!r} has no CLRS name (nar_clrs_reference/spec.py CLRS_NAMES)")
            if p.location == "edge" and p.stage == INPUT:
                loc, typ = EDGE, SCALAR
            elif p.location == "edge":
                loc, typ = NODE, (POINTER if p.type == "pointer" else SCALAR)
            else:
                loc, typ = p.location, (MASK if p.type == "categorical" and p.width == 2 else p.type)
            for name in CLRS_NAMES[p.name]:
                out[name] = (stage, loc, typ)
    return out


SPEC: dict[str, tuple[str, str, str]] = clrs_spec()


def check_unpadded(batch: PairBatch, who: str) -> None:
    sm, tm = batch.masks()
    if not (bool(sm.all()) and bool(tm.all())):
        raise InputError(f"{who}: CLRS's learner has no node masks, so every node must be real; this batch has "
                         "padded nodes (use a dataset with fixed_nodes: {mode: repeat})")
    if batch.src.shape[1] != batch.tgt.shape[1]:
        raise InputError(f"{who}: CLRS batches need N == M (got {batch.src.shape[1]} and {batch.tgt.shape[1]})")


def _node_scalars(src: torch.Tensor, tgt: torch.Tensor) -> list[np.ndarray]:
    """``(..., N, 3)``, ``(..., M, 3)`` -> three ``(..., L)`` arrays."""
    xyz = torch.cat([src, tgt], -2)
    return [xyz[..., k].numpy().astype(np.float32) for k in range(3)]


def features(batch: PairBatch, traj: Any | None, H: int, max_iterations: int) -> tuple[Any, list]:
    """CLRS ``Features`` (inputs, hints padded to ``H`` steps, lengths) and outputs of ``batch``; with
    ``traj`` None (inference) the hints are the initial state repeated (CLRS reads only step 0 then)."""
    from clrs._src import probing, samplers

    from ...icp.hints import error_sigmoid
    from ..naricp.graph import Scale

    B, N = batch.src.shape[0], batch.src.shape[1]
    L = 2 * N
    sc = Scale.of(batch)
    src_s, tgt_s = sc.fwd(batch.src.double()), sc.fwd(batch.tgt.double())
    d0 = torch.cdist(src_s, tgt_s)
    edge = torch.zeros(B, L, L, dtype=torch.float64)
    edge[:, :N, N:], edge[:, N:, :N] = d0, d0.transpose(1, 2)
    is_tgt = np.concatenate([np.zeros((B, N)), np.ones((B, N))], 1).astype(np.float32)
    dp = probing.DataPoint
    inputs = [dp(n, NODE, SCALAR, a) for n, a in zip("xyz", _node_scalars(src_s, tgt_s))]
    inputs += [dp("is_tgt", NODE, MASK, is_tgt), dp("d0", EDGE, SCALAR, edge.numpy().astype(np.float32))]
    self_ptr = np.arange(N)[None].repeat(B, 0)

    def pointer(corr: torch.Tensor) -> np.ndarray:  # (..., B, M) target -> source index
        lead = corr.shape[:-1]
        return np.concatenate([np.broadcast_to(self_ptr, (*lead, N)), corr.numpy()], -1).astype(np.float32)

    if traj is None:
        from ...geometry import correspondences

        idx, dist, _ = correspondences(batch.src, batch.tgt)
        steps = {"src_h": batch.src[:, None].double(), "corr": idx[:, None], "dist": dist[:, None].double(),
                 "error": torch.full((B, 1), float("inf")), "iter": torch.zeros(B, 1), "phase": torch.ones(B, 1),
                 "stop": torch.zeros(B, 1)}
        lengths = np.ones(B, dtype=np.float32) * H
        final_src, final_corr = batch.src.double(), idx
    else:
        steps = {k: getattr(traj, k) for k in ("src_h", "corr", "dist", "error", "iter", "phase", "stop")}
        lengths = traj.lengths.numpy().astype(np.float32)
        final_src, final_corr = traj.src_final.double(), traj.corr_final
    # to H steps, time-major: repeat the last recorded column (stop 0 there, as bench.icp.trajectory pads)
    T0 = steps["src_h"].shape[1]
    if T0 > H:
        raise InputError(f"a trajectory of {T0} steps does not fit the model's {H}")

    def pad(v: torch.Tensor, stop: bool = False) -> torch.Tensor:
        if T0 == H:
            return v
        rep = v[:, -1:].expand(v.shape[0], H - T0, *v.shape[2:])
        return torch.cat([v, torch.zeros_like(rep) if stop else rep], 1)

    st = {k: pad(v, k == "stop").transpose(0, 1) for k, v in steps.items()}  # (H, B, ...)
    moved = (st["src_h"] - sc.lo[None, :, None].double()) / sc.span[None, :, None, None].double()
    tgt_h = tgt_s[None].expand(H, *tgt_s.shape)
    dist_t = (st["dist"] / sc.span[None, :, None].double()).numpy()
    hints = [dp(n, NODE, SCALAR, a) for n, a in zip(("hx", "hy", "hz"), _node_scalars(moved, tgt_h))]
    hints += [
        dp("corr_h", NODE, POINTER, pointer(st["corr"])),
        dp("dist_h", NODE, SCALAR, np.concatenate([np.zeros((H, B, N)), dist_t], -1).astype(np.float32)),
        dp("err_h", GRAPH, SCALAR, error_sigmoid(st["error"].double()).numpy().astype(np.float32)),
        dp("iter_h", GRAPH, SCALAR, (st["iter"].double() / max(1, max_iterations)).numpy().astype(np.float32)),
        dp("phase_h", GRAPH, MASK, st["phase"].clamp(0, 1).numpy().astype(np.float32)),
        dp("stop_h", GRAPH, MASK, st["stop"].clamp(0, 1).numpy().astype(np.float32)),
    ]
    fin = sc.fwd(final_src)
    outputs = [dp(n, NODE, SCALAR, a) for n, a in zip(("fx", "fy", "fz"), _node_scalars(fin, tgt_s))]
    outputs.append(dp("corr_out", NODE, POINTER, pointer(final_corr)))
    return samplers.Features(inputs=inputs, hints=hints, lengths=lengths), outputs
