"""The paper's qualitative figure of intermediate steps (``fig:intermediate``: a teacher ICP on
top, its NAR model below, step by step, for one test pair) from a cell's ``trajectory.json``.
Linear axes; moved points far outside the axis are drawn at its edge and marked, never allowed to
stretch it.

``trajectory.json``::

    {"pair", "index", "dataset", "method", "teacher" (or null), "direction",
     "src": [[x, y, z]] * N, "tgt": [[x, y, z]] * M, "T_gt": 4x4 (source -> target),
     "model": {"trace": [[[x, y, z]] * N] * T, "T": 4x4, "steps": T},
     "teacher_run": {"trace", "T", "steps"} or null}

``trace[k]`` is the source moved by step ``k + 1``; the initial panel (step 0) is ``src``
itself (a trace that repeats the initial source in front is recognised and that entry dropped).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .figures import CLIP_COLOR, save_png

#: trajectory keys that must be present (``teacher`` and ``teacher_run`` may be missing or null)
REQUIRED_KEYS = ("pair", "dataset", "method", "src", "tgt", "T_gt", "model")
TARGET_COLOR, SOURCE_COLOR, LINE_COLOR = "tab:blue", "tab:orange", "0.45"


@dataclass
class Row:
    """One row of the trajectory figure: ``positions[k]`` is the source after step ``k``
    (``positions[0]``: the initial source), ``(steps + 1, N, 3)``."""

    label: str
    name: str
    positions: np.ndarray

    @property
    def steps(self) -> int:
        return len(self.positions) - 1


@dataclass
class Trajectory:
    """A checked ``trajectory.json``: points as arrays, one :class:`Row` per run (teacher first)."""

    pair: str
    dataset: str
    method: str
    teacher: str | None
    src: np.ndarray
    tgt: np.ndarray
    T_gt: np.ndarray
    rows: list[Row]

    @property
    def gt_moved(self) -> np.ndarray:
        """The source moved by the ground truth, ``(N, 3)``."""
        return self.src @ self.T_gt[:3, :3].T + self.T_gt[:3, 3]


def _array(value: Any, key: str) -> np.ndarray:
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"trajectory: {key} is not a numeric array ({e})") from None


def _points(value: Any, key: str) -> np.ndarray:
    a = _array(value, key)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) == 0:
        raise ValueError(f"trajectory: {key} must be a non-empty list of [x, y, z] points, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"trajectory: {key} has non-finite coordinates")
    return a


def _transform(value: Any, key: str) -> np.ndarray:
    a = _array(value, key)
    if a.shape != (4, 4) or not np.isfinite(a).all():
        raise ValueError(f"trajectory: {key} must be a finite 4x4 matrix, got shape {a.shape}")
    return a


def _run(run: Any, key: str, src: np.ndarray) -> np.ndarray:
    """The positions ``(steps + 1, N, 3)`` of one run: ``src``, then its trace up to ``steps``."""
    if not isinstance(run, dict):
        raise ValueError(f"trajectory: {key} must be an object with a trace, got {type(run).__name__}")
    if "trace" not in run:
        raise ValueError(f"trajectory: {key}.trace is missing")
    trace = _array(run["trace"], f"{key}.trace")
    if trace.size == 0:
        trace = np.zeros((0, len(src), 3))
    if trace.ndim != 3 or trace.shape[1:] != src.shape:
        raise ValueError(f"trajectory: {key}.trace must be (T, N, 3) with N = {len(src)} source points, "
                         f"got shape {trace.shape}")
    steps = run.get("steps", len(trace))
    if isinstance(steps, bool) or not isinstance(steps, (int, float)) or steps != int(steps) or steps < 0:
        raise ValueError(f"trajectory: {key}.steps must be an integer >= 0, got {steps!r}")
    steps = int(steps)
    if steps > len(trace):
        raise ValueError(f"trajectory: {key}.steps is {steps} but {key}.trace has {len(trace)} entries")
    if run.get("T") is not None:
        _transform(run["T"], f"{key}.T")
    if len(trace) > steps and np.allclose(trace[0], src, atol=1e-6 * (1.0 + np.abs(src).max())):
        trace = trace[1:]  # the trace starts with the initial source
    return np.concatenate([src[None], trace[:steps]])


def check_trajectory(traj: dict[str, Any]) -> Trajectory:
    """``traj`` checked and converted; a missing key or a wrong shape is a ValueError naming the key."""
    if not isinstance(traj, dict):
        raise ValueError(f"trajectory: expected an object (dict), got {type(traj).__name__}")
    for k in REQUIRED_KEYS:
        if k not in traj or traj[k] is None:
            raise ValueError(f"trajectory: key {k!r} is missing")
    src, tgt = _points(traj["src"], "src"), _points(traj["tgt"], "tgt")
    T_gt = _transform(traj["T_gt"], "T_gt")
    method, teacher = str(traj["method"]), traj.get("teacher")
    rows = []
    if traj.get("teacher_run") is not None:
        name = str(teacher) if teacher else "teacher"
        rows.append(Row(f"(a) teacher: {name}", name, _run(traj["teacher_run"], "teacher_run", src)))
    rows.append(Row(f"({'b' if rows else 'a'}) model: {method}", method, _run(traj["model"], "model", src)))
    return Trajectory(str(traj["pair"]), str(traj["dataset"]), method, None if teacher is None else str(teacher),
                      src, tgt, T_gt, rows)


def panel_steps(n_steps: int, max_panels: int = 6) -> list[int]:
    """The steps shown for a run of ``n_steps`` steps: ``min(max_panels, n_steps + 1)`` of them,
    evenly spaced, always 0 (the initial state) and ``n_steps`` (the last)."""
    if n_steps < 0:
        raise ValueError(f"panel_steps: n_steps must be >= 0, got {n_steps}")
    if max_panels < 2 and n_steps > 0:
        raise ValueError(f"panel_steps: max_panels must be >= 2 (the initial state and the last step), "
                         f"got {max_panels}")
    k = min(max_panels, n_steps + 1)
    # spacing >= 1, so the rounded values are distinct
    return [int(round(v)) for v in np.linspace(0, n_steps, k)] if k > 1 else [0]


def mse_gt(moved: np.ndarray, src: np.ndarray, T_gt: np.ndarray) -> float:
    """MSE^GT (m^2): the mean over points of the squared distance between ``moved`` and the
    source moved by the ground truth ``T_gt``."""
    gt = np.asarray(src, float) @ np.asarray(T_gt, float)[:3, :3].T + np.asarray(T_gt, float)[:3, 3]
    return float(((np.asarray(moved, float) - gt) ** 2).sum(-1).mean())


def nearest(points: np.ndarray, tgt: np.ndarray) -> np.ndarray:
    """Index of the nearest point of ``tgt (M, 3)`` to each of ``points (N, 3)`` (3-D distance)."""
    out = np.zeros(len(points), dtype=int)
    t2 = (tgt ** 2).sum(-1)
    chunk = max(1, 4_000_000 // max(1, len(tgt)))
    for i in range(0, len(points), chunk):
        p = np.nan_to_num(points[i:i + chunk], nan=0.0, posinf=0.0, neginf=0.0)
        out[i:i + chunk] = ((p ** 2).sum(-1)[:, None] - 2.0 * p @ tgt.T + t2[None]).argmin(1)
    return out


def panel_title(step: int, mse: float) -> str:
    return f"{'initial (step 0)' if step == 0 else f'step {step}'}\nMSE$^{{GT}}$ = {mse:.4g} m$^2$"


def _limits(t: Trajectory) -> tuple[float, float, float, float]:
    """(x, y) limits holding the target, the initial and the ground-truth-moved source: each axis
    its own extent (a street is long and narrow), the shorter at least 35% of the longer."""
    xy = np.concatenate([t.tgt, t.src, t.gt_moved])[:, :2]
    lo, hi = xy.min(0), xy.max(0)
    span = np.maximum(hi - lo, 1e-6)
    half = 0.55 * np.maximum(span, 0.35 * float(span.max()))
    c = (lo + hi) / 2
    return c[0] - half[0], c[0] + half[0], c[1] - half[1], c[1] + half[1]


def _size(n: int) -> float:
    return float(min(9.0, max(0.3, 1500.0 / max(1, n))))


def trajectory_figure(traj: dict[str, Any], max_panels: int = 6):
    """The matplotlib figure of :func:`plot_trajectory` (the caller closes it); its axes are
    ``fig.axes`` row by row, unused ones hidden."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    t = check_trajectory(traj)
    shown = [panel_steps(r.steps, max_panels) for r in t.rows]
    cols = max(len(s) for s in shown)
    x0, x1, y0, y1 = _limits(t)
    panel_h = float(np.clip(2.7 * (y1 - y0) / (x1 - x0), 1.2, 2.7)) + 0.2
    fig, axes = plt.subplots(len(t.rows), cols, figsize=(2.7 * cols, panel_h * len(t.rows) + 1.1), squeeze=False)
    clipped_any = False
    for r_i, (row, steps) in enumerate(zip(t.rows, shown)):
        for c_i in range(cols):
            ax = axes[r_i][c_i]
            if c_i >= len(steps):
                ax.set_visible(False)
                continue
            k = steps[c_i]
            moved = row.positions[k]
            finite = np.isfinite(moved).all(-1)
            nn = nearest(moved, t.tgt)
            segs = np.stack([moved[finite, :2], t.tgt[nn[finite], :2]], axis=1)
            ax.add_collection(LineCollection(segs, colors=LINE_COLOR, linewidths=0.5, alpha=0.6, zorder=1))
            ax.scatter(t.tgt[:, 0], t.tgt[:, 1], s=3 * _size(len(t.tgt)), facecolors="none", edgecolors=TARGET_COLOR,
                       zorder=2, linewidths=0.8)  # rings, so a source point on its target still shows both
            xy = moved[finite, :2]
            out = (xy[:, 0] < x0) | (xy[:, 0] > x1) | (xy[:, 1] < y0) | (xy[:, 1] > y1)
            ax.scatter(xy[~out, 0], xy[~out, 1], s=_size(len(moved)), c=SOURCE_COLOR, zorder=3, linewidths=0)
            title = panel_title(k, mse_gt(moved, t.src, t.T_gt))
            notes = []
            if out.any():
                clipped_any = True
                edge = np.column_stack([np.clip(xy[out, 0], x0, x1), np.clip(xy[out, 1], y0, y1)])
                ax.scatter(edge[:, 0], edge[:, 1], s=18, marker="x", c=CLIP_COLOR, zorder=4, clip_on=False,
                           linewidths=0.8)
                notes.append(f"{int(out.sum())} off-axis")
            if not finite.all():
                notes.append(f"{int((~finite).sum())} non-finite")
            ax.set_title(title + (f" ({', '.join(notes)})" if notes else ""), fontsize=8)
            ax.set_xlim(x0, x1)
            ax.set_ylim(y0, y1)
            ax.set_aspect("equal", adjustable="box")
            ax.tick_params(labelsize=6)
            ax.set_xlabel("x (m)", fontsize=7)
            ax.set_ylabel(f"{row.label}\ny (m)" if c_i == 0 else "", fontsize=8 if c_i == 0 else 7)
    handles = [Line2D([], [], ls="", marker="o", mfc="none", color=TARGET_COLOR, label="target points"),
               Line2D([], [], ls="", marker="o", color=SOURCE_COLOR, label="source moved by that step"),
               Line2D([], [], color=LINE_COLOR, lw=0.8, label="nearest target point of each moved source point")]
    if clipped_any:
        handles.append(Line2D([], [], ls="", marker="x", color=CLIP_COLOR, label="moved point off the axis "
                                                                                  "(drawn at its edge)"))
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 2 if cols < 4 else len(handles)), fontsize=7, frameon=False)
    rows_text = (f"{t.rows[0].name} (top) and {t.rows[1].name} (bottom)" if len(t.rows) == 2 else t.rows[0].name)
    fig.suptitle(f"Intermediate steps of {rows_text} on pair {t.pair} ({t.dataset}), top view (x, y)\n"
                 "lines: correspondences as the nearest neighbours of the predicted positions; "
                 "MSE$^{GT}$: against the ground-truth-moved source", fontsize=9)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return fig


