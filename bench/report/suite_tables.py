"""The suite page's tables, as specs for the one table model (:mod:`bench.report.grid`): the
paper-style wide tables (one line per method, one block of columns per dataset) and one table per
dataset (every metric of every cell), plus ``suite.tex``'s main table."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

from .grid import MISSING, Block, Column, Line, entry, fmt_with, grid, num, shown
from .protocol import statistic
from .rows import Row, cells, dataset_key, is_floor, learns, per_dataset


@dataclass(frozen=True)
class SuiteTable:
    """One wide table: its title, its columns (one block of them per dataset) and which methods it
    shows (``all``; ``taught``: those trained on a teacher; ``learned``: every method once one of
    them learns, the learning ones last, as the paper's benchmark table)."""

    title: str
    columns: tuple[Column, ...]
    which: str = "all"


def _cols(*spec: tuple[str, str], lower: bool = True) -> tuple[Column, ...]:
    return tuple(Column(title, (key,), lower) for title, key in spec)


SUITE_TABLES: tuple[SuiteTable, ...] = (
    SuiteTable("Benchmark (paper Tables \"benchmarks\" and runtime/parameters): RTE^GT (m), RRE^GT (deg), RR^GT (%), "
               "seconds per pair, parameters",
               _cols(("RTE", "gt/rte_m"), ("RRE", "gt/rre_deg")) + _cols(("RR", "gt/rr"), lower=False)
               + _cols(("s", "time/s_per_pair"), ("params", "model/params")), "learned"),
    SuiteTable("Registration against the ground truth (paper Tables I and II): RTE^GT (m) / RRE^GT (deg), mean over "
               "all pairs", _cols(("RTE", "gt/rte_m"), ("RRE", "gt/rre_deg"))),
    SuiteTable("Registration recall RR^GT (%), headline protocol", _cols(("RR", "gt/rr"), lower=False)),
    SuiteTable("Registration recall under both protocols (%): paper (RTE < 2 m, RRE < 0.6 deg) / GeoTransformer "
               "(RRE < 5 deg)", _cols(("paper", "gt/rr_paper"), ("geotr.", "gt/rr_geotransformer"), lower=False)),
    SuiteTable("Medians over all pairs: RTE^GT (m) / RRE^GT (deg)",
               _cols(("RTE med", "gt/rte_m_median"), ("RRE med", "gt/rre_deg_median"))),
    SuiteTable("Against the teacher (paper Table III): RTE^T (m) / RRE^T (deg)",
               _cols(("RTE", "teacher/rte_m"), ("RRE", "teacher/rre_deg")), "taught"),
    SuiteTable("Correspondences against the ground truth (paper Tables VII and IX): F1 / balanced accuracy",
               _cols(("F1", "gt/f1"), ("A", "gt/balanced_acc"), lower=False)),
    SuiteTable("Correspondences against the teacher's: correct final correspondences (each target's most likely source "
               "against the teacher's final one) / their mean over every model step (issue 25)",
               _cols(("final", "teacher/corr_acc"), ("per step", "step/corr_acc_mean"), lower=False), "taught"),
    SuiteTable("Predicted moved source against the teacher's, MSE^T (m^2) per axis (paper Table VI)",
               _cols(("x", "teacher/mse_x"), ("y", "teacher/mse_y"), ("z", "teacher/mse_z")), "taught"),
    SuiteTable("Per-step error against the teacher, MSE^t (m^2): median / IQR / outliers (paper Fig. 5)",
               _cols(("med", "step/mse_median"), ("IQR", "step/mse_iqr"))
               + (Column("out", ("step/mse_outliers",), ranked=False),), "taught"),  # a count: no best
    SuiteTable("Runtime (paper Tables V and XI): seconds per pair / mean steps / training seconds",
               _cols(("s", "time/s_per_pair"), ("steps", "steps/mean"), ("fit s", "time/fit_s"))),
)


def suite_tables(rows: Sequence[Row], method_order: Sequence[str], missing: str = MISSING) -> list[dict[str, Any]]:
    """Every table of :data:`SUITE_TABLES` that has data, as page entries (:func:`bench.report.grid.entry`)."""
    datasets = sorted({r["dataset"] for r in rows}, key=dataset_key)
    present = {r["method"] for r in rows}
    methods = [m for m in method_order if m in present] + sorted(present - set(method_order))
    taught = [m for m in methods if any(r["method"] == m and r.get("teacher") for r in rows)]
    floors = {r["method"] for r in rows if is_floor(r)}
    found = cells(rows)
    out = []
    for spec in SUITE_TABLES:
        if spec.which == "learned":
            ms = [m for m in methods if any(r["method"] == m and learns(r) for r in rows)]
            if not ms:
                continue
            ms = [m for m in methods if m not in ms] + ms  # the floors and algorithms first, as the paper's table
        else:
            ms = taught if spec.which == "taught" else methods
        keys = [k for c in spec.columns for k in c.keys]
        if not ms or not any(num(r.get(k)) is not None for r in rows if r["method"] in ms for k in keys):
            continue
        lines = [Line(m, {(ds, ""): found.get((m, ds)) for ds in datasets}, m in floors) for m in ms]
        table = grid(lines, per_dataset(datasets, spec.columns, labels=False), "all", False, missing,
                     corner="method", flat=True)
        out.append(entry(spec.title, table, shown(lines), statistic(keys)))
    return out


def _fixed(spec: str, title: str, key: str, lower: bool = True) -> Column:
    return Column(title, (key,), lower, fmt=fmt_with(spec))


#: the columns of the per-dataset tables; the first three are ``suite.tex``'s
MAIN_COLUMNS: tuple[Column, ...] = (
    _fixed("{:.3f}", "RTE^GT (m)", "gt/rte_m"),
    _fixed("{:.3f}", "RRE^GT (deg)", "gt/rre_deg"),
    _fixed("{:.1f}", "RR^GT (%)", "gt/rr", lower=False),
    _fixed("{:.3f}", "RTE^T (m)", "teacher/rte_m"),
    _fixed("{:.3f}", "RRE^T (deg)", "teacher/rre_deg"),
    Column("MSE^GT x/y/z (m^2)", ("gt/mse_x", "gt/mse_y", "gt/mse_z"), fmt=fmt_with("{:.3g}"), joined=True),
    _fixed("{:.2f}", "F1^GT", "gt/f1", lower=False),
    _fixed("{:.3g}", "MSE^t median", "step/mse_median"),
    _fixed("{:.1f}", "steps", "steps/mean"),
    _fixed("{:.4f}", "s / pair", "time/s_per_pair"),
    _fixed("{:,.0f}", "params", "model/params"),
)


def dataset_tables(rows: Sequence[Row], method_order: Sequence[str], missing: str = MISSING) -> list[dict[str, Any]]:
    """One table per dataset (label), every cell of it a line (unmarked); a cell that did not finish
    shows its status and error."""
    rank = {m: i for i, m in enumerate(method_order)}
    by_ds: dict[str, list[Row]] = {}
    for r in rows:
        by_ds.setdefault(r["dataset"], []).append(r)
    out = []
    keys = [k for c in MAIN_COLUMNS for k in c.keys]
    for ds, drows in by_ds.items():
        sim = " (simulated)" if any(r["simulated"] for r in drows) else ""
        lines = [Line(r["method"], {(ds, ""): r}, lead=(r["kind"],),
                      failed="" if r["status"] == "FINISHED" else f"{r['status']}: {r['error'][:80]}")
                 for r in sorted(drows, key=lambda r: (rank.get(r["method"], 10**6), r["method"]))]
        table = grid(lines, [Block("", ds, MAIN_COLUMNS)], "none", False, missing, corner="method", lead=["kind"],
                     flat=True)
        elsewhere = [f"{r['method']} on {r['train_dataset']}" for r in drows
                     if r.get("train_dataset") and r["train_dataset"] != r.get("dataset_name", ds)]
        out.append(entry(f"{ds}{sim}", table, [r for r in drows if r["status"] == "FINISHED"], statistic(keys),
                         note=f"Trained on another dataset, tested here: {', '.join(elsewhere)}." if elsewhere else ""))
    return out


def latex(rows: Sequence[Row]) -> str:
    """``suite.tex``: the first three main columns of every finished cell, by dataset and method."""
    cols = MAIN_COLUMNS[:3]
    out = ["\\begin{tabular}{ll" + "c" * len(cols) + "}",
           "Dataset & Method & " + " & ".join(c.title for c in cols) + " \\\\ \\hline"]
    for r in sorted(rows, key=lambda r: (r["dataset"], r["method"])):
        if r["status"] == "FINISHED":
            out.append(f"{r['dataset']} & \\texttt{{{r['method'].replace('_', '-')}}} & "
                       + " & ".join(c.text(r) for c in cols) + " \\\\")
    out.append("\\end{tabular}")
    return "\n".join(out)
