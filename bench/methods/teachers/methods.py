"""``p2p_icp``, ``p2l_icp``, ``g_icp``: :func:`bench.icp.run_icp` behind the Method contract.

A pair the teacher cannot take (NaN coordinates, fewer than 3 real points, identical or
collinear points: :func:`bench.icp.batch_problems`) is not run; it gets the identity and
``ok = False``. A pair whose ICP hit a degenerate step keeps its (guarded, finite) result
and gets ``ok = False`` too.

Large clouds (a scan, not an object cloud: more than ``downsample_above`` points) are
prepared as the Open3D peers prepare them (:class:`bench.methods.classical._prepare.Prepare`):
voxel-downsampled by Open3D at ``voxel_size`` and matched within
``large_max_correspondence_distance``; their nearest-neighbour searches then run on a k-d
tree (:data:`bench.geometry.KDTREE_ABOVE`). Object-level pairs run exactly as before.

One scan pair as numpy arrays (:meth:`TeacherMethod.register_pair`, what ``bench register`` calls) runs the same
algorithm in numpy (:func:`bench.icp.scan.register_scan`), without torch; a batch (``bench run``) runs the torch
code. Nothing here imports torch at module level.
"""
from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from ...api import Method, PairBatch, Registration
from ...icp.config import TeacherConfig
from ..classical._prepare import Prepare, real_points

if TYPE_CHECKING:
    import torch