def plot_trajectory(traj: dict[str, Any], path: Path, max_panels: int = 6) -> Path:
    """The paper's qualitative figure (``fig:intermediate``) of one logged ``trajectory.json``:
    the teacher's steps on top, the model's below (one row when ``teacher_run`` is None), up to
    ``max_panels`` panels each (:func:`panel_steps`), written as a PNG at ``path``."""
    return save_png(trajectory_figure(traj, max_panels), Path(path))


def trajectory_caption(traj: dict[str, Any], max_panels: int = 6) -> str:
    """One sentence saying what :func:`plot_trajectory` draws for ``traj``."""
    t = check_trajectory(traj)
    roles = ["(top) teacher", "(bottom) method"] if len(t.rows) == 2 else ["method"]
    parts = [f"{role} {r.name}, steps {', '.join(map(str, panel_steps(r.steps, max_panels)))} of {r.steps}"
             for role, r in zip(roles, t.rows)]
    teacher = f"teacher {t.teacher}" if t.teacher else "no teacher"
    return (f"Intermediate steps on pair {t.pair} of {t.dataset} ({teacher}, method {t.method}): "
            f"{'; '.join(parts)}; top view (x, y, m), blue rings: target points, orange dots: the source moved "
            "by that step (step 0: the initial source), thin grey lines: each moved source point to its nearest "
            "target point "
            "(correspondences as nearest neighbours of the predicted positions, not the ground truth), red crosses: "
            "moved points beyond the axis drawn at its edge; each panel's title gives its step and MSE^GT (m^2), "
            "the mean squared distance to the ground-truth-moved source.")
