"""The suite page's tables, as specs for the one table model (:mod:`bench.report.grid`): the
paper-style wide tables (one line per method, one block of columns per dataset) and one table per
dataset (every metric of every cell), plus ``suite.tex``'s main table."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

from .grid import MISSING, Block, Column, Line, entry, fmt_thousands, grid, num, shown
from .protocol import statistic
from .rows import Row, cells, dataset_key, group_of, grouped, is_floor, is_identity, learns, method_line, per_dataset
from .text import latex_table, legend, tex


@dataclass(frozen=True)
class SuiteTable:
    """One wide table: its title, its columns (one block of them per dataset) and which methods it
    shows (``all``; ``taught``: those trained on a teacher; ``learned``: every method, once one of them
    learns: the paper's benchmark table)."""

    title: str
    columns: tuple[Column, ...]
    which: str = "all"


def _cols(*spec: tuple[str, str], lower: bool = True) -> tuple[Column, ...]:
    return tuple(Column(title, (key,), lower) for title, key in spec)


SUITE_TABLES: tuple[SuiteTable, ...] = (
    SuiteTable("Benchmark (paper Tables \"benchmarks\" and runtime/parameters): RTE^GT (m), RRE^GT (deg), RR^GT (%), "
               "seconds per pair, parameters",
               _cols(("RTE", "gt/rte_m"), ("RRE", "gt/rre_deg")) + _cols(("RR", "gt/rr"), lower=False)
               + _cols(("s", "time/s_per_pair")) + (Column("params", ("model/params",), fmt=fmt_thousands),), "learned"),
    SuiteTable("Registration against the ground truth (paper Tables I and II): RTE^GT (m) / RRE^GT (deg)",
               _cols(("RTE", "gt/rte_m"), ("RRE", "gt/rre_deg"))),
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


def order(rows: Sequence[Row]) -> dict[str, int]:
    """Each method's group rank (:data:`bench.config.GROUPS`), in the suite page's order (:func:`bench.report.rows.grouped`)."""
    ms = grouped(rows)
    ranks = list(dict.fromkeys(group_of(m) for m in ms))
    return {m["method"]: ranks.index(group_of(m)) for m in ms}


def suite_tables(rows: Sequence[Row], missing: str = MISSING) -> list[dict[str, Any]]:
    """Every table of :data:`SUITE_TABLES` that has data, as page entries (:func:`bench.report.grid.entry`): one
    line per method, grouped (floors, peers, teachers, NAR models, learned baselines, references; a rule between
    groups), one block of columns per dataset."""
    datasets = sorted({r["dataset"] for r in rows}, key=dataset_key)
    ms = grouped(rows)
    rank = order(rows)
    taught = [m for m in ms if any(r["method"] == m["method"] and r.get("teacher") for r in rows)]
    found = cells(rows)
    out = []
    for spec in SUITE_TABLES:
        if spec.which == "learned" and not any(learns(r) for r in rows):
            continue
        shown_ms = taught if spec.which == "taught" else ms
        keys = [k for c in spec.columns for k in c.keys]
        names = {m["method"] for m in shown_ms}
        if not shown_ms or not any(num(r.get(k)) is not None for r in rows if r["method"] in names for k in keys):
            continue
        lines = [method_line(m, found, datasets, m["method"], is_floor(m), rank[m["method"]]) for m in shown_ms]
        table = grid(lines, per_dataset(datasets, spec.columns, labels=False), "all", False, missing,
                     corner="method", flat=True)
        out.append(entry(spec.title, table, shown(lines), statistic(keys)))
    return out


#: the columns of the per-dataset tables; the first three are ``suite.tex``'s
MAIN_COLUMNS: tuple[Column, ...] = (
    Column("RTE^GT (m)", ("gt/rte_m",)),
    Column("RRE^GT (deg)", ("gt/rre_deg",)),
    Column("RR^GT (%)", ("gt/rr",), lower=False),
    Column("RTE^T (m)", ("teacher/rte_m",)),
    Column("RRE^T (deg)", ("teacher/rre_deg",)),
    Column("MSE^GT x/y/z (m^2)", ("gt/mse_x", "gt/mse_y", "gt/mse_z"), joined=True),
    Column("F1^GT", ("gt/f1",), lower=False),
    Column("MSE^t median", ("step/mse_median",)),
    Column("steps", ("steps/mean",)),
    Column("s / pair", ("time/s_per_pair",)),
    Column("params", ("model/params",), fmt=fmt_thousands),
)


def why(error: str, limit: int = 120) -> str:
    """A cell's error as its line shows it: whole words, at most ``limit`` characters (the rest in its
    error.txt and its ``bench.error`` tag)."""
    error = " ".join(str(error).split())
    return error if len(error) <= limit else error[:limit].rsplit(" ", 1)[0] + " \u2026"


def _cell_line(r: Row, group: int, label: str, lead: tuple[str, ...]) -> Line:
    """One cell as a line of a long table (a cell that did not finish: its status and why)."""
    return Line(label, {("", ""): r}, group=group, lead=lead,
                failed="" if r["status"] == "FINISHED" else f"{r['status']}: {why(r['error']) or 'no reason logged'}",
                floor=is_floor(r), identity=is_identity(r))


def _by_method(drows: Sequence[Row], rows: Sequence[Row]) -> list[Row]:
    """The cells ``drows`` in the page's order (:func:`bench.report.rows.grouped` of all ``rows``)."""
    place = {m["method"]: i for i, m in enumerate(grouped(rows))}
    return sorted(drows, key=lambda r: (place.get(r["method"], len(place)), r["method"]))


def dataset_tables(rows: Sequence[Row], missing: str = MISSING) -> list[dict[str, Any]]:
    """One table per dataset (label), every cell of it a line in the page's order (unmarked but for the
    identity's bar); a cell that did not finish shows its status and error."""
    rank = order(rows)
    by_ds: dict[str, list[Row]] = {}
    for r in rows:
        by_ds.setdefault(r["dataset"], []).append(r)
    out = []
    keys = [k for c in MAIN_COLUMNS for k in c.keys]
    for ds, drows in sorted(by_ds.items(), key=lambda kv: dataset_key(kv[0])):
        sim = " (simulated)" if any(r["simulated"] for r in drows) else ""
        lines = [_cell_line(r, rank.get(r["method"], len(rank)), r["method"], (r["kind"],)) for r in _by_method(drows, rows)]
        table = grid(lines, [Block("", "", MAIN_COLUMNS)], "none", False, missing, corner="method", lead=["kind"],
                     flat=True)
        elsewhere = [f"{r['method']} on {r['train_dataset']}" for r in drows
                     if r.get("train_dataset") and r["train_dataset"] != r.get("dataset_name", ds)]
        out.append(entry(f"{ds}{sim}", table, [r for r in drows if r["status"] == "FINISHED"], statistic(keys),
                         note=f"Trained on another dataset, tested here: {', '.join(elsewhere)}." if elsewhere else ""))
    return out


def latex(rows: Sequence[Row], title: str = "") -> str:
    """``suite.tex``: the first three main columns (RTE^GT, RRE^GT, RR^GT) of every method, one block of them per
    dataset: the Markdown's lines, in its order, with its numbers and marks (:mod:`bench.report.grid`) and the
    method names as logged; a fragment to ``\\input`` (plain LaTeX, no package), its legend under it."""
    datasets = sorted({r["dataset"] for r in rows}, key=dataset_key)
    rank = order(rows)
    found = cells(rows)
    lines = [method_line(m, found, datasets, m["method"], is_floor(m), rank[m["method"]]) for m in grouped(rows)]
    table = grid(lines, per_dataset(datasets, MAIN_COLUMNS[:3]), "all", False, MISSING, corner="Method")
    return "\n".join([f"% bench report{': ' + title if title else ''}",
                      f"% {statistic(['gt/rte_m', 'gt/rr'])}; best of each column in bold (never a floor's; not where "
                      "every value ties or a floor is as good)", latex_table(table),
                      *[tex(text) + "\\par" for text in legend(table)]]) + "\n"
