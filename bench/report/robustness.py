"""Robustness figures from the logged per-pair results (``pairs.csv`` of every cell):
registration recall against the initial rotation angle (pairs binned by angle) and against
the point noise std (one dataset setting per noise level, ``experiment=robustness``).

A pair's initial rotation angle is the identity floor's RRE^GT on it (the identity leaves the
source where it is, so its rotation error is the ground-truth angle), read from the identity
cell of the same suite. RR is the paper's protocol (RTE < 2 m and RRE < 0.6 deg) over the pairs
of each bin; where several seeds ran, the mean over seeds with the sample std as error bars.
"""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from .. import metrics as M
from ..cache import atomic_write_bytes

#: rotation bins (deg): [0, 30), [30, 60), ..., [150, 180]
ROTATION_BINS = (0.0, 30.0, 60.0, 90.0, 120.0, 150.0, 180.0)
#: the rotation figure is drawn for a dataset whose pairs reach this initial angle
ROTATION_SPAN_DEG = 90.0
#: the noise figure counts pairs up to this initial angle (the default synthetic set's range)
NOISE_MAX_ANGLE_DEG = 45.0
NOISE_KEY = "noise_std_m"
PROTOCOL = "paper"


class PairCache:
    """``pairs.csv`` of each cell run, downloaded once."""

    def __init__(self, tracker):
        self.tracker, self.tables = tracker, {}

    def __call__(self, run_id: str):
        if run_id not in self.tables:
            try:
                self.tables[run_id] = self.tracker.load_table(run_id, "pairs.csv")
            except Exception:  # noqa: BLE001 - a cell without its table is left out of the figure
                self.tables[run_id] = None
        return self.tables[run_id]


def _cells(row: dict[str, Any]) -> list[tuple[str, str]]:
    """(suite id, run id) of every seed behind a row."""
    return list(zip(row.get("suites") or [row.get("suite", "")] * len(row.get("run_ids", [])),
                    row.get("run_ids", [row.get("run_id")])))


def angles(pairs: PairCache, rows: list[dict[str, Any]], dataset: str) -> dict[str, dict[str, float]]:
    """suite id -> {pair id: initial rotation angle (deg)}, from the identity cells of ``dataset``."""
    out: dict[str, dict[str, float]] = {}
    for r in rows:
        if r["method"] != "identity" or r["dataset"] != dataset or r["status"] != "FINISHED":
            continue
        for suite, rid in _cells(r):
            t = pairs(rid)
            if t is not None and "gt/rre_deg" in t:
                out[suite] = dict(zip(t["id"].astype(str), t["gt/rre_deg"].astype(float)))
    return out


def recall(t, angle: dict[str, float] | None, lo: float, hi: float, last: bool) -> float:
    """RR (%) of the pairs of table ``t`` whose initial angle is in ``[lo, hi)`` (``[lo, hi]`` if ``last``);
    every pair when ``angle`` is None. NaN where no pair falls in the bin."""
    rte, rre = t["gt/rte_m"].to_numpy(float), t["gt/rre_deg"].to_numpy(float)
    ok = t["ok"].astype(str).str.lower().isin(["true", "1"]).to_numpy()
    reg = M.registered(rte, rre, ok, M.RR_PROTOCOLS[PROTOCOL])
    if angle is None:
        sel = np.ones(len(t), dtype=bool)
    else:
        a = np.array([angle.get(str(i), np.nan) for i in t["id"]], dtype=float)
        sel = (a >= lo) & ((a <= hi) if last else (a < hi))
    return 100.0 * float(reg[sel].mean()) if sel.any() else float("nan")


def _over_seeds(values: list[float]) -> tuple[float, float]:
    vals = [v for v in values if math.isfinite(v)]
    if not vals:
        return float("nan"), float("nan")
    mean = sum(vals) / len(vals)
    std = math.sqrt(sum((v - mean) ** 2 for v in vals) / (len(vals) - 1)) if len(vals) > 1 else float("nan")
    return mean, std


def rotation_curves(pairs: PairCache, rows: list[dict[str, Any]], dataset: str) -> dict[str, list[tuple[float, float]]]:
    """method -> [(RR mean, std) per rotation bin] on ``dataset``; {} when it is not a rotation sweep."""
    ang = angles(pairs, rows, dataset)
    if not ang or max(max(a.values(), default=0.0) for a in ang.values()) < ROTATION_SPAN_DEG:
        return {}
    out: dict[str, list[tuple[float, float]]] = {}
    for r in rows:
        if r["dataset"] != dataset or r["status"] != "FINISHED":
            continue
        per_bin = []
        for b, (lo, hi) in enumerate(zip(ROTATION_BINS[:-1], ROTATION_BINS[1:])):
            vals = []
            for suite, rid in _cells(r):
                t = pairs(rid)
                if t is not None and suite in ang:
                    vals.append(recall(t, ang[suite], lo, hi, b == len(ROTATION_BINS) - 2))
            per_bin.append(_over_seeds(vals))
        out[r["method"]] = per_bin
    return out


def noise_sweeps(rows: list[dict[str, Any]]) -> dict[str, list[tuple[float, str]]]:
    """title -> [(noise std, dataset label), ...]: the labels of one dataset whose settings differ
    in ``noise_std_m`` only, at two or more levels (title: the dataset name, with the other
    settings where there are several groups)."""
    groups: dict[tuple[str, tuple], dict[float, str]] = {}
    for r in rows:
        setting = dict(r.get("data_setting") or {})
        if NOISE_KEY not in setting:
            continue
        try:
            level = float(setting.pop(NOISE_KEY))
        except ValueError:
            continue
        groups.setdefault((r["dataset_name"], tuple(sorted(setting.items()))), {})[level] = r["dataset"]
    groups = {k: v for k, v in groups.items() if len(v) >= 2}
    names = [name for name, _ in groups]
    out = {}
    for (name, rest), levels in groups.items():
        title = name if names.count(name) == 1 else f"{name}[" + ", ".join(f"{k}={v}" for k, v in rest) + "]"
        out[title] = sorted(levels.items())
    return out


