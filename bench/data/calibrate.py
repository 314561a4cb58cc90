"""Calibration of the teachers' regime against the paper's Table I teacher rows (issue 12).

``python -m bench.data.calibrate [--kitti-root PATH] [--out reports/calibration.md]``
sweeps candidate protocols (frame, perturbation ranges, object mode, node cap; for the
synthetic set the rotation and translation ranges), runs the three teachers
(``p2p_icp``, ``p2l_icp``, ``g_icp``: the registry's methods with their ``paper``
preset settings; point-to-plane also with the stability fallback,
``TeacherConfig.p2l_stability``) on each, and scores each candidate by its distance to
the paper's numbers: the mean of ``|ours - paper| / paper`` over RTE and RRE, the three
teachers and the dataset's columns (``worst``: the largest such ratio). Means are over
all pairs (the paper's tables do not say; failed pairs count with their errors).

``--spread`` scores only the chosen regimes, each cell with its 95 % bootstrap interval over pairs
and a verdict (within 30 %, within the sample's noise, or off); ``--trade-offs`` turns the knobs
left after that one at a time with the same verdicts (G-ICP's regulariser, point-to-plane
without its fallback and the source's perturbation on the real scans; points per cloud x
rotation x G-ICP's regulariser on the synthetic set). ``reports/calibration.md`` holds the tables.
"""
from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from ..config import described

#: the paper's Table I teacher rows: (RTE m, RRE deg) per column
PAPER: dict[str, dict[str, tuple[float, float]]] = {
    "p2p_icp": {"synthetic": (0.859, 1.654), "1.6": (0.402, 0.800), "11.3": (1.003, 2.007), "24": (0.934, 1.912)},
    "p2l_icp": {"synthetic": (0.986, 2.092), "1.6": (0.446, 0.993), "11.3": (1.147, 2.043), "24": (1.032, 2.050)},
    "g_icp": {"synthetic": (0.901, 2.063), "1.6": (0.518, 1.232), "11.3": (1.022, 2.168), "24": (0.944, 1.981)},
}
#: the registry's teachers (as their config files describe them) that the paper has a Table I row of
TEACHERS = tuple(t for t in described("teacher") if t in PAPER)
#: the stability limit the calibrated point-to-plane teacher uses
P2L_STABILITY = 100.0
#: the teacher settings of the calibrated paper regime on object centroids (reports/calibration.md): a 6 m
#: correspondence cut-off for the three teachers and, for G-ICP, a covariance regulariser of 0.1 instead of
#: Open3D's 1e-3 (centroids do not sample a surface; with 1e-3 every covariance is a flat disc along the road
#: and G-ICP fits the objects' heights instead of their layout)
PAPER_TEACHERS: dict[str, Any] = {"max_correspondence_distance": 6.0, "gicp_epsilon": 0.1}
PAPER_TEACHERS_LABEL = "teachers cut-off 6 m, G-ICP epsilon 0.1"


