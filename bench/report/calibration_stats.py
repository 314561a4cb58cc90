"""The calibration's arithmetic (pure: arrays in, rows and Markdown out): the paper's Table I teacher rows, each cell's
mean with its bootstrap interval over pairs and its verdict, and a row's distance to the paper's numbers.

A cell's input is one ``{"rte": (P,), "rre": (P,), "failed": (P,)}`` per seed: on a centroid dataset the same pairs
in the same order every seed (the perturbations and node subsamples change with the seed), on the synthetic set new
pairs every seed.
"""
from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

#: the paper's Table I teacher rows: (RTE m, RRE deg) per column
PAPER: dict[str, dict[str, tuple[float, float]]] = {
    "p2p_icp": {"synthetic": (0.859, 1.654), "1.6": (0.402, 0.800), "11.3": (1.003, 2.007), "24": (0.934, 1.912)},
    "p2l_icp": {"synthetic": (0.986, 2.092), "1.6": (0.446, 0.993), "11.3": (1.147, 2.043), "24": (1.032, 2.050)},
    "g_icp": {"synthetic": (0.901, 2.063), "1.6": (0.518, 1.232), "11.3": (1.022, 2.168), "24": (0.944, 1.981)},
}
TEACHERS = tuple(PAPER)
#: a cell is "within" when its mean is within this fraction of the paper's
TOL = 0.3

Errors = Mapping[str, Mapping[str, Sequence[Mapping[str, np.ndarray]]]]


def bootstrap_mean_ci(values: np.ndarray, n: int = 4000, level: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``values (P, S)`` over its rows: a row is one pair
    (its errors under S seeds), resampled whole, since a pair's seeds are not independent samples."""
    values = np.asarray(values, float).reshape(len(values), -1)
    rng = np.random.default_rng(seed)
    means = values[rng.integers(0, len(values), (n, len(values)))].mean(axis=(1, 2))
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def spread(errors: Errors, tol: float = TOL) -> list[dict[str, Any]]:
    """Per cell (``errors[column][teacher]``, teachers of :data:`PAPER` only): our mean, its 95 % bootstrap interval
    over pairs, the paper's value and a verdict: ``within`` (the mean is within ``tol``), ``noise`` (not, but the
    interval reaches the band ``paper * (1 +- tol)``: this sample cannot tell) or ``off`` (the whole interval misses
    it). On the synthetic set (new pairs every seed) also where one test set's mean lands (``set_lo``, ``set_hi``)."""
    out = []
    for col, per in errors.items():
        for t, seeds in per.items():
            if t not in PAPER:
                continue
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


def pooled(seeds: Sequence[Mapping[str, np.ndarray]]) -> dict[str, Any]:
    """One cell over its seeds' pairs pooled: means, medians, failed pairs and pairs."""
    p = {k: np.concatenate([s[k] for s in seeds]) for k in ("rte", "rre", "failed")}
    return {"rte": float(p["rte"].mean()), "rre": float(p["rre"].mean()), "rte_median": float(np.median(p["rte"])),
            "rre_median": float(np.median(p["rre"])), "failed": int(p["failed"].sum()), "pairs": len(p["rte"])}


def verdict_counts(rows: Iterable[Mapping[str, Any]]) -> dict[str, int]:
    """How many of :func:`spread`'s cells are within, noise and off."""
    out = {"within": 0, "noise": 0, "off": 0}
    for r in rows:
        out[r["verdict"]] += 1
    return out


def entry(label: Sequence[str], rows: list[Mapping[str, Any]]) -> dict[str, Any]:
    """One row of a comparison: its :func:`spread` cells, the mean and worst ``|off|`` (its distance to the paper's
    rows) and the verdict counts; ``label`` its leading columns."""
    off = [abs(r["off"]) for r in rows]
    out = {"label": list(label), "distance": (float(np.mean(off)), float(np.max(off))) if off else (math.nan, math.nan),
           "counts": verdict_counts(rows), "cells": list(rows)}
    if any("paper_in_set_range" in r for r in rows):  # synthetic: new pairs every seed
        out["outside_set_range"] = sum(not r["paper_in_set_range"] for r in rows if "paper_in_set_range" in r)
    return out


def format_entries(entries: list[Mapping[str, Any]], head: Sequence[str]) -> str:
    """A Markdown table: a row per entry (``head`` names its label columns), a column per cell of any entry
    (``mean (off, verdict)``; empty where the entry lacks it)."""
    if not entries:
        return ""
    keys = sorted({(r["teacher"], r["column"], r["metric"]) for e in entries for r in e["cells"]},
                  key=lambda k: (_column_order(k[1]), TEACHERS.index(k[0]), k[2] != "rte"))
    sets = any("outside_set_range" in e for e in entries)
    cols = [*head, "distance (mean / worst)", "within / noise / off",
            *(["paper outside one test set's range"] if sets else []), *(f"{t} {c} {m.upper()}" for t, c, m in keys)]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for e in entries:
        cells = {(r["teacher"], r["column"], r["metric"]): r for r in e["cells"]}
        n = e["counts"]
        row = [*e["label"], f"{e['distance'][0]:.2f} / {e['distance'][1]:.2f}",
               f"{n['within']} / {n['noise']} / {n['off']}", *([str(e.get("outside_set_range", ""))] if sets else [])]
        row += [f"{cells[k]['mean']:.3f} ({100 * cells[k]['off']:+.0f} %, {cells[k]['verdict']})" if k in cells else ""
                for k in keys]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def _column_order(column: str) -> float:
    """Distance bands by distance, the synthetic set first."""
    try:
        return float(column)
    except ValueError:
        return -1.0


def format_spread(rows: list[Mapping[str, Any]]) -> str:
    """:func:`spread`'s cells as a Markdown table, each with its interval."""
    lines = ["| column | teacher | metric | ours (95 % interval) | paper | off | verdict | one test set's 95 % range |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        rng = (f"{r['set_lo']:.3f}-{r['set_hi']:.3f} (paper {'inside' if r['paper_in_set_range'] else 'outside'})"
               if "set_lo" in r else "(the same pairs every seed)")
        lines.append(f"| {r['column']} | {r['teacher']} | {r['metric'].upper()} | {r['mean']:.3f} ({r['lo']:.3f}-{r['hi']:.3f}) "
                     f"| {r['paper']:.3f} | {100 * r['off']:+.0f} % | {r['verdict']} | {rng} |")
    return "\n".join(lines)
