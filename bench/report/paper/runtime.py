"""The paper's termination and benchmark tables: Tables VII (runtime and steps, stop and last), X
(MSE^T at the last step and at the learned stop), V (against the learned baselines) and VI (seconds
per pair and parameters, transposed)."""
from __future__ import annotations

from typing import Any, Sequence

from ..grid import Column, Line, as_shown, candidate, fmt_thousands, grid, marks, number_format
from ..rows import (Row, cells, datasets_of, is_floor, is_learned, is_nar, is_plus, is_teacher, label, method_line,
                    methods, per_dataset, setting, standins, stops, teacher_of)
from .algorithms import MEANS, MSE_T, paper_entry


def twins(ms: Sequence[Row]) -> list[tuple[Row, Row | None]]:
    """Each NAR model with learned termination and its "last" twin (same algorithm, hints and plus,
    no termination; NAR-CLRS is NAR-P2Pv2's), None where there is none."""
    def family(m: Row) -> tuple[str, str, bool]:
        return teacher_of(m), setting(m, "hints"), is_plus(m)

    nar = [m for m in ms if is_nar(m)]
    last = [m for m in nar if not stops(m)]
    return [(m, next((x for x in last if family(x) == family(m)), None)) for m in nar if stops(m)]


def terminations(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    """Table X: mean MSE^T at the last step (the twin, NAR-CLRS) and at the learned stop."""
    datasets = datasets_of(rows)
    found = cells(rows)
    lines = []
    for stop, last in twins(methods(rows)):
        if last is None:
            continue
        line = Line(label(stop))
        for ds in datasets:
            line.cells[(ds, "last")] = found.get((last["method"], ds))
            line.cells[(ds, "stop")] = found.get((stop["method"], ds))
        lines.append(line)
    if not lines:
        return []
    cols = (Column("last", MSE_T, source="last"), Column("stop", MSE_T, source="stop"))
    pairs = "; ".join(f"{label(s)}: stop {s['method']}, last {t['method']}" for s, t in twins(methods(rows)) if t)
    return [paper_entry("tab:terminations",
                        "Table X (tab:terminations): mean MSE^T at the last step and at the learned stop",
                        "Mean over x/y/z of MSE^T (m^2) of the predicted final moved source against the teacher's: "
                        f"'last' is the model run without termination for as many steps as the teacher (NAR-CLRS), "
                        f"'stop' the model with the learned termination; the lower of each pair in bold. Pairs: {pairs}. "
                        + standins(datasets, rows), grid(lines, per_dataset(datasets, cols), "row", False, missing),
                        lines, MEANS + " (mean of the three axes' means; no std across seeds of its own)", experiment)]


def time_table(rows: Sequence[Row], algorithms: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    """Table VII: per algorithm its teacher's, its model's (stop) and the last twin's runtime and steps."""
    datasets = datasets_of(rows)
    found, alg_found = cells(rows), cells(algorithms)
    teachers = {m["method"]: m for m in methods(list(rows) + list(algorithms)) if is_teacher(m)}
    lines: list[Line] = []
    borrowed = False
    for g, (stop, last) in enumerate(twins(methods(rows)), start=1):
        teacher = teachers.get(teacher_of(stop))
        if teacher is not None:
            line = Line(label(teacher), group=g)
            for ds in datasets:
                cell = found.get((teacher["method"], ds))
                if cell is None and (teacher["method"], ds) in alg_found:
                    cell, borrowed = alg_found[(teacher["method"], ds)], True
                line.cells[(ds, "")] = cell
            lines.append(line)
        if last is not None:
            lines.append(method_line(last, found, datasets, f"{label(stop)} (last: {last['method']})", group=g))
        lines.append(method_line(stop, found, datasets, f"{label(stop)} (stop)", group=g))
    if not lines:
        return []
    cols = (Column("Time (s)", ("time/s_per_pair",)), Column("Avg. steps", ("steps/mean",)))
    source = (" The teacher's row comes from the algorithms suite where the termination suite has no run of it "
              "(other runs: compare times with care)." if borrowed else "")
    return [paper_entry("tab:time", "Table VII (tab:time): runtime and steps with (stop) and without (last) termination",
                        "Mean seconds per test pair and mean number of steps of each algorithm, its NAR-*ICP model with "
                        "the learned termination (stop) and the same model run for as many steps as the teacher (last, "
                        "NAR-CLRS); best of each group in bold." + source + " " + standins(datasets, rows),
                        grid(lines, per_dataset(datasets, cols), "group", False, missing), lines,
                        "means over all test pairs (seconds per pair, steps per pair)", experiment)]


def benchmarks(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    """Tables V (RTE/RRE/RR against the learned baselines) and VI (runtime and parameters)."""
    datasets = datasets_of(rows, kitti_first=True)
    ms, found = methods(rows), cells(rows)
    floors = [m for m in ms if is_floor(m)]
    learned = [m for m in ms if is_learned(m)]
    nar = [m for m in ms if is_nar(m)]
    refs = [m for m in ms if m not in floors and m not in learned and m not in nar]
    lines = ([method_line(m, found, datasets, reference=True, group=0) for m in floors]
             + [method_line(m, found, datasets, reference=True, group=1) for m in refs]
             + [method_line(m, found, datasets, group=2) for m in learned]
             + [method_line(m, found, datasets, group=3) for m in nar])
    if not learned and not nar:
        return []
    cols = (Column("RTE", ("gt/rte_m",)), Column("RRE", ("gt/rre_deg",)), Column("RR", ("gt/rr",), False))
    protocols = ", ".join(sorted({str(r.get("rr_protocol")) for r in rows if r.get("rr_protocol")})) or "not logged"
    out = [paper_entry("tab:benchmarks", "Table V (tab:benchmarks): against the learned registration baselines",
                       "RTE^GT (m), RRE^GT (deg) and RR^GT (%) of the learned baselines and the NAR-*ICP models; best "
                       "in bold, second underlined among them; floors and algorithms on top as references, unmarked. "
                       f"RR protocol: {protocols}. GeoTransformer (lite) and Predator (lite) are reduced "
                       "re-implementations of the paper's baselines. " + standins(datasets, rows),
                       grid(lines, per_dataset(datasets, cols), "all", True, missing), lines, MEANS, experiment)]
    ds = datasets[0]
    shown = learned + nar
    cell_line = Line("", {(m["method"], ""): found.get((m["method"], ds)) for m in shown})
    body = []
    for title, col in (("Time (s) (\u2193)", Column("", ("time/s_per_pair",))),
                       ("Parameters (\u2193)", Column("", ("model/params",), fmt=fmt_thousands))):
        row_cells = [found.get((m["method"], ds)) for m in shown]
        fmt = col.fmt or number_format([col.value(r) for r in row_cells])  # a transposed table: one format a row
        mk = marks([as_shown(candidate(cell_line, col, r), fmt) for r in row_cells], col.lower, True)
        body.append([(title, False)] + [(col.text(r, missing, fmt), m) for r, m in zip(row_cells, mk)])
    groups = [(g, n) for g, n in (("Learned baselines", len(learned)), ("NAR-*ICP", len(nar))) if n]
    table = {"header": [""] + [label(m) for m in shown], "groups": [("", 1)] + groups, "body": body,
             "sections": [1]}
    out.append(paper_entry("tab:learned_runtime_params_transposed",
                           "Table VI (tab:learned_runtime_params_transposed): seconds per pair and parameters",
                           f"Mean inference seconds per test pair and number of network parameters of the learned "
                           f"baselines and the NAR-*ICP models on {ds} (the benchmark's first dataset); best in bold, "
                           f"second underlined. " + standins([ds], rows),
                           table, [cell_line], "means over all test pairs (seconds per pair)", experiment))
    return out