def teachers(p2l_stability: float | None = P2L_STABILITY, preset: str = "paper",
             over: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The three teacher methods as the registry builds them (``preset`` settings, then
    ``over``, e.g. ``max_correspondence_distance``), the point-to-plane one with the
    stability fallback (None: Open3D's behaviour)."""
    from .. import registry
    from ..config import method_config

    out = {m: registry.build(m, {**method_config(m, preset), **dict(over or {})}) for m in TEACHERS}
    # set either way: the method config carries the fallback, so None must undo it, not leave it
    out["p2l_icp"].cfg = replace(out["p2l_icp"].cfg,
                                 p2l_stability=None if p2l_stability is None else float(p2l_stability))
    return out


def teacher_errors(ps, methods: Mapping[str, Any]) -> dict[str, dict[str, np.ndarray]]:
    """Per-pair RTE^GT / RRE^GT (``rte``, ``rre``) and the failed flags (``failed``) of each method on ``ps``."""
    from ..metrics import rre_deg, rte_m

    b = ps.batch(slice(0, len(ps)))
    out = {}
    for name, m in methods.items():
        r = m.register(b)
        out[name] = {"rte": rte_m(r.T_tgt_src.double(), b.T_gt.double()).numpy(),
                     "rre": rre_deg(r.T_tgt_src.double(), b.T_gt.double()).numpy(),
                     "failed": (~r.ok_mask).numpy()}
    return out


def _summary(e: Mapping[str, np.ndarray]) -> dict[str, float]:
    """A :func:`teacher_errors` entry as a row: means, the RTE median, failed pairs and pairs."""
    return {"rte": float(e["rte"].mean()), "rre": float(e["rre"].mean()), "rte_median": float(np.median(e["rte"])),
            "failed": int(e["failed"].sum()), "pairs": len(e["rte"])}


def bootstrap_mean_ci(values: np.ndarray, n: int = 4000, level: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``values (P, S)`` over its rows: a row is one pair
    (its errors under S seeds), resampled whole, since a pair's seeds are not independent samples."""
    values = np.asarray(values, float).reshape(len(values), -1)
    rng = np.random.default_rng(seed)
    means = values[rng.integers(0, len(values), (n, len(values)))].mean(axis=(1, 2))
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def spread(errors: Mapping[str, Mapping[str, list[dict[str, np.ndarray]]]], tol: float = 0.3) -> list[dict[str, Any]]:
    """Per cell (``errors[column][teacher]``: one :func:`teacher_errors` entry per seed, the same pairs in
    the same order, or, for synthetic, new pairs per seed): our mean, its 95 % bootstrap interval over pairs,
    the paper's value and a verdict: ``within`` (the mean is within ``tol``), ``noise`` (not, but the interval
    reaches the band ``paper * (1 +- tol)``: this sample cannot tell) or ``off`` (the whole interval misses it)."""
    out = []
    for col, per in errors.items():
        for t, seeds in per.items():
            for k, metric in enumerate(("rte", "rre")):
                same_pairs = col != "synthetic"
                v = (np.stack([s[metric] for s in seeds], 1) if same_pairs
                     else np.concatenate([s[metric] for s in seeds])[:, None])
                mean, (lo, hi) = float(v.mean()), bootstrap_mean_ci(v)
                p = PAPER[t][col][k]
                verdict = ("within" if abs(mean - p) <= tol * p else
                           "noise" if hi >= (1 - tol) * p and lo <= (1 + tol) * p else "off")
                seed_means = [float(s[metric].mean()) for s in seeds]
                sd = float(np.std(seed_means, ddof=1)) if len(seeds) > 1 else math.nan
                row = {"column": col, "teacher": t, "metric": metric, "mean": mean, "lo": lo, "hi": hi,
                       "paper": p, "off": (mean - p) / p, "verdict": verdict, "pairs": int(len(v)),
                       "seeds": len(seeds), "seed_sd": sd}
                if not same_pairs:  # each seed is a new test set of the paper's size: where one such set's mean lands
                    row["set_lo"], row["set_hi"] = mean - 1.96 * sd, mean + 1.96 * sd
                    row["paper_in_set_range"] = bool(row["set_lo"] <= p <= row["set_hi"])
                out.append(row)
    return out


def format_spread(rows: list[Mapping[str, Any]]) -> str:
    lines = ["| column | teacher | metric | ours (95 % interval) | paper | off | verdict | one test set's 95 % range |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        rng = (f"{r['set_lo']:.3f}-{r['set_hi']:.3f} (paper {'inside' if r['paper_in_set_range'] else 'outside'})"
               if "set_lo" in r else "(the same pairs every seed)")
        lines.append(f"| {r['column']} | {r['teacher']} | {r['metric'].upper()} | {r['mean']:.3f} ({r['lo']:.3f}-{r['hi']:.3f}) "
                     f"| {r['paper']:.3f} | {100 * r['off']:+.0f} % | {r['verdict']} | {rng} |")
    return "\n".join(lines)


def distance(rows: Mapping[str, Mapping[str, Mapping[str, float]]], columns: Iterable[str]) -> tuple[float, float]:
    """``(mean, worst)`` of ``|ours - paper| / paper`` over teachers, ``columns`` and both metrics."""
    rel = []
    for t in TEACHERS:
        for c in columns:
            if c in rows and t in rows[c]:
                for k, m in enumerate(("rte", "rre")):
                    p = PAPER[t][c][k]
                    rel.append(abs(rows[c][t][m] - p) / p)
    return (float(np.mean(rel)), float(np.max(rel))) if rel else (math.nan, math.nan)


def _pool(parts: list[dict[str, dict[str, dict[str, float]]]]) -> dict[str, dict[str, dict[str, float]]]:
    """Pair-weighted means of several seeds' rows (the same columns and teachers)."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for c in parts[0]:
        out[c] = {}
        for t in parts[0][c]:
            rs = [p[c][t] for p in parts if c in p]
            n = np.array([r["pairs"] for r in rs], float)
            out[c][t] = {k: float(np.sum([r[k] for r in rs] * n) / n.sum()) for k in ("rte", "rre", "rte_median")}
            out[c][t]["failed"] = int(sum(r["failed"] for r in rs))
            out[c][t]["pairs"] = int(n.sum())
    return out


def seed_errors(dataset: str, over: Mapping[str, Any], seeds: Iterable[int], methods, cache: Path,
                preset: str = "paper") -> dict[str, dict[str, list[dict[str, np.ndarray]]]]:
    """``{column: {method: [teacher_errors entry per seed]}}`` on the test pairs of ``dataset`` built with
    ``over`` at each seed; the column is the distance band (``"1.6"``), or ``"synthetic"``."""
    from ..config import data_config
    from . import registry

    out: dict[str, dict[str, list[dict[str, np.ndarray]]]] = {}
    for seed in seeds:
        built = registry.build(dataset, data_config(dataset, preset, dict(over)), int(seed), cache, progress=False)
        for v, sp in built.items():
            col = v.rpartition("@")[2] if "@" in v else "synthetic"
            for name, e in teacher_errors(sp.test, methods).items():
                out.setdefault(col, {}).setdefault(name, []).append(e)
    return out


def _rows_over_seeds(errors: Mapping[str, Mapping[str, list[dict[str, np.ndarray]]]]):
    n_seeds = len(next(iter(next(iter(errors.values())).values())))
    return _pool([{c: {t: _summary(es[k]) for t, es in per.items()} for c, per in errors.items()} for k in range(n_seeds)])


def centroid_rows(dataset: str, over: Mapping[str, Any], seeds: Iterable[int], methods, cache: Path,
                  preset: str = "paper") -> dict[str, dict[str, dict[str, float]]]:
    """Teacher rows per band of ``dataset`` built with ``over``, pooled over ``seeds``
    (perturbations and node subsamples differ by seed; the pairs are the same)."""
    return _rows_over_seeds(seed_errors(dataset, over, seeds, methods, cache, preset))


def synthetic_rows(over: Mapping[str, Any], seeds: Iterable[int], methods, cache: Path, preset: str = "paper"):
    return _rows_over_seeds(seed_errors("synthetic", over, seeds, methods, cache, preset))


# ----------------------------------------------------------------------------- the sweep

def kitti_candidates(root: str) -> list[tuple[str, dict[str, Any]]]:
    base = {"root": root, "sequences": ["00"], "split": "all"}
    out = []
    for geo, cap in itertools.product((True,), ("64 repeat", "real (mask)")):
        fixed = {"n": 64, "mode": "repeat"} if cap == "64 repeat" else {"n": 256, "mode": "mask"}
        common = {**base, "geometry_only": geo, "fixed_nodes": fixed}
        tag = f"geometry-only, nodes {cap}"
        out.append((f"sensor; {tag}", {**common, "frame": "sensor"}))
        out.append((f"aligned; {tag}", {**common, "frame": "aligned"}))
        for r, t in ((2.0, 0.5), (5.0, 1.0), (10.0, 2.0)):
            out.append((f"aligned + <= {r:g} deg, <= {t:g} m; {tag}",
                        {**common, "frame": "aligned", "perturb": {"rotation_deg": r, "translation_m": t}}))
        for r, t in ((5.0, 1.0),):
            out.append((f"sensor + <= {r:g} deg, <= {t:g} m; {tag}",
                        {**common, "frame": "sensor", "perturb": {"rotation_deg": r, "translation_m": t}}))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.data.calibrate")
    ap.add_argument("--kitti-root", default=str(Path(__file__).resolve().parents[3] / "shared" / "data" / "semantickitti"))
    ap.add_argument("--cache", default=".bench/cache")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--only", choices=["kitti", "street_sim", "synthetic"], action="append")
    ap.add_argument("--json", default=None, help="write every candidate's rows here")
    ap.add_argument("--spread", action="store_true",
                    help="only the chosen paper regimes: each cell's 95 %% bootstrap interval over pairs and its verdict")
    ap.add_argument("--trade-offs", action="store_true",
                    help="the knobs left after --spread, one at a time, with each cell's verdict: G-ICP's regulariser, "
                         "point-to-plane without its fallback and the source's perturbation on the real scans; points per cloud x rotation x G-ICP's "
                         "regulariser on the synthetic set (reports/calibration.md used --seeds 3 for kitti, 10 for synthetic)")
    args = ap.parse_args(argv)
    cache = Path(args.cache)
    if args.spread:
        return spread_main(args.kitti_root, range(args.seeds), cache, set(args.only or ["kitti", "synthetic"]))
    if args.trade_offs:
        return trade_offs_main(args.kitti_root, range(args.seeds), cache, set(args.only or ["kitti", "synthetic"]))
    methods = teachers()
    methods["p2l_icp (Open3D, no fallback)"] = teachers(None)["p2l_icp"]
    seeds = range(args.seeds)
    results = []
    only = set(args.only or ["kitti", "street_sim", "synthetic"])
    t0 = time.perf_counter()
    # the teachers with a correspondence cut-off (a teacher knob, not the data's); at 6 m also with the G-ICP
    # covariance regulariser the paper regime uses on centroids (PAPER_TEACHERS)
    cut_methods = {f"teachers cut-off {c:g} m": teachers(over={"max_correspondence_distance": c}) for c in (2.0, 4.0, 6.0)}
    cut_methods[PAPER_TEACHERS_LABEL] = teachers(over=PAPER_TEACHERS)
    if "kitti" in only:
        for name, over in kitti_candidates(args.kitti_root):
            rows = centroid_rows("kitti_objects", over, seeds, methods, cache)
            results.append({"dataset": "kitti_objects", "candidate": name, "over": over, "rows": rows,
                            "distance": distance(rows, ("1.6", "11.3", "24"))})
            print(json.dumps({"dataset": "kitti_objects", "candidate": name, "distance": results[-1]["distance"],
                              "s": round(time.perf_counter() - t0, 1)}), file=sys.stderr, flush=True)
            if "aligned +" in name:  # the teachers with a correspondence cut-off (a teacher knob, not the data's)
                for label, ms in cut_methods.items():
                    rows = centroid_rows("kitti_objects", over, seeds, ms, cache)
                    results.append({"dataset": "kitti_objects", "candidate": f"{name}; {label}",
                                     "over": over, "rows": rows, "distance": distance(rows, ("1.6", "11.3", "24"))})
    if "street_sim" in only:
        for name, over in sim_candidates():
            rows = centroid_rows("street_sim", over, seeds, methods, cache)
            results.append({"dataset": "street_sim", "candidate": name, "over": over, "rows": rows,
                            "distance": distance(rows, ("1.6", "11.3", "24"))})
            print(json.dumps({"dataset": "street_sim", "candidate": name, "distance": results[-1]["distance"]}),
                  file=sys.stderr, flush=True)
            if "aligned +" in name:
                for label, ms in cut_methods.items():
                    rows = centroid_rows("street_sim", over, seeds, ms, cache)
                    results.append({"dataset": "street_sim", "candidate": f"{name}; {label}",
                                    "over": over, "rows": rows, "distance": distance(rows, ("1.6", "11.3", "24"))})
    if "synthetic" in only:
        for over in synthetic_candidates():
            rows = synthetic_rows(over, seeds, methods, cache)
            results.append({"dataset": "synthetic", "candidate": synthetic_label(over),
                            "over": over, "rows": rows, "distance": distance(rows, ("synthetic",))})
            print(json.dumps({"dataset": "synthetic", "candidate": results[-1]["candidate"],
                              "distance": results[-1]["distance"]}), file=sys.stderr, flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1, default=str))
    for r in results:
        print(format_candidate(r))
    return 0


#: the chosen regimes (section 0 of reports/calibration.md): the real scans' candidate and teacher settings,
#: and the synthetic set's protocol with the plain teachers
PAPER_KITTI_CANDIDATE = "aligned + <= 5 deg, <= 1 m; geometry-only, nodes 64 repeat"


def spread_main(kitti_root: str, seeds: Iterable[int], cache: Path, only: set[str]) -> int:
    seeds = list(seeds)
    errors: dict[str, dict[str, list[dict[str, np.ndarray]]]] = {}
    if "kitti" in only:
        over = dict(kitti_candidates(kitti_root))[PAPER_KITTI_CANDIDATE]
        errors.update(seed_errors("kitti_objects", over, seeds, teachers(over=PAPER_TEACHERS), cache))
    if "synthetic" in only:
        errors.update(seed_errors("synthetic", {"protocol": "paper"}, seeds, teachers(), cache))
    rows = spread(errors)
    print(format_spread(rows))
    print(json.dumps({"spread": rows}))
    return 0


# ----------------------------------------------------------------------------- the trade-offs (--trade-offs)

#: G-ICP's covariance regulariser on the real scans, the rest of the paper regime as chosen
REAL_GICP_EPSILONS = (0.003, 0.005, 0.01, 0.015, 0.02, 0.03, 0.05, 0.1)
#: point-to-plane without the stability fallback on the real scans (the 6 m cut-off kept): normals' neighbours
REAL_P2L_PLAIN_K = (10, 20, 40)
#: the source's perturbation (deg, m) on the real scans, under the chosen teachers (it was chosen under a 2 m cut-off)
REAL_PERTURBATIONS = ((2.0, 0.5), (5.0, 1.0), (7.5, 1.5), (10.0, 2.0), (15.0, 3.0))
#: the synthetic set's protocol (overlap 0.9, translation <= 10 m) over the points per cloud and the rotation
#: range, each with G-ICP at these regularisers (P2P and P2L do not depend on it)
SYNTHETIC_POINTS = (64, 80, 96, 112, 128)
SYNTHETIC_ROTATIONS = (35.0, 40.0)
SYNTHETIC_GICP_EPSILONS = (1e-3, 0.01, 0.1)


def verdict_counts(rows: Iterable[Mapping[str, Any]]) -> dict[str, int]:
    """How many of :func:`spread`'s cells are within, noise and off."""
    out = {"within": 0, "noise": 0, "off": 0}
    for r in rows:
        out[r["verdict"]] += 1
    return out


def trade_off_entry(label: str, rows: list[Mapping[str, Any]]) -> dict[str, Any]:
    """One candidate of a trade-off: its :func:`spread` cells, the mean and worst ``|off|`` and the verdict counts."""
    off = [abs(r["off"]) for r in rows]
    out = {"candidate": label, "distance": (float(np.mean(off)), float(np.max(off))),
           "counts": verdict_counts(rows), "cells": list(rows)}
    if any("paper_in_set_range" in r for r in rows):  # synthetic: new pairs every seed
        out["outside_set_range"] = sum(not r["paper_in_set_range"] for r in rows if "paper_in_set_range" in r)
    return out


def format_trade_offs(entries: list[Mapping[str, Any]]) -> str:
    """A markdown table: a row per candidate, a column per cell (``mean (off, verdict)``)."""
    if not entries:
        return ""
    keys = [(r["teacher"], r["column"], r["metric"]) for r in entries[0]["cells"]]
    head = " | ".join(f"{t} {c} {m.upper()}" for t, c, m in keys)
    sets = "outside_set_range" in entries[0]
    lines = [f"| candidate | distance (mean / worst) | within / noise / off |"
             + (" paper outside one test set's range |" if sets else "") + f" {head} |",
             "|---|---|---|" + ("---|" if sets else "") + "---|" * len(keys)]
    for e in entries:
        cells = {(r["teacher"], r["column"], r["metric"]): r for r in e["cells"]}
        n = e["counts"]
        row = " | ".join(f"{cells[k]['mean']:.3f} ({100 * cells[k]['off']:+.0f} %, {cells[k]['verdict']})" for k in keys)
        lines.append(f"| {e['candidate']} | {e['distance'][0]:.2f} / {e['distance'][1]:.2f} "
                     f"| {n['within']} / {n['noise']} / {n['off']} |" + (f" {e['outside_set_range']} |" if sets else "")
                     + f" {row} |")
    return "\n".join(lines)


def _failures(errors: Mapping[str, Mapping[str, list[dict[str, np.ndarray]]]]) -> list[dict[str, Any]]:
    """Per column and method, over the seeds' pairs pooled: :func:`_summary`'s row and the RRE median."""
    out = []
    for col, per in errors.items():
        for name, seeds in per.items():
            pooled = {k: np.concatenate([s[k] for s in seeds]) for k in ("rte", "rre", "failed")}
            out.append({"column": col, "method": name, **_summary(pooled),
                        "rre_median": float(np.median(pooled["rre"]))})
    return out


def _progress(entry: Mapping[str, Any]) -> None:
    print(json.dumps({"candidate": entry["candidate"], "counts": entry["counts"]}), file=sys.stderr, flush=True)


def trade_offs_main(kitti_root: str, seeds: Iterable[int], cache: Path, only: set[str]) -> int:
    from .synthetic import PROTOCOLS as SYNTHETIC_PROTOCOLS

    seeds = list(seeds)
    report: dict[str, Any] = {}
    if "kitti" in only:
        over = dict(kitti_candidates(kitti_root))[PAPER_KITTI_CANDIDATE]
        chosen = teachers(over=PAPER_TEACHERS)
        entries = []
        for eps in REAL_GICP_EPSILONS:
            g = teachers(over={**PAPER_TEACHERS, "gicp_epsilon": eps})["g_icp"]
            rows = spread(seed_errors("kitti_objects", over, seeds, {"g_icp": g}, cache))
            entries.append(trade_off_entry(f"G-ICP epsilon {eps:g}", rows))
            _progress(entries[-1])
        print("Real scans, G-ICP's regulariser (cut-off 6 m; P2P and P2L do not depend on it):\n")
        print(format_trade_offs(entries) + "\n")
        plain = {f"p2l_icp without the fallback, k {k}": teachers(None, over={**PAPER_TEACHERS, "k_normals": k})["p2l_icp"]
                 for k in REAL_P2L_PLAIN_K}
        plain["p2l_icp (the fallback, chosen)"] = chosen["p2l_icp"]
        fails = _failures(seed_errors("kitti_objects", over, seeds, plain, cache))
        print("Real scans, point-to-plane with the 6 m cut-off, with and without the stability fallback:\n")
        print("| band | method | failed / pairs | RTE mean (median) m | RRE mean (median) deg |\n|---|---|---|---|---|")
        for f in fails:
            print(f"| {f['column']} | {f['method']} | {f['failed']} / {f['pairs']} | {f['rte']:.3f} ({f['rte_median']:.3f}) "
                  f"| {f['rre']:.3f} ({f['rre_median']:.3f}) |")
        print()
        report["kitti_gicp_epsilon"], report["kitti_p2l_plain"] = entries, fails
        perturbed = []
        for r, t in REAL_PERTURBATIONS:
            o = {**over, "perturb": {"rotation_deg": r, "translation_m": t}}
            rows = spread(seed_errors("kitti_objects", o, seeds, chosen, cache))
            perturbed.append(trade_off_entry(f"<= {r:g} deg, <= {t:g} m", rows))
            _progress(perturbed[-1])
        print("Real scans, the source's perturbation under the chosen teachers (cut-off 6 m, G-ICP epsilon 0.1):\n")
        print(format_trade_offs(perturbed) + "\n")
        report["kitti_perturbation"] = perturbed
    if "synthetic" in only:
        ms = {m: t for m, t in teachers().items() if m != "g_icp"}
        for eps in SYNTHETIC_GICP_EPSILONS:
            ms[f"g_icp@{eps:g}"] = teachers(over={"gicp_epsilon": eps})["g_icp"]
        entries = []
        for n, rot in itertools.product(SYNTHETIC_POINTS, SYNTHETIC_ROTATIONS):
            over = {**SYNTHETIC_PROTOCOLS["paper"], "rotation_max_deg": rot, "num_points": n}  # translation: the default 10 m
            err = seed_errors("synthetic", over, seeds, ms, cache)["synthetic"]
            for eps in SYNTHETIC_GICP_EPSILONS:
                sub = {"synthetic": {"p2p_icp": err["p2p_icp"], "p2l_icp": err["p2l_icp"], "g_icp": err[f"g_icp@{eps:g}"]}}
                entries.append(trade_off_entry(f"{n} points, rotation <= {rot:g} deg, G-ICP epsilon {eps:g}", spread(sub)))
                _progress(entries[-1])
        print("Synthetic (overlap 0.9, translation <= 10 m):\n")
        print(format_trade_offs(entries) + "\n")
        report["synthetic"] = entries
    print(json.dumps({"trade_offs": report}))
    return 0


def synthetic_candidates() -> list[dict[str, float]]:
    """Rotation x translation x target noise, then partial overlap (random plane crops) at
    the rotations near the paper's row."""
    out = [{"rotation_max_deg": r, "translation_max_m": t, "noise_std_m": n}
           for r, t, n in itertools.product((30.0, 45.0, 60.0, 90.0), (1.0, 10.0), (0.0, 0.5, 1.0))]
    out += [{"rotation_max_deg": r, "translation_max_m": 10.0, "overlap": o}
            for r, o in itertools.product((30.0, 35.0, 40.0, 45.0), (0.95, 0.9, 0.85))]
    out += [{"rotation_max_deg": 35.0, "translation_max_m": 10.0, "overlap": 0.9, "noise_std_m": 0.5}]
    return out


def synthetic_label(over: Mapping[str, float]) -> str:
    out = f"rotation <= {over['rotation_max_deg']:g} deg, translation <= {over['translation_max_m']:g} m"
    if "overlap" in over:
        out += f", overlap {over['overlap']:g}"
    if "noise_std_m" in over:
        out += f", noise {over['noise_std_m']:g} m"
    return out


def sim_candidates() -> list[tuple[str, dict[str, Any]]]:
    out = []
    for cap in ("64 repeat",):
        fixed = {"n": 64, "mode": "repeat"}
        common = {"fixed_nodes": fixed, "sizes": {"train": 1, "val": 1, "test": 128}}  # only test pairs are scored
        out.append(("sensor", {**common, "frame": "sensor"}))
        out.append(("aligned", {**common, "frame": "aligned"}))
        for r, t in ((2.0, 0.5), (5.0, 1.0), (10.0, 2.0)):
            out.append((f"aligned + <= {r:g} deg, <= {t:g} m", {**common, "frame": "aligned",
                                                               "perturb": {"rotation_deg": r, "translation_m": t}}))
    return out


def format_candidate(r: Mapping[str, Any]) -> str:
    cells = []
    for c, per in r["rows"].items():
        cells.append(f"{c}: " + ", ".join(f"{t} {v['rte']:.3f}/{v['rre']:.3f} (fail {v['failed']})" for t, v in per.items()))
    return f"{r['dataset']} | {r['candidate']} | distance {r['distance'][0]:.3f} worst {r['distance'][1]:.3f} | " + " ; ".join(cells)


if __name__ == "__main__":
    raise SystemExit(main())
