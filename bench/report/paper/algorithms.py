"""The paper's tables of the algorithms and their neural execution: Tables II and III (RTE^GT /
RRE^GT per teacher group), IV, VIII and IX (the NAR models against their teachers), XI and XII
(after the ground-truth step, each + model under its teacher)."""
from __future__ import annotations

from typing import Any, Callable, Sequence

from ..grid import Column, Line, entry, grid, shown
from ..protocol import PAIR_MEANS
from ..rows import (Row, cells, datasets_of, is_floor, is_nar, is_plus, is_teacher, method_line, methods,
                    per_dataset, standins, stops, teacher_of, teachers)

MSE_T = ("teacher/mse_x", "teacher/mse_y", "teacher/mse_z")
MSE_GT = ("gt/mse_x", "gt/mse_y", "gt/mse_z")
MEANS = PAIR_MEANS
RTE_RRE_GT = (Column("RTE", ("gt/rte_m",)), Column("RRE", ("gt/rre_deg",)))
RTE_RRE_T = (Column("RTE", ("teacher/rte_m",)), Column("RRE", ("teacher/rre_deg",)))


#: what a ``x10^k`` column title means, for the captions
POWER_NOTE = "a column titled \u00d710^k shows the value divided by 10^k"


def mse(keys: Sequence[str]) -> tuple[Column, ...]:
    """MSE per axis, \u00d710^-2 as the paper's (a power raised where the values would need 4+ digits)."""
    return tuple(Column(f"MSE_{k[-1]}", (k,), True, power=-2) for k in keys)


def scores(prefix: str) -> tuple[Column, ...]:
    """F1, A, P, R (the paper's order)."""
    return tuple(Column(t, (f"{prefix}/{k}",), False) for t, k in
                 (("F1", "f1"), ("A", "balanced_acc"), ("P", "precision"), ("R", "recall")))


def paper_entry(tab_id: str, title: str, caption: str, table: dict[str, Any], lines: Sequence[Line], stat: str,
                experiment: str) -> dict[str, Any]:
    """A paper table's entry: the rows it shows are its lines' cells."""
    return entry(title, table, shown(lines), stat, caption, tab_id, experiment)


def teacher_groups(rows: Sequence[Row], keep: Callable[[Row], bool]) -> list[tuple[str, list[Row]]]:
    """``[(teacher, [its NAR models that ``keep``]), ...]`` in the teachers' order (of ``rows``'
    representative rows, :func:`bench.report.rows.methods`)."""
    nar = [m for m in rows if is_nar(m) and keep(m)]
    known = teachers()
    order = known + [t for t in dict.fromkeys(teacher_of(m) for m in nar) if t not in known]
    present = {m["method"] for m in rows if is_teacher(m)}
    return [(t, [m for m in nar if teacher_of(m) == t]) for t in order
            if t in present or any(teacher_of(m) == t for m in nar)]


def _algorithm_lines(rows: Sequence[Row], keep: Callable[[Row], bool], datasets: Sequence[str]) -> list[Line]:
    """Floors (unmarked), then per teacher its row and its NAR models, one group each."""
    ms, found = methods(rows), cells(rows)
    lines = [method_line(m, found, datasets, reference=True) for m in ms if is_floor(m)]
    by_name = {m["method"]: m for m in ms}
    for g, (teacher, models) in enumerate(teacher_groups(ms, keep), start=1):
        if teacher in by_name:
            lines.append(method_line(by_name[teacher], found, datasets, group=g))
        lines += [method_line(m, found, datasets, group=g) for m in models]
    return lines


def taught(m: Row) -> bool:
    """The paper's NAR-*ICP models of Tables II, IV, VIII, IX: no ground-truth step, learned termination."""
    return not is_plus(m) and stops(m)


def plus(m: Row) -> bool:
    return is_plus(m) and stops(m)