def noise_curves(pairs: PairCache, rows: list[dict[str, Any]], levels: list[tuple[float, str]]
                 ) -> tuple[dict[str, list[tuple[float, float]]], bool]:
    """method -> [(RR mean, std) per noise level], and whether only pairs up to
    ``NOISE_MAX_ANGLE_DEG`` were counted (when the identity cells give the angles)."""
    angs = {label: angles(pairs, rows, label) for _, label in levels}
    by_angle = all(angs.values())
    out: dict[str, list[tuple[float, float]]] = {}
    methods = list(dict.fromkeys(r["method"] for r in rows if r["dataset"] in {lab for _, lab in levels}))
    for m in methods:
        curve = []
        for _, label in levels:
            r = next((x for x in rows if x["method"] == m and x["dataset"] == label and x["status"] == "FINISHED"), None)
            vals = []
            for suite, rid in (_cells(r) if r is not None else []):
                t = pairs(rid)
                if t is None:
                    continue
                ang = angs[label].get(suite) if by_angle else None
                if by_angle and ang is None:
                    continue
                vals.append(recall(t, ang, 0.0, NOISE_MAX_ANGLE_DEG, True))
            curve.append(_over_seeds(vals))
        out[m] = curve
    return out, by_angle


def plot(x: list[float], curves: dict[str, list[tuple[float, float]]], xlabel: str, title: str, path: Path,
         xticks: list[float] | None = None, xticklabels: list[str] | None = None) -> Path:
    """RR against ``x``: linear axes, one line per method, error bars where seeds give a std.
    A method with no value at a point has a gap there, never a made-up one."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    markers = "os^vD<>ph*"
    for i, (m, pts) in enumerate(curves.items()):
        y = np.array([p[0] for p in pts], dtype=float)
        e = np.array([p[1] for p in pts], dtype=float)
        ax.errorbar(x, y, yerr=np.where(np.isfinite(e), e, 0.0), label=m, marker=markers[i % len(markers)],
                    capsize=3 if np.isfinite(e).any() else 0, linewidth=1.4, markersize=5)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("RR$^{GT}$ (%): RTE < 2 m and RRE < 0.6 deg")
    ax.set_ylim(-3, 103)
    if xticks is not None:
        ax.set_xticks(xticks)
        ax.set_xticklabels(xticklabels or [f"{v:g}" for v in xticks], fontsize=8)
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.]+", "_", text).strip("_")


def figures(tracker, rows: list[dict[str, Any]], out: Path, methods: list[str] | None = None) -> list[dict[str, Any]]:
    """Every robustness figure the rows support: ``[{"path", "title", "caption", "rows", "stat"}]``;
    lines in the order of ``methods``."""
    rank = {m: i for i, m in enumerate(methods or [])}
    rows = sorted(rows, key=lambda r: (rank.get(r["method"], 10**6), r["method"]))
    pairs = PairCache(tracker)
    made: list[dict[str, Any]] = []
    labels = list(dict.fromkeys(r["dataset"] for r in rows))
    centres = [(lo + hi) / 2 for lo, hi in zip(ROTATION_BINS[:-1], ROTATION_BINS[1:])]
    ticks = [f"{lo:g}-{hi:g}" for lo, hi in zip(ROTATION_BINS[:-1], ROTATION_BINS[1:])]
    rot_labels = [lab for lab in labels if rotation_curves(pairs, [r for r in rows if r["method"] == "identity"], lab)]
    for lab in rot_labels:
        curves = rotation_curves(pairs, rows, lab)
        name = "rr_vs_rotation.png" if len(rot_labels) == 1 else f"rr_vs_rotation_{slug(lab)}.png"
        path = plot(centres, curves, "initial rotation angle (deg), bins of 30 deg", f"RR against the initial rotation "
                    f"angle on {lab}", out / name, centres, ticks)
        made.append({"path": path, "title": f"RR against the initial rotation angle: {lab}", "rows": [
            r for r in rows if r["dataset"] == lab and r["status"] == "FINISHED"],
            "stat": "RR (%) over the test pairs of each rotation bin (paper protocol); a pair's angle is the identity "
                    "floor's RRE^GT on it",
            "caption": f"Registration recall (paper protocol: RTE < 2 m and RRE < 0.6 deg) of the test pairs of {lab} "
                       f"binned by their initial rotation angle ({', '.join(ticks)} deg), one line per method."})
    for name, levels in noise_sweeps(rows).items():
        curves, by_angle = noise_curves(pairs, rows, levels)
        x = [lv for lv, _ in levels]
        which = (f"pairs with an initial angle up to {NOISE_MAX_ANGLE_DEG:g} deg" if by_angle
                 else "all test pairs (no identity cell gives the pairs' angles)")
        path = plot(x, curves, "point noise std (m)", f"RR against the point noise on {name} ({which})",
                    out / f"rr_vs_noise_{slug(name)}.png", x)
        made.append({"path": path, "title": f"RR against the point noise: {name}", "rows": [
            r for r in rows if r["dataset"] in {lab for _, lab in levels} and r["status"] == "FINISHED"],
            "stat": f"RR (%) over {which} of each noise level (paper protocol)",
            "caption": f"Registration recall (paper protocol) on {name} against the std of the Gaussian point noise "
                       f"({', '.join(f'{v:g}' for v in x)} m), counting {which}; one line per method."})
    return made
