"""Figures of many runs: box plots of several series (the ablation figures: processors,
teacher-forcing probability, hint configurations) and the per-step MSE^t box plots and curves of a
suite. The per-pair RTE/RRE distributions and recall curves are :mod:`bench.report.distributions`';
the qualitative step-by-step figure is :mod:`bench.report.trajectory`'s.

Linear axes for the boxes; values far outside the axis are clipped to its edge and marked, never
allowed to stretch it. PNGs are written atomically (:func:`bench.cache.atomic_write_bytes`).
"""
from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from ..cache import atomic_write_bytes

#: what marks a value drawn at an axis' edge
CLIP_COLOR = "crimson"


def save_png(fig, path: Path) -> Path:
    """Write ``fig`` as a PNG at ``path`` (atomically) and close it."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=120)
    finally:
        plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())



def wrapped(text: str, width_in: float, fontsize: float = 9.0) -> str:
    """``text`` with each of its lines wrapped to fit ``width_in`` inches at ``fontsize`` points (a title that
    would run past the figure's edges, where savefig clips it)."""
    import textwrap

    chars = max(20, int(width_in * 72 / (0.6 * fontsize)))
    return "\n".join(textwrap.fill(line, chars) for line in text.split("\n"))


def draw_boxes(ax, series: list[tuple[str, np.ndarray]]) -> list[dict[str, Any]]:
    """Box plots of finite ``(label, values)`` series on ``ax`` (1.5 IQR whiskers, :func:`step_boxes`), the axis
    ending just past the whiskers: outliers beyond it are drawn at its edge as triangles with their count.
    Returns the boxes' statistics."""
    stats, top = step_boxes(series)
    low = min(s["whislo"] for s in stats)
    bottom = 0.0 if low >= 0 else 1.15 * low
    ax.bxp([{k: (np.clip(v, bottom, top) if k == "fliers" else v) for k, v in s.items()} for s in stats],
           showfliers=True, flierprops={"marker": "o", "markersize": 3, "alpha": 0.5})
    for i, s in enumerate(stats, start=1):
        for n, y, marker, dy in ((int((s["fliers"] > top).sum()), top, "^", -10),
                                 (int((s["fliers"] < bottom).sum()), bottom, "v", 4)):
            if n:
                ax.plot([i], [y], marker=marker, color=CLIP_COLOR, markersize=7, clip_on=False, zorder=5)
                ax.annotate(f"+{n} {'>' if marker == '^' else '<'} {y:.3g}", (i, y), textcoords="offset points",
                            xytext=(7, dy), fontsize=7, color=CLIP_COLOR)
    ax.set_ylim(bottom, top)
    ax.set_xticks(range(1, len(series) + 1))
    ax.grid(axis="y", alpha=0.3)
    return stats


def box_groups_figure(series: list[tuple[str, np.ndarray]], title: str,
                      ylabel: str = "MSE$^t$ per step (m$^2$)"):
    """The matplotlib figure of :func:`plot_box_groups` (the caller closes it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kept = []
    for label, v in series:
        v = np.asarray(v, dtype=float).ravel()
        if np.isfinite(v).any():
            kept.append((label, v[np.isfinite(v)]))
    if not kept:
        names = ", ".join(repr(label) for label, _ in series) or "none given"
        raise ValueError(f"plot_box_groups {title!r}: no series has a finite value ({names})")
    width = max(6.5, 1.4 * len(kept))
    fig, ax = plt.subplots(figsize=(width, 5.0))
    stats = draw_boxes(ax, kept)
    ax.set_xticklabels([f"{s['label']}\nmedian {s['med']:.3g}\nIQR {s['q3'] - s['q1']:.3g}\n"
                        f"{len(s['fliers'])} outlier{'' if len(s['fliers']) == 1 else 's'}" for s in stats], fontsize=7)
    ax.set_ylabel(ylabel)
    ax.set_title(wrapped(f"{title}\n(box: IQR, line: median, whiskers: 1.5 IQR;\n\u25b2: outliers beyond the axis, "
                         "drawn at its edge, with their count)", width - 1.0), fontsize=9)
    fig.tight_layout()
    return fig


def plot_box_groups(series: list[tuple[str, np.ndarray]], path: Path, title: str,
                    ylabel: str = "MSE$^t$ per step (m$^2$)") -> Path:
    """Box plots of several ``(label, values)`` series (1.5 IQR whiskers, :func:`step_boxes`),
    each with its median, IQR and outlier count underneath; outliers beyond the axis are drawn at
    its edge as triangles with their count. Series with no finite value are skipped; none left is
    a ValueError. Writes a PNG at ``path``."""
    return save_png(box_groups_figure(series, title, ylabel), Path(path))


# ----------------------------------------------------------------------------- per-step MSE^t box plots

STEP_MSE_CAPTION = ("Per-step MSE^t of each model step against the teacher's, per method and dataset: box = IQR, line = "
                    "median, whiskers = 1.5 IQR. The axis stops just above the highest whisker; outliers beyond it are "
                    "drawn at its top edge as triangles, with their count.")


def step_boxes(series: list[tuple[str, Any]]) -> tuple[list[dict[str, Any]], float]:
    """Box statistics (1.5 IQR whiskers) of each series, and the axis top: 1.15 x the highest
    upper whisker (the outliers above it are clipped to it and counted, not drawn to scale)."""
    stats = []
    for label, v in series:
        v = np.asarray(v, dtype=float)
        v = v[np.isfinite(v)]
        q1, med, q3 = np.percentile(v, [25, 50, 75])
        iqr = q3 - q1
        lo_f, hi_f = q1 - 1.5 * iqr, q3 + 1.5 * iqr
        inside = v[(v >= lo_f) & (v <= hi_f)]
        stats.append({"label": label, "q1": q1, "med": med, "q3": q3, "whislo": float(inside.min()),
                      "whishi": float(inside.max()), "fliers": v[(v < lo_f) | (v > hi_f)]})
    top = max(s["whishi"] for s in stats) if stats else 1.0
    top = 1.15 * top if top > 0 else 1.0
    return stats, top


def step_values(tracker, row: dict[str, Any]) -> np.ndarray:
    """Every logged per-step MSE^t of a cell (artifact ``step_mse.txt`` of each of its seeds' runs)."""
    parts = []
    for rid in row.get("run_ids", [row["run_id"]]):
        text = tracker.load_text(rid, "step_mse.txt")
        if text and text.strip():
            parts.append(np.loadtxt(io.StringIO(text), ndmin=1))
    return np.concatenate(parts) if parts else np.zeros(0)


def plot_step_mse(tracker, rows: list[dict[str, Any]], path: Path) -> tuple[Path | None, list[dict[str, Any]]]:
    """Box plots of the per-step MSE^t (artifact ``step_mse.txt``), one per method and dataset (every
    seed's steps pooled); outliers clipped at the axis top and marked. Returns the path (None: no
    model logged steps) and the rows drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series, drawn = [], []
    for r in rows:
        if r["status"] != "FINISHED" or "step/mse_median" not in r:
            continue
        vals = step_values(tracker, r)
        if np.isfinite(vals).any():
            series.append((f"{r['method']}\n{r['dataset']}", vals))
            drawn.append(r)
    if not series:
        return None, []
    fig, ax = plt.subplots(figsize=(max(7, 1.1 * len(series)), 4.5))
    draw_boxes(ax, series)
    ax.set_xticklabels([s for s, _ in series], rotation=45, ha="right", fontsize=7)
    ax.set_ylabel("MSE$^t$ per step (m$^2$)")
    ax.set_title("Per-step error against the teacher\n(box: IQR, whiskers: 1.5 IQR, "
                 "\u25b2: outliers above the axis, with their count)", fontsize=9)
    fig.tight_layout()
    return save_png(fig, path), drawn


STEP_CURVE_CAPTION = ("The MSE^t curve: at each model step, the mean over test pairs of the squared error of the predicted "
                      "moved source against the teacher's (top, log axis), and the fraction of targets matched to the "
                      "teacher's source at that step (bottom), one line per method; the line is the mean over seeds, "
                      "the band their range. A step only counts the pairs whose model and teacher both reach it: the "
                      "last panel says how many do, so a late step's mean over the few long (hard) pairs is not read as "
                      "the whole test set's.")


def step_curves(tracker, row: dict[str, Any]) -> list[Any]:
    """Each seed's logged MSE^t curve of a cell (artifact ``step_mse_curve.csv``; frames with ``step``,
    ``mean``, and ``corr_acc`` where logged)."""
    out = []
    for rid in row.get("run_ids", [row["run_id"]]):
        try:
            out.append(tracker.load_table(rid, "step_mse_curve.csv"))
        except Exception:  # noqa: BLE001 - a run from before the curve was logged
            continue
    return out


def _seed_band(frames: list[Any], column: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Steps, mean, min and max over seeds of one curve column (a seed that stops early leaves the later steps to
    the others)."""
    T = max(int(f["step"].max()) for f in frames)
    vals = np.full((len(frames), T), np.nan)
    for i, f in enumerate(frames):
        if column in f:
            vals[i, f["step"].to_numpy(int) - 1] = f[column].to_numpy(float)
    keep = np.isfinite(vals).any(0)
    v = vals[:, keep]
    return np.arange(1, T + 1)[keep], np.nanmean(v, 0), np.nanmin(v, 0), np.nanmax(v, 0)


def plot_step_curves(tracker, rows: list[dict[str, Any]], path: Path) -> tuple[Path | None, list[dict[str, Any]]]:
    """The MSE^t curves (:data:`STEP_CURVE_CAPTION`): one column per dataset, the error on top and the
    correspondence accuracy below (that row only where some cell logged it). Returns the path (None: no cell
    logged a curve) and the rows drawn."""
    import warnings

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves: dict[str, list[tuple[str, list[Any]]]] = {}
    drawn = []
    for r in rows:
        if r["status"] != "FINISHED" or "step/mse_median" not in r:
            continue
        frames = [f for f in step_curves(tracker, r) if len(f)]
        if frames:
            curves.setdefault(r["dataset"], []).append((r["method"], frames))
            drawn.append(r)
    if not curves:
        return None, []
    with_acc = any("corr_acc" in f for cells in curves.values() for _, fs in cells for f in fs)
    with_pairs = any("pairs" in f for cells in curves.values() for _, fs in cells for f in fs)
    rows_of = ["mean"] + (["corr_acc"] if with_acc else []) + (["pairs"] if with_pairs else [])
    ratios = [3.0 if c != "pairs" else 1.4 for c in rows_of]
    nrow, ncol = len(rows_of), len(curves)
    fig, axes = plt.subplots(nrow, ncol, figsize=(max(5.0, 4.6 * ncol), 1.15 * sum(ratios)), squeeze=False,
                             gridspec_kw={"height_ratios": ratios}, sharex="col")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    methods = list(dict.fromkeys(m for cells in curves.values() for m, _ in cells))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a step no seed reached: an all-NaN column
        for j, (dataset, cells) in enumerate(curves.items()):
            for method, frames in cells:
                c = colours[methods.index(method) % len(colours)]
                panels = [(column, axes[i, j]) for i, column in enumerate(rows_of)]
                for column, ax in panels:
                    if not any(column in f for f in frames):
                        continue
                    t, mean, lo, hi = _seed_band(frames, column)
                    ax.plot(t, mean, marker="o", markersize=3, color=c, label=method)
                    if len(frames) > 1:
                        ax.fill_between(t, lo, hi, color=c, alpha=0.18, linewidth=0)
            axes[0, j].set_title(dataset, fontsize=9)
            axes[0, j].set_yscale("log")
            axes[0, j].set_ylabel("MSE$^t$ (m$^2$)")
            axes[-1, j].set_xlabel("model step")
            if with_acc:
                axes[rows_of.index("corr_acc"), j].set_ylabel("correspondences as the teacher's")
                axes[rows_of.index("corr_acc"), j].set_ylim(0, 1.02)
            if with_pairs:
                axes[-1, j].set_ylabel("pairs reaching\nthe step", fontsize=8)
                axes[-1, j].set_ylim(bottom=0)
            for ax in axes[:, j]:
                ax.grid(alpha=0.3)
    axes[0, -1].legend(fontsize=7, loc="best")
    fig.tight_layout()
    return save_png(fig, path), drawn
