"""``bench data kitti``: build SemanticKITTI object-centroid pairs from a raw copy, with a summary;
``bench data stats``: statistics of a centroid dataset (:mod:`bench.data.stats`).

The lead wires it into ``bench/cli.py``: ``add_parser(subparsers)`` adds ``data``;
``run(args)`` returns the exit code (BenchError / InputError are left to the
caller, which prints them and exits 2).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .stats_cli import run_stats, stats_config

__all__ = ["add_parser", "main", "run", "run_stats", "stats_config"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("data", help="build datasets from raw files")
    sub = p.add_subparsers(dest="data_command", required=True)
    k = sub.add_parser("kitti", help="SemanticKITTI object-centroid pairs (distance bands or the GeoTransformer protocol)")
    k.add_argument("--root", required=True, help="SemanticKITTI root (the folder holding sequences/)")
    k.add_argument("--out", required=True, help="cache folder for per-scan centroids and the pair splits")
    k.add_argument("--geometry-only", action="store_true", help="no labels: ground removed, Euclidean clusters")
    k.add_argument("--sequences", nargs="+", help="sequences for the paper protocol (default 00 02 04 06)")
    k.add_argument("--protocol", choices=["paper", "geotransformer"], default=None)
    k.add_argument("--split", choices=["random", "frames", "all"], default=None,
                   help="all: every pair tests (a set nothing trains on); a band without pairs is then reported")
    k.add_argument("--preset", choices=["quick", "paper"], default="paper")
    k.add_argument("--seed", type=int, default=0)
    k.add_argument("--icp-refine", action="store_true", help="refine poses.txt by ICP on the full scans")
    k.add_argument("--frame", choices=["sensor", "aligned"], default=None, help="frame protocol (default sensor: realistic)")
    k.add_argument("--frame-protocol", choices=["realistic", "paper"], default=None, help="a named frame protocol")
    k.add_argument("--perturb", nargs=2, type=float, metavar=("ROT_DEG", "TRANS_M"),
                   help="bounded random perturbation of the source: rotation <= ROT_DEG, translation <= TRANS_M")
    k.add_argument("--quiet", action="store_true", help="no progress bar")
    st = sub.add_parser("stats", help="statistics of a centroid dataset: objects per scan, NN spacing, heights, "
                                      "per-band relative motion (every object a node)")
    st.add_argument("dataset", choices=["kitti_objects", "street_sim"])
    st.add_argument("--root", help="SemanticKITTI root (kitti_objects)")
    st.add_argument("--out", default=".bench/cache", help="cache folder")
    st.add_argument("--geometry-only", action="store_true")
    st.add_argument("--sequences", nargs="+")
    st.add_argument("--preset", choices=["quick", "paper"], default="quick",
                    help="split sizes (default quick; paper builds 1000 pairs a band with every object a node: GBs)")
    st.add_argument("--seed", type=int, default=0)
    st.add_argument("--split", default="test", help="which split's pairs (default test; kitti split: all puts every pair there)")
    st.add_argument("--set", action="append", default=[], metavar="KEY=YAML",
                    help="a data config override, e.g. --set range_m=40 (repeatable)")
    st.add_argument("--against", action="append", default=[], metavar="[LABEL=]NAME[:{KEY: VALUE}]",
                    help="another dataset side by side, e.g. 'street_sim:{profile: semantic4}' or "
                         "'geometry-only=kitti_objects:{geometry_only: true, sequences: [\"00\"]}' (root and preset "
                         "as above unless given; repeatable); a simulator beside real scans gets a fit table")
    st.add_argument("--markdown", metavar="PATH", help="also write the tables as a Markdown page")
    st.set_defaults(func=run_stats)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    if getattr(args, "data_command", None) == "stats":  # the top-level CLI calls run() for every data command
        return run_stats(args)
    from ..config import data_config
    from .kitti_objects import build

    over = {"root": args.root, "geometry_only": bool(args.geometry_only)}
    if args.sequences:
        over["sequences"] = [f"{int(s):02d}" for s in args.sequences]
    if args.protocol:
        over["protocol"] = args.protocol
    if args.split:
        over["split"] = args.split
    if args.icp_refine:
        over["icp_refine"] = True
    if args.frame:
        over["frame"] = args.frame
    if args.frame_protocol:
        over["frame_protocol"] = args.frame_protocol
    if args.perturb:
        over["perturb"] = {"rotation_deg": args.perturb[0], "translation_m": args.perturb[1]}
    cfg = data_config("kitti_objects", args.preset, over)
    t0 = time.perf_counter()
    out = build(cfg, args.seed, Path(args.out), progress=not args.quiet)
    wall = time.perf_counter() - t0
    pairs, meta0 = {}, None
    for name, splits in out.items():
        band = name.split("@", 1)[1]
        pairs[band] = sum(len(ps) for _, ps in splits.items())
        for split, ps in splits.items():
            meta0 = meta0 or ps.meta
            print(f"{name:20s} {split:5s} {len(ps):6d} pairs  mean distance {ps.meta.get('mean_distance_m') or float('nan'):6.2f} m"
                  f"  nodes/scan {ps.meta.get('nodes_per_scan') or float('nan'):6.1f}")
    meta0 = meta0 or {}
    print(f"mode {meta0.get('mode')}, ground truth {meta0.get('gt')}, protocol {meta0.get('protocol')}, "
          f"sequences used {meta0.get('sequences_used')}, missing {meta0.get('sequences_missing')}")
    print("classes: " + ", ".join(f"{k} {v}" for k, v in sorted(meta0.get("class_counts", {}).items(), key=lambda kv: -kv[1])))
    print(f"{meta0.get('scans', 0)} scans, built in {wall:.1f} s")
    print(json.dumps({"pairs": pairs, "nodes_per_scan": round(float(meta0.get("objects_per_scan", 0.0)), 2),
                      "seconds_per_scan": round(float(meta0.get("seconds_per_scan", 0.0)), 4)}))
    sys.stdout.flush()
    return 0


def main(argv: list[str] | None = None) -> int:
    """Stand-alone door: ``python -m bench.data.cli kitti|stats ...`` (same as ``bench data ...``)."""
    parser = argparse.ArgumentParser(prog="bench")
    add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["data", *(argv if argv is not None else sys.argv[1:])])
    from ..api import BenchError

    try:
        return args.func(args)
    except BenchError as e:
        print(f"bench: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
