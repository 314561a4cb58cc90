"""The qualitative trajectory figure and the ablation box plots (:mod:`bench.report.figures`), from a
real ``p2p_icp`` run on a small synthetic pair (the teacher row) and a made-up model trace; no MLflow."""
from __future__ import annotations

import copy
import json
import math
import re
import struct

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from bench import geometry as G  # noqa: E402
from bench.api import PairBatch  # noqa: E402
from bench.data.synthetic import DEFAULTS, make_split  # noqa: E402
from bench.factory import create  # noqa: E402
from bench.report.figures import box_groups_figure, plot_box_groups, step_boxes  # noqa: E402
from bench.report.trajectory import (  # noqa: E402
    check_trajectory,
    mse_gt,
    panel_steps,
    plot_trajectory,
    trajectory_caption,
    trajectory_figure,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
#: a panel title's MSE^GT, as bench.report.trajectory.panel_title writes it
MSE_TITLE = re.compile(r"MSE\$\^\{GT\}\$ = (\S+) m")


def parse_mse(title: str) -> float:
    """The MSE^GT of a panel title (NaN if there is none)."""
    m = MSE_TITLE.search(title)
    return float(m.group(1)) if m else math.nan


@pytest.fixture(scope="module")
def traj() -> dict:
    """trajectory.json of one synthetic pair: the real teacher's trace (10 steps) and a model
    that closes 60% of the remaining gap to the ground truth each step (6 steps), plus jitter."""
    cfg = {**DEFAULTS, "num_points": 40, "rotation_max_deg": 40.0, "noise_std_m": 0.3}
    ps = make_split(cfg, 1, 2, "test")
    reg = create("p2p_icp").register(PairBatch(src=ps.src, tgt=ps.tgt))
    steps = int(reg.steps[0]) if reg.trace_steps is None else int(reg.trace_steps[0])
    src, gt = ps.src[0].double().numpy(), G.apply_transform(ps.T_gt, ps.src)[0].double().numpy()
    rng = np.random.default_rng(0)
    trace, x = [], src.copy()
    for _ in range(6):
        x = x + 0.6 * (gt - x)
        trace.append(x + 0.05 * rng.standard_normal(x.shape))
    return json.loads(json.dumps({
        "pair": ps.ids[0], "index": 0, "dataset": "synthetic", "method": "naricp_p2pv2", "teacher": "p2p_icp",
        "direction": "tgt_to_src", "src": src.tolist(), "tgt": ps.tgt[0].double().numpy().tolist(),
        "T_gt": ps.T_gt[0].double().numpy().tolist(),
        "model": {"trace": np.stack(trace).tolist(), "T": ps.T_gt[0].double().numpy().tolist(), "steps": 6},
        "teacher_run": {"trace": reg.trace[0, :steps].double().numpy().tolist(),
                        "T": reg.T_tgt_src[0].double().numpy().tolist(), "steps": steps},
    }))


def _png_size(path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def _rows(fig, n_rows: int) -> list[list]:
    """The visible axes of each row (fig.axes are row by row)."""
    axes = fig.axes
    cols = len(axes) // n_rows
    return [[ax for ax in axes[r * cols:(r + 1) * cols] if ax.get_visible()] for r in range(n_rows)]


def test_panel_steps():
    assert panel_steps(10, 6) == [0, 2, 4, 6, 8, 10]
    assert panel_steps(3, 6) == [0, 1, 2, 3]
    assert panel_steps(0, 6) == [0]
    assert panel_steps(7, 2) == [0, 7]
    for n in range(0, 40):
        for k in range(2, 9):
            s = panel_steps(n, k)
            assert len(s) == min(k, n + 1) and s[0] == 0 and s[-1] == n and s == sorted(set(s))
    with pytest.raises(ValueError, match="max_panels"):
        panel_steps(5, 1)


def test_trajectory_png(traj, tmp_path):
    assert traj["teacher_run"]["steps"] == 10  # the real teacher ran its 10 iterations on this pair
    out = plot_trajectory(traj, tmp_path / "fig" / "trajectory.png")
    assert out == tmp_path / "fig" / "trajectory.png" and out.is_file()
    w, h = _png_size(out)
    assert 1000 <= w <= 4000 and 500 <= h <= 2000 and w > h
    assert not list(out.parent.glob(".*.tmp"))  # written atomically, no temp file left


def test_trajectory_panels_and_titles(traj):
    fig = trajectory_figure(traj, max_panels=6)
    try:
        teacher, model = _rows(fig, 2)
        assert len(teacher) == 6 and len(model) == 6  # min(6, 10 + 1), min(6, 6 + 1)
        assert [ax.get_title().split("\n")[0] for ax in teacher] == ["initial (step 0)"] + [
            f"step {k}" for k in (2, 4, 6, 8, 10)]
        assert [ax.get_title().split("\n")[0] for ax in model] == ["initial (step 0)"] + [
            f"step {k}" for k in (1, 2, 4, 5, 6)]
        # MSE^GT of the teacher's step 4 by hand: its trace[3] against R @ src + t
        src, T = np.array(traj["src"]), np.array(traj["T_gt"])
        moved = np.array(traj["teacher_run"]["trace"][3])
        hand = np.mean([np.sum((m - (T[:3, :3] @ p + T[:3, 3])) ** 2) for m, p in zip(moved, src)])
        assert parse_mse(teacher[2].get_title()) == pytest.approx(hand, rel=1e-3)
        assert mse_gt(moved, src, T) == pytest.approx(hand, rel=1e-12)
        assert parse_mse(teacher[0].get_title()) == pytest.approx(mse_gt(src, src, T), rel=1e-3)
        # the same limits and equal aspect everywhere; one legend for the figure
        lims = {(ax.get_xlim(), ax.get_ylim()) for ax in teacher + model}
        assert len(lims) == 1 and all(ax.get_aspect() == 1.0 for ax in teacher + model)
        assert len(fig.legends) == 1 and not any(ax.get_legend() for ax in fig.axes)
        assert "nearest neighbours of the predicted positions" in fig._suptitle.get_text()
        # each moved source point has its correspondence line
        assert len(teacher[1].collections[0].get_segments()) == len(traj["src"])
    finally:
        plt.close(fig)
    fig = trajectory_figure(traj, max_panels=3)
    try:
        assert [len(r) for r in _rows(fig, 2)] == [3, 3]
    finally:
        plt.close(fig)


def test_caption(traj):
    cap = trajectory_caption(traj)
    for word in (traj["pair"], "synthetic", "p2p_icp", "naricp_p2pv2", "steps 0, 2, 4, 6, 8, 10 of 10",
                 "steps 0, 1, 2, 4, 5, 6 of 6", "nearest target point", "blue", "orange"):
        assert word in cap
    assert cap.count(". ") == 0 and cap.endswith(".")


def test_one_row_without_teacher(traj, tmp_path):
    solo = {**traj, "teacher": None, "teacher_run": None}
    fig = trajectory_figure(solo)
    try:
        (row,) = _rows(fig, 1)
        assert len(fig.axes) == 6 and len(row) == 6
        assert "(a) model: naricp_p2pv2" in row[0].get_ylabel()
    finally:
        plt.close(fig)
    assert _png_size(plot_trajectory(solo, tmp_path / "solo.png"))[0] > 500
    assert "no teacher" in trajectory_caption(solo)


def test_initial_source_in_trace_is_dropped(traj):
    t = copy.deepcopy(traj)
    t["model"]["trace"] = [t["src"]] + t["model"]["trace"]
    a, b = check_trajectory(traj).rows[1].positions, check_trajectory(t).rows[1].positions
    assert a.shape == b.shape == (7, 40, 3) and np.allclose(a, b)


def test_diverged_points_are_clipped_and_marked(traj):
    t = copy.deepcopy(traj)
    t["model"]["trace"][-1][0] = [1e6, -1e6, 0.0]
    fig = trajectory_figure(t)
    try:
        model = _rows(fig, 2)[1]
        lims = (model[0].get_xlim(), model[0].get_ylim())
        assert (model[-1].get_xlim(), model[-1].get_ylim()) == lims and abs(lims[0][1]) < 1e3
        assert "1 off-axis" in model[-1].get_title()
        assert len(fig.legends[0].get_texts()) == 4
    finally:
        plt.close(fig)


@pytest.mark.parametrize("edit, key", [
    (lambda t: t.pop("src"), "'src'"),
    (lambda t: t.pop("model"), "'model'"),
    (lambda t: t.pop("T_gt"), "'T_gt'"),
    (lambda t: t["model"].pop("trace"), "model.trace"),
    (lambda t: t.__setitem__("tgt", [[0.0, 1.0]] * 5), "tgt"),
    (lambda t: t.__setitem__("T_gt", np.eye(3).tolist()), "T_gt"),
    (lambda t: t["model"].__setitem__("trace", [[[0.0, 0.0, 0.0]] * 3] * 6), "model.trace"),
    (lambda t: t["teacher_run"].__setitem__("trace", [[1.0, 2.0], [3.0]]), "teacher_run.trace"),
    (lambda t: t["model"].__setitem__("steps", 9), "model.steps"),
    (lambda t: t["model"].__setitem__("steps", -1), "model.steps"),
    (lambda t: t["teacher_run"].__setitem__("T", [[1.0]]), "teacher_run.T"),
    (lambda t: t.__setitem__("src", [[float("nan"), 0.0, 0.0]] * 40), "src"),
])
def test_bad_trajectory(traj, tmp_path, edit, key):
    t = copy.deepcopy(traj)
    edit(t)
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        plot_trajectory(t, tmp_path / "bad.png")
    assert not (tmp_path / "bad.png").exists()


def test_box_groups_clip_and_count(tmp_path):
    base = np.linspace(0.0, 1.0, 101)
    series = [("Triplet-MPNN", np.concatenate([base, [1e3, 2e3, 5e3]])), ("MPNN", base * 0.5),
              ("P_T = 0.1", np.full(8, np.nan))]
    stats, top = step_boxes(series[:2])
    fig = box_groups_figure(series, "Processors")
    try:
        (ax,) = fig.axes
        assert ax.get_ylim() == pytest.approx((0.0, top)) and top == pytest.approx(1.15)
        labels = [t.get_text() for t in ax.get_xticklabels()]
        assert len(labels) == 2  # the all-NaN series is skipped
        v = series[0][1]
        q1, q3 = np.percentile(v, [25, 75])
        assert labels[0] == f"Triplet-MPNN\nmedian {np.median(v):.3g}\nIQR {q3 - q1:.3g}\n3 outliers"
        assert labels[1] == "MPNN\nmedian 0.25\nIQR 0.25\n0 outliers"
        fliers = [y for line in ax.get_lines() if line.get_marker() == "o" for y in line.get_ydata()]
        assert len(fliers) == 3 and max(fliers) <= top  # clipped to the axis top, not drawn to scale
        notes = [t.get_text() for t in ax.texts]
        assert notes == [f"+3 > {top:.3g}"]
        marks = [line for line in ax.get_lines() if line.get_marker() == "^"]
        assert len(marks) == 1 and marks[0].get_ydata()[0] == pytest.approx(top)
    finally:
        plt.close(fig)
    out = plot_box_groups(series, tmp_path / "ablation.png", "Processors")
    w, h = _png_size(out)
    assert 600 <= w <= 3000 and 300 <= h <= 1500


def test_a_long_title_is_wrapped_inside_the_figure_not_clipped():
    """The paper page's teacher-forcing figure (two series: the narrowest figure) with its own title: every line of
    the title lies inside the saved image (it used to lose its first and last characters)."""
    title = ("Fig. ablation_teacher: MSE^t per teacher-forcing probability (synthetic; the models without the "
             "ground-truth step)")
    fig = box_groups_figure([("P_T = 0.0", np.linspace(0, 1, 20)), ("P_T = 0.1", np.linspace(0, 2, 20))], title)
    try:
        fig.canvas.draw()
        box = fig.axes[0].title.get_window_extent(fig.canvas.get_renderer())
        width, height = fig.canvas.get_width_height()
        assert 0 <= box.x0 and box.x1 <= width and box.y1 <= height, (box, width, height)
        text = fig.axes[0].title.get_text()
        assert text.replace("\n", " ").startswith(title) and "\n" in text.split("\n(box")[0]  # wrapped, nothing cut
    finally:
        plt.close(fig)


def test_box_groups_empty(tmp_path):
    with pytest.raises(ValueError, match="no series has a finite value.*'P_T = 0.5'"):
        plot_box_groups([("P_T = 0.5", np.array([np.nan, np.inf])), ("none", np.zeros(0))], tmp_path / "x.png", "t")
    with pytest.raises(ValueError, match="no series"):
        plot_box_groups([], tmp_path / "x.png", "t")
    assert not (tmp_path / "x.png").exists()


class _CurveTracker:
    """Stands in for the store: each run id's logged MSE^t curve (or none)."""

    def __init__(self, frames):
        self.frames = frames

    def load_table(self, run_id, path):
        assert path == "step_mse_curve.csv"
        if run_id not in self.frames:
            raise FileNotFoundError(run_id)
        return self.frames[run_id]


def test_step_curves_mean_over_seeds_with_their_range(tmp_path, monkeypatch):
    import pandas as pd

    from bench.report import figures

    from bench.report.figures import _seed_band, plot_step_curves

    a = pd.DataFrame({"step": [1, 2, 3], "mean": [4.0, 2.0, 1.0], "median": [4.0, 2.0, 1.0], "pairs": [2, 2, 1],
                      "corr_acc": [0.5, 0.75, 1.0]})
    b = pd.DataFrame({"step": [1, 2], "mean": [2.0, 1.0], "median": [2.0, 1.0], "pairs": [2, 1],
                      "corr_acc": [0.25, 0.5]})
    t, mean, lo, hi = _seed_band([a, b], "mean")
    assert t.tolist() == [1, 2, 3] and mean.tolist() == [3.0, 1.5, 1.0]  # step 3: the seed that reached it
    assert lo.tolist() == [2.0, 1.0, 1.0] and hi.tolist() == [4.0, 2.0, 1.0]
    rows = [{"status": "FINISHED", "step/mse_median": 1.0, "method": "naricp_p2pv1", "dataset": "synthetic",
             "run_id": "r0", "run_ids": ["r0", "r1", "gone"]},
            {"status": "FINISHED", "method": "p2p_icp", "dataset": "synthetic", "run_id": "r2"}]  # no steps
    path, drawn = plot_step_curves(_CurveTracker({"r0": a, "r1": b}), rows, tmp_path / "curves.png")
    assert drawn == rows[:1] and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    seen = []
    save = figures.save_png
    monkeypatch.setattr(figures, "save_png", lambda fig, p: (seen.append(fig), save(fig, p))[1])
    plot_step_curves(_CurveTracker({"r0": a, "r1": b}), rows, tmp_path / "again.png")
    axes = seen[0].axes  # the error, the correspondences, and how many pairs reach each step (mean over seeds)
    assert [ax.get_ylabel() for ax in axes] == ["MSE$^t$ (m$^2$)", "correspondences as the teacher's",
                                                "pairs reaching\nthe step"]
    assert axes[2].lines[0].get_ydata().tolist() == [2.0, 1.5, 1.0]
    assert plot_step_curves(_CurveTracker({}), rows, tmp_path / "none.png") == (None, [])