def y_good(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    """Table II (algorithms) and, from ground_truth_step rows, Table III."""
    datasets = datasets_of(rows)
    gt_step = experiment == "ground_truth_step"
    lines = _algorithm_lines(rows, plus if gt_step else taught, datasets)
    if not any(line.group for line in lines):
        return []
    t = grid(lines, per_dataset(datasets, RTE_RRE_GT), "group", False, missing)
    if gt_step:
        return [paper_entry("tab:y_gt_rte_rre", "Table III (tab:y_gt_rte_rre): RTE^GT / RRE^GT after the ground-truth step",
                            "RTE^GT (m) and RRE^GT (deg) of each algorithm and of its NAR-*ICP models trained with the "
                            "ground-truth step (+), against the dataset's ground truth; best of each algorithm's group "
                            "in bold, floors (references) first and unmarked. " + standins(datasets, rows), t, lines,
                            MEANS, experiment)]
    return [paper_entry("tab:y_good", "Table II (tab:y_good): RTE^GT / RRE^GT of the algorithms and their neural execution",
                        "RTE^GT (m) and RRE^GT (deg) of each algorithm (teacher) and of the NAR-*ICP models trained on it "
                        "(learned termination, no ground-truth step), against the dataset's ground truth; best of each "
                        "algorithm's group in bold, floors (references) first and unmarked. " + standins(datasets, rows),
                        t, lines, MEANS, experiment)]


def nar_only(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    """Tables IV, VIII, IX: the NAR models against their teachers."""
    datasets = datasets_of(rows)
    found = cells(rows)
    lines = [method_line(m, found, datasets) for m in methods(rows) if is_nar(m) and taught(m)]
    if not lines:
        return []
    note = " " + standins(datasets, rows)
    return [
        paper_entry("tab:y_icp_rte_rre", "Table IV (tab:y_icp_rte_rre): RTE^T / RRE^T against the teacher",
                    "RTE^T (m) and RRE^T (deg) of each NAR-*ICP model's final step against its teacher's final step on "
                    "the same pairs; best in bold, second underlined." + note,
                    grid(lines, per_dataset(datasets, RTE_RRE_T), "all", True, missing), lines, MEANS, experiment),
        paper_entry("tab:mse_pred", "Table VIII (tab:mse_pred): MSE^T per axis",
                    f"MSE^T (m^2; {POWER_NOTE}) per axis of each NAR-*ICP model's predicted "
                    "final moved source against its teacher's; best in bold." + note,
                    grid(lines, per_dataset(datasets, mse(MSE_T)), "all", False, missing), lines, MEANS, experiment),
        paper_entry("tab:class_pred", "Table IX (tab:class_pred): correspondence scores against the teacher",
                    "F1^T, balanced accuracy A^T, precision P^T and recall R^T of each NAR-*ICP model's final "
                    "correspondences against its teacher's; best in bold." + note,
                    grid(lines, per_dataset(datasets, scores("teacher")), "all", False, missing), lines, MEANS,
                    experiment),
    ]


def optimisation(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    """Tables XI and XII: each + model under its teacher's row (repeated for each model, as the paper)."""
    datasets = datasets_of(rows)
    ms, found = methods(rows), cells(rows)
    by_name = {m["method"]: m for m in ms if is_teacher(m)}
    lines: list[Line] = []
    g = 0
    for teacher, models in teacher_groups(ms, plus):
        for m in models:
            g += 1
            if teacher in by_name:
                lines.append(method_line(by_name[teacher], found, datasets, group=g))
            lines.append(method_line(m, found, datasets, group=g))
    if not lines:
        return []
    note = (" Each model follows its teacher's row (repeated above each model, as the paper). "
            + standins(datasets, rows))
    return [
        paper_entry("tab:mse_optimisation", "Table XI (tab:mse_optimisation): MSE^GT per axis after the "
                    "ground-truth step",
                    f"MSE^GT (m^2; {POWER_NOTE}) per axis of each algorithm's moved source and "
                    "of its + model's prediction, against the ground truth; best of each pair in bold." + note,
                    grid(lines, per_dataset(datasets, mse(MSE_GT)), "group", False, missing), lines, MEANS, experiment),
        paper_entry("tab:classification", "Table XII (tab:classification): correspondence scores against the ground "
                    "truth after the ground-truth step",
                    "F1^GT, balanced accuracy A^GT, precision P^GT and recall R^GT of each algorithm's final "
                    "correspondences and its + model's; best of each pair in bold." + note,
                    grid(lines, per_dataset(datasets, scores("gt")), "group", False, missing), lines, MEANS, experiment),
    ]
