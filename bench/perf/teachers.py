"""Speed of the teachers: trajectories for synthetic pairs with our batched ICPs versus
Open3D's ``registration_icp`` / ``registration_generalized_icp`` in a Python loop over the
same pairs, in the same run.

    python -m bench.perf.teachers [--pairs 1000] [--points 64] [--threads 1] [--batch 1000]

Like for like: the paper's direction for both (Open3D run from the target onto the source,
the equivalent problem), no distance cut-off, and Open3D forced to run exactly as many
iterations as our teacher ran on that pair. Open3D estimates its own normals/covariances
(20 neighbours) inside its loop, as ours does inside ``run_icp``. Ours records the full P12
trajectory. The last line of output is one JSON object of figures.
"""
from __future__ import annotations

import argparse
import json
import os
import time


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=1000)
    ap.add_argument("--points", type=int, default=64)
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--threads", type=int, default=1, help="torch threads and OMP_NUM_THREADS for Open3D")
    ap.add_argument("--batch", type=int, default=1000, help="pairs per run_icp call")
    ap.add_argument("--noise", type=float, default=0.1, help="target noise sigma, m (keeps ICP from stopping early)")
    ap.add_argument("--repeats", type=int, default=3,
                    help="best of this many timings, of ours and of Open3D alike (interleaved)")
    args = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))

    import numpy as np
    import open3d as o3d
    import torch

    from ..api import PairBatch
    from ..geometry import apply_transform, make_transform, random_rotation
    from ..icp import ALGORITHMS, TeacherConfig, run_icp

    torch.set_num_threads(args.threads)
    reg = o3d.pipelines.registration
    P, N = args.pairs, args.points
    g = torch.Generator().manual_seed(0)
    src = torch.rand(P, N, 3, generator=g) * 80 - 40
    T = make_transform(random_rotation(P, 30, generator=g), torch.randn(P, 3, generator=g))
    tgt = apply_transform(T, src) + args.noise * torch.randn(P, N, 3, generator=g)
    s_np, t_np = src.double().numpy(), tgt.double().numpy()
    knn = o3d.geometry.KDTreeSearchParamKNN(20)

    def ours(alg: str):
        cfg = TeacherConfig(algorithm=alg, max_iterations=args.iterations)
        its = []
        for s in range(0, P, args.batch):
            tr = run_icp(PairBatch(src=src[s : s + args.batch], tgt=tgt[s : s + args.batch]), cfg)
            its.append(tr.iterations)
        return torch.cat(its)

    def open3d(alg: str, iterations: np.ndarray) -> None:
        for b in range(P):
            # the paper's direction: every target point takes its nearest source point
            q = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(t_np[b]))
            r = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(s_np[b]))
            crit = reg.ICPConvergenceCriteria(-1.0, -1.0, int(iterations[b]))
            if alg == "p2p_icp":
                reg.registration_icp(q, r, 1e9, np.eye(4), reg.TransformationEstimationPointToPoint(), crit)
            elif alg == "p2l_icp":
                r.estimate_normals(knn)
                reg.registration_icp(q, r, 1e9, np.eye(4), reg.TransformationEstimationPointToPlane(), crit)
            else:
                q.estimate_covariances(knn)
                r.estimate_covariances(knn)
                reg.registration_generalized_icp(q, r, 1e9, np.eye(4),
                                                 reg.TransformationEstimationForGeneralizedICP(1e-3), crit)

    out = {}
    print(f"{P} pairs x {N} points, at most {args.iterations} iterations, {args.threads} thread(s), "
          f"batch {args.batch}, torch {torch.__version__}, open3d {o3d.__version__}")
    for alg in ALGORITHMS:
        run_icp(PairBatch(src=src[:8], tgt=tgt[:8]), TeacherConfig(algorithm=alg, max_iterations=2))  # warm-up
        best, best_cpu = float("inf"), float("inf")
        t_o3d, c_o3d = float("inf"), float("inf")
        # the same best-of-N for both, interleaved, so load drifting during the run hits both alike
        for _ in range(max(1, args.repeats)):
            t0, c0 = time.perf_counter(), time.process_time()
            iterations = ours(alg)
            best, best_cpu = min(best, time.perf_counter() - t0), min(best_cpu, time.process_time() - c0)
            t0, c0 = time.perf_counter(), time.process_time()
            open3d(alg, iterations.numpy())
            t_o3d, c_o3d = min(t_o3d, time.perf_counter() - t0), min(c_o3d, time.process_time() - c0)
        ours_ps, o3d_ps = P / best, P / t_o3d
        out[alg] = {"pairs_per_s": round(ours_ps, 1), "open3d_pairs_per_s": round(o3d_ps, 1),
                    "ratio": round(ours_ps / o3d_ps, 3),
                    # CPU seconds of this process: steadier than wall time on a shared machine
                    "cpu_pairs_per_s": round(P / best_cpu, 1), "open3d_cpu_pairs_per_s": round(P / c_o3d, 1),
                    "cpu_ratio": round(c_o3d / best_cpu, 3),
                    "mean_iterations": round(float(iterations.float().mean()), 2)}
        print(f"{alg:8s} ours {ours_ps:9.1f} pairs/s   open3d {o3d_ps:9.1f} pairs/s   ratio {ours_ps / o3d_ps:6.2f}x"
              f"   (CPU time: {out[alg]['cpu_ratio']:.2f}x; {out[alg]['mean_iterations']} iterations per pair)")
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
