"""``p2p_icp``, ``p2l_icp``, ``g_icp``: :func:`bench.icp.run_icp` behind the Method contract.

A pair the teacher cannot take (NaN coordinates, fewer than 3 real points, identical or
collinear points: :func:`bench.icp.batch_problems`) is not run; it gets the identity and
``ok = False``. A pair whose ICP hit a degenerate step keeps its (guarded, finite) result
and gets ``ok = False`` too.
"""
from __future__ import annotations

import time

import torch

from ...api import Method, PairBatch, Registration
from ...icp import TeacherConfig, batch_problems, run_icp


class TeacherMethod(Method):
    kind = "teacher"
    algorithm = "p2p_icp"
    prepares = "as given: every real point is a node (the paper's object-centroid clouds are small)"
    #: exact on the conformance test's noise-free known pair
    tolerance_m = 1e-3

    def __init__(self, max_iterations: int = 30, tolerance: float = 1e-10, direction: str = "tgt_to_src",
                 k_normals: int = 20, gicp_epsilon: float = 1e-3,
                 max_correspondence_distance: float | None = None, batch_size: int = 1024,
                 device: str | None = None):
        self.cfg = TeacherConfig(
            algorithm=self.algorithm, max_iterations=int(max_iterations), tolerance=float(tolerance),
            direction=direction, hints="P2", k_normals=int(k_normals), gicp_epsilon=float(gicp_epsilon),
            max_correspondence_distance=None if max_correspondence_distance is None else float(max_correspondence_distance),
        )
        self.batch_size = int(batch_size)
        self.device = device

    def to(self, device: torch.device | str) -> "TeacherMethod":
        self.device = str(device)
        return self

    def register(self, batch: PairBatch) -> Registration:
        t0 = time.perf_counter()
        out_dev, dtype = batch.device, batch.src.dtype
        B, N, M = batch.batch_size, batch.src.shape[1], batch.tgt.shape[1]
        bad = sorted({b for b, _ in batch_problems(batch)})
        good = [b for b in range(B) if b not in set(bad)]
        T = torch.eye(4, dtype=dtype, device=out_dev).repeat(B, 1, 1)
        ok = torch.zeros(B, dtype=torch.bool, device=out_dev)
        src_final = batch.src.clone()
        adj = torch.zeros(B, N, M, dtype=torch.bool, device=out_dev)
        steps = torch.zeros(B, dtype=torch.long, device=out_dev)
        H = 1 + self.cfg.max_iterations
        trace = batch.src[:, None].expand(B, H - 1, N, 3).clone()
        run_dev = self.device or out_dev
        for s in range(0, len(good), self.batch_size):
            idx = torch.as_tensor(good[s : s + self.batch_size], dtype=torch.long, device=out_dev)
            sub = batch.select(idx).to(run_dev)
            if sub.T_gt is not None:
                sub = sub.replace(T_gt=None, adj_gt=None)  # the teacher never sees ground truth
            tr = run_icp(sub, self.cfg)
            T[idx] = tr.T_final.to(out_dev, dtype)
            ok[idx] = ~tr.degenerate.to(out_dev)
            src_final[idx] = tr.src_final.to(out_dev, dtype)
            adj[idx] = tr.adj_from_corr(tr.corr_final).to(out_dev)
            steps[idx] = tr.iterations.to(out_dev)
            # P2: steps 1..H are the moved source after each iteration
            moved = tr.src_h[:, 1:].to(out_dev, dtype)
            trace[idx, : moved.shape[1]] = moved
            if moved.shape[1] < H - 1:
                trace[idx, moved.shape[1]:] = moved[:, -1:]
        return Registration(T_tgt_src=T, ok=ok, src_final=src_final, adj=adj, steps=steps, trace=trace,
                            seconds=time.perf_counter() - t0,
                            info={"teacher": self.cfg.to_dict(), "skipped_pairs": bad})


class P2PICP(TeacherMethod):
    name = "p2p_icp"
    algorithm = "p2p_icp"


class P2LICP(TeacherMethod):
    name = "p2l_icp"
    algorithm = "p2l_icp"


class GICP(TeacherMethod):
    name = "g_icp"
    algorithm = "g_icp"
