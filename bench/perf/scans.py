"""Our teachers on real scans against Open3D on the same scans, in the same run: what a
user compares ``bench register`` with.

    python -m bench.perf.scans [--data ../shared/data] [--repeats 3] [--threads 1]

Pairs: a raw KITTI pair (sequence 00, frames 0 and 2, about 124k points each, ground truth
from ``poses.txt``) and the small_gicp outdoor pair (about 70k points, known transform).
Every method gets the raw clouds and prepares them itself: ours as the Open3D peers do
(Open3D voxel downsampling at 0.5 m, correspondences within 2 m, Open3D's direction and
relative stopping rule, k-d tree searches); the peers with their own code. Times are the
best of ``--repeats`` warm calls, ours and Open3D's interleaved; accuracy is RTE / RRE
against the ground truth. Goal: ``g_icp`` and ``p2p_icp`` within 2x Open3D's time and as
accurate as ``o3d_gicp`` / ``o3d_p2p``. The last line of output is one JSON object.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

PAIRS = ("p2p_icp", "o3d_p2p"), ("p2l_icp", "o3d_p2l"), ("g_icp", "o3d_gicp")


def _pairs(data: Path):
    import numpy as np

    from bench.data import semantickitti as sk
    from bench.io import read_cloud

    seq = data / "semantickitti" / "sequences" / "00"
    poses, Tr = sk.read_poses(seq / "poses.txt"), sk.read_calib(seq / "calib.txt")
    yield ("kitti_00_0-2", sk.read_bin(seq / "velodyne" / "000000.bin")[:, :3].astype(np.float64),
           sk.read_bin(seq / "velodyne" / "000002.bin")[:, :3].astype(np.float64),
           sk.relative_transform(poses[2], poses[0], Tr))  # maps scan 0 into scan 2
    d = data / "pairs" / "small_gicp_outdoor"
    yield ("small_gicp_outdoor", read_cloud(d / "source.ply"), read_cloud(d / "target.ply"),
           np.loadtxt(d / "T_target_source.txt"))


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[2].parent / "shared" / "data"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="torch threads and OMP_NUM_THREADS for Open3D")
    a = ap.parse_args(argv)
    os.environ["OMP_NUM_THREADS"] = str(a.threads)
    import torch

    from bench import metrics as M
    from bench.api import PairBatch
    from bench.factory import create

    torch.set_num_threads(a.threads)
    figures: dict[str, dict] = {}
    for pair, src, tgt, T_gt in _pairs(Path(a.data)):
        batch = PairBatch(src=torch.as_tensor(src)[None], tgt=torch.as_tensor(tgt)[None])
        gt = torch.as_tensor(T_gt)[None]
        row: dict[str, dict] = {}
        methods = {n: create(n) for pair_ in PAIRS for n in pair_}
        for m in methods.values():
            m.register(batch)  # warm-up: compiled kernels, Open3D's first call
        best = {n: float("inf") for n in methods}
        T = {}
        for _ in range(a.repeats):
            for n, m in methods.items():  # interleaved, so a busy machine slows both sides alike
                t0 = time.perf_counter()
                T[n] = m.register(batch).T_tgt_src.double()
                best[n] = min(best[n], time.perf_counter() - t0)
        for n in methods:
            row[n] = {"seconds": best[n], "rte_m": float(M.rte_m(T[n], gt)[0]), "rre_deg": float(M.rre_deg(T[n], gt)[0])}
        for ours, peer in PAIRS:
            row[ours]["time_ratio_vs_open3d"] = best[ours] / best[peer]
            print(f"{pair:20s} {ours:8s} {best[ours]:.3f} s  {row[ours]['rte_m']:.3f} m {row[ours]['rre_deg']:.3f} deg | "
                  f"{peer:9s} {best[peer]:.3f} s  {row[peer]['rte_m']:.3f} m {row[peer]['rre_deg']:.3f} deg | "
                  f"ratio {row[ours]['time_ratio_vs_open3d']:.2f}x", flush=True)
        figures[pair] = {"points": [len(src), len(tgt)], **row}
    out = {"benchmark": "scans", "threads": a.threads, "repeats": a.repeats, "pairs": figures}
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