class TeacherMethod(Method):
    kind = "teacher"
    algorithm = "p2p_icp"
    prepares = "object clouds as given (every real point is a node)"
    #: exact on the conformance test's noise-free known pair
    tolerance_m = 1e-3

    def __init__(self, max_iterations: int = 30, tolerance: float = 1e-10, direction: str = "tgt_to_src",
                 k_normals: int = 20, gicp_epsilon: float = 1e-3,
                 max_correspondence_distance: float | None = None, batch_size: int = 1024,
                 device: str | None = None, voxel_size: float = 0.5, downsample_above: int = 5000,
                 large_max_correspondence_distance: float = 2.0, p2l_stability: float | None = None):
        self.cfg = TeacherConfig(
            algorithm=self.algorithm, max_iterations=int(max_iterations), tolerance=float(tolerance),
            direction=direction, hints="P2", k_normals=int(k_normals), gicp_epsilon=float(gicp_epsilon),
            max_correspondence_distance=None if max_correspondence_distance is None else float(max_correspondence_distance),
            p2l_stability=None if p2l_stability is None else float(p2l_stability),
        )
        self.batch_size = int(batch_size)
        self.device = device
        self.prep = Prepare(float(voxel_size), int(downsample_above), self.cfg.max_correspondence_distance,
                            float(large_max_correspondence_distance))
        self.prepares = f"object clouds as given (every real point is a node); {self.prep.describe()}"

    def to(self, device: torch.device | str) -> "TeacherMethod":
        self.device = str(device)
        return self

    def _downsample(self, x: np.ndarray) -> np.ndarray:
        """A scan's real points ``(N, 3)`` float64, voxel-downsampled by Open3D as the peers do."""
        from ..._open3d import load

        o3d = load()
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(x, dtype=np.float64)))
        return np.asarray(pc.voxel_down_sample(self.prep.voxel_size).points, dtype=np.float64)

    def scan_config(self) -> TeacherConfig:
        """The settings a scan pair runs under: as the peers run scans, Open3D's direction (each source point to
        its nearest target point, so the k-d tree is built once, on the target), the large cut-off and Open3D's
        relative stopping rule."""
        return replace(self.cfg, max_correspondence_distance=self.prep.distance(True), direction="src_to_tgt",
                       relative_tolerance=1e-6)

    def _register_large(self, batch: PairBatch, b: int) -> tuple[torch.Tensor, bool, int]:
        """One scan pair of a batch: downsampled by Open3D as the peers do, run by the torch teacher."""
        import torch

        from ...icp import run_icp

        sm, tm = batch.masks()

        def down(x, m):
            return torch.as_tensor(self._downsample(real_points(x, m)), dtype=torch.float64)[None]

        sub = PairBatch(src=down(batch.src[b], sm[b]), tgt=down(batch.tgt[b], tm[b]))
        tr = run_icp(sub, self.scan_config())
        return tr.T_final[0], not bool(tr.degenerate[0]), int(tr.iterations[0])

    def register_pair(self, src: np.ndarray, tgt: np.ndarray, name: str = "") -> tuple[np.ndarray, bool]:
        """One pair as numpy arrays (``bench register``). A scan pair (over ``downsample_above`` points) runs the
        scan path in numpy (:func:`bench.icp.scan.register_scan`: the same downsampling, settings and steps as
        :meth:`_register_large`, no torch); an object-level pair runs :meth:`register` (torch), as before."""
        from ...errors import InputError
        from ...icp.scan import register_scan

        src = np.ascontiguousarray(src, dtype=np.float64)
        tgt = np.ascontiguousarray(tgt, dtype=np.float64)
        if not self.prep.is_large(len(src), len(tgt)):
            return super().register_pair(src, tgt, name)
        if not (np.isfinite(src).all() and np.isfinite(tgt).all()):  # as _register_scans: not registered
            return np.eye(4), False
        try:
            T, ok, _ = register_scan(self._downsample(src), self._downsample(tgt), self.scan_config())
        except InputError:
            return np.eye(4), False
        return T, bool(ok)

    def register(self, batch: PairBatch) -> Registration:
        import torch

        from ...icp import batch_problems, run_icp

        out_dev, dtype = batch.device, batch.src.dtype
        B, N, M = batch.batch_size, batch.src.shape[1], batch.tgt.shape[1]
        sm_all, tm_all = batch.masks()
        large = [b for b in range(B) if self.prep.is_large(int(sm_all[b].sum()), int(tm_all[b].sum()))]
        if large:
            return self._register_scans(batch, large)
        bad = sorted({b for b, _ in batch_problems(batch)})
        good = [b for b in range(B) if b not in set(bad)]
        T = torch.eye(4, dtype=dtype, device=out_dev).repeat(B, 1, 1)
        ok = torch.zeros(B, dtype=torch.bool, device=out_dev)
        src_final = batch.src.clone()
        adj = torch.zeros(B, N, M, dtype=torch.bool, device=out_dev)
        steps = torch.zeros(B, dtype=torch.long, device=out_dev)
        H = 1 + self.cfg.max_iterations
        trace = batch.src[:, None].expand(B, H - 1, N, 3).clone()
        corr_trace = None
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
            # the correspondences each of those steps was fitted through, beside it
            corr = tr.corr[:, 1:].to(out_dev).long()
            if corr_trace is None:
                corr_trace = torch.full((B, H - 1, corr.shape[-1]), -1, dtype=torch.long, device=out_dev)
            corr_trace[idx, : corr.shape[1]] = corr
            if corr.shape[1] < H - 1:
                corr_trace[idx, corr.shape[1]:] = corr[:, -1:]
        return Registration(T_tgt_src=T, ok=ok, src_final=src_final, adj=adj, steps=steps, trace=trace,
                            corr_trace=corr_trace, info={"teacher": self.cfg.to_dict(), "skipped_pairs": bad})

    def _register_scans(self, batch: PairBatch, large: list[int]) -> Registration:
        """A batch holding scans: pair by pair (large pairs prepared, the others as given), with
        no dense correspondences or per-point trace (a scan's would not fit in memory)."""
        import torch

        from ...api import InputError
        from ...geometry import apply_transform

        B, dtype = batch.batch_size, batch.src.dtype
        T = torch.eye(4, dtype=dtype).repeat(B, 1, 1)
        ok = torch.zeros(B, dtype=torch.bool)
        steps = torch.zeros(B, dtype=torch.long)
        sm, tm = batch.masks()
        bad = set()
        for b in range(B):
            if b in large:  # checked as prepared (run_icp refuses a degenerate prepared cloud)
                if not (torch.isfinite(batch.src[b][sm[b]]).all() and torch.isfinite(batch.tgt[b][tm[b]]).all()):
                    bad.add(b)
                    continue
                try:
                    T_b, ok_b, it = self._register_large(batch, b)
                except InputError:
                    bad.add(b)
                    continue
            else:
                r = self.register(batch.select([b]))
                T_b, ok_b, it = r.T_tgt_src[0], bool(r.ok_mask[0]), int(r.steps[0])
            T[b], ok[b], steps[b] = T_b.to(dtype), ok_b, it
            if b not in large and not ok_b and r.info.get("skipped_pairs"):
                bad.add(b)
        dev = batch.device
        T = T.to(dev)
        return Registration(T_tgt_src=T, ok=ok.to(dev), src_final=apply_transform(T, batch.src), steps=steps.to(dev),
                            info={"teacher": self.cfg.to_dict(), "skipped_pairs": sorted(bad), "prepared_pairs": large})


class P2PICP(TeacherMethod):
    name = "p2p_icp"
    algorithm = "p2p_icp"


class P2LICP(TeacherMethod):
    name = "p2l_icp"
    algorithm = "p2l_icp"


class GICP(TeacherMethod):
    name = "g_icp"
    algorithm = "g_icp"
