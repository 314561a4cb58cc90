"""The one table model: lines (a body row each) x blocks of columns, every cell read from a logged
run's row, best (and second best) marked per column. Every table of every page is built here and
rendered by :mod:`bench.report.text` (Markdown, LaTeX, CSV) and :mod:`bench.report.html`.

A table is ``{"header": [...], "groups": [(label, span), ...], "body": [[(text, mark), ...], ...],
"sections": [line index, ...]}``: ``groups`` are the column groups over the header (empty: a flat
header; a flat table has ``"lead"``, its count of text columns after the label), a mark is ``"best"``,
``"second"``, ``"worse"`` (no better than the identity floor) or False,
and a section starts a new line group (a rule above it). A page's entry wraps a table with what the
page says about it: ``{"id", "title", "caption", "table", "rows" (the logged rows it shows), "stat",
"note", "experiment"}``.

The rules every table follows:

* **Failed pairs.** A column of a per-pair mean (RTE, RRE, MSE, scores) reads the mean over the pairs
  within the failure bound (``<metric>_bounded``, :func:`bench.metrics.bounded`) where the run logged it,
  with the count of failed pairs beside the value; the mean over all pairs stays in the CSV.
* **One number format per column**, chosen by the column's largest value (:func:`number_format`); a
  column titled ``x10^k`` raises ``k`` where its values would need more than three digits before the point.
* **Best** is marked only where it means something: not where every candidate ties, not where a floor
  (in an accuracy column: a ``gt/`` or ``teacher/`` metric) is as good or better, and in a column of
  per-pair means only among the cells with the fewest failed pairs. Values are compared as shown.
* **No better than the identity.** In an accuracy column, a method's cell that does not beat the identity
  floor's (as shown) is marked ``"worse"`` (rendered with :data:`WORSE_SIGN`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from ..metrics import PAIR_METRICS

Row = dict[str, Any]
Mark = str | bool
#: what a cell with no run shows
MISSING = "\u2014"
#: what follows a cell that does not beat the identity floor, and the legend line that says so
WORSE_SIGN = "\u2020"
WORSE_LEGEND = f"{WORSE_SIGN}: no better than the identity floor (registering nothing) on that column, as shown"
#: the metric prefixes of accuracy columns: against the ground truth and against the teacher
ACCURACY = ("gt/", "teacher/")


def num(v: Any) -> float | None:
    """``v`` as a finite float (None: missing, not a number, or not finite)."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def fmt_value(v: float | None) -> str:
    """One value on its own (a caption, a title): 3 decimals under 10, 1 under 1000, else scientific. A
    table's columns use :func:`number_format` instead."""
    if v is None:
        return "n/a"
    a = abs(v)
    if a == 0:
        return "0"
    if a >= 1000 or a < 1e-3:
        return f"{v:.2e}"
    return f"{v:.3f}" if a < 10 else f"{v:.1f}"


def number_format(values: Sequence[float | None]) -> Callable[[float], str]:
    """The one format of a column holding ``values``, from its largest magnitude: 3 decimals under 10, 2 under
    100, 1 under 1000, none under 10^5; scientific at or above 10^5, or where every value is under 0.01
    (``"0"`` for a column of zeros)."""
    top = max((abs(v) for v in values if v is not None), default=0.0)
    if top == 0:
        return "{:.0f}".format
    if top >= 1e5 or top < 1e-2:
        return "{:.2e}".format
    return f"{{:.{3 if top < 10 else 2 if top < 100 else 1 if top < 1000 else 0}f}}".format


def fmt_count(v: float) -> str:
    return f"{v:.0f}" if v == int(v) else fmt_value(v)


def fmt_thousands(v: float) -> str:
    return f"{v:,.0f}"


def fmt_with(spec: str) -> Callable[[float], str]:
    """A formatter from a format string (``"{:.3f}"``)."""
    return spec.format


def bounded_key(key: str) -> tuple[str, str] | None:
    """``(mean over the pairs within the bound, failed pairs)`` keys of a per-pair mean metric (``gt/rte_m`` ->
    ``gt/rte_m_bounded``, ``gt/failed_bounded``); None for any other metric."""
    prefix, _, metric = key.rpartition("/")
    if f"{prefix}/" not in ACCURACY or metric not in PAIR_METRICS:
        return None
    return f"{key}_bounded", f"{prefix}/failed_bounded"


@dataclass(frozen=True)
class Column:
    """One column: a metric (or the mean of several: MSE over x/y/z; with ``joined`` each of them,
    joined by ``/``), which way is better (``ranked``: whether it is marked at all), its format (None:
    :func:`number_format` over the column) and, for a column titled ``x10^power``, that power (the values
    are shown divided by 10^power; the power is raised where they would need 4+ digits)."""

    title: str
    keys: tuple[str, ...]
    lower: bool = True
    power: int | None = None
    source: str = ""  # which of a line's cells in the block it reads ("": the block's one)
    fmt: Callable[[float], str] | None = None
    ranked: bool = True
    joined: bool = False

    @property
    def accuracy(self) -> bool:
        """A column of errors or scores against a reference (floors compete in it; the identity is its bar)."""
        return all(k.startswith(ACCURACY) for k in self.keys)

    def key(self, row: Row, key: str) -> str:
        """The metric ``key`` reads in ``row``: its bounded mean where the run logged one (it logged the
        failed count), else ``key`` (a run from before, a metric that has none)."""
        b = bounded_key(key)
        return b[0] if b is not None and num(row.get(b[1])) is not None else key

    def failed(self, row: Row | None) -> float | None:
        """Pairs of ``row`` that count as failed in this column (None: not a column of bounded means, or the
        run did not log the count)."""
        b = bounded_key(self.keys[0]) if row is not None else None
        return num(row.get(b[1])) if b is not None else None  # type: ignore[union-attr]

    def values(self, row: Row | None, power: int = 0) -> list[float | None]:
        """Each key's value as shown (divided by 10^power)."""
        if row is None:
            return []
        return [None if (v := num(row.get(self.key(row, k)))) is None else v / 10.0 ** power for k in self.keys]

    def value(self, row: Row | None, power: int = 0) -> float | None:
        vals = self.values(row, power)
        if not vals or any(v is None for v in vals):
            return None
        return sum(vals) / len(vals)  # type: ignore[arg-type]

    def text(self, row: Row | None, missing: str = MISSING, fmt: Callable[[float], str] | None = None,
             power: int = 0) -> str:
        """As shown: ``missing`` (no run), ``n/a`` (not logged), ``mean ± std`` (several seeds; a mean over
        axes has no std of its own and shows the mean only), then ``(N failed)`` where pairs failed."""
        if row is None:
            return missing
        f = fmt or self.fmt or fmt_value
        if self.joined:
            vals = self.values(row, power)
            out = "n/a" if any(v is None for v in vals) else "/".join(f(v) for v in vals)  # type: ignore[arg-type]
        else:
            v = self.value(row, power)
            if v is None:
                return "n/a"
            std = num(row.get(f"{self.key(row, self.keys[0])}#std")) if len(self.keys) == 1 else None
            out = f"{f(v)} ± {f(std / 10.0 ** power)}" if std is not None else f(v)
        n = self.failed(row)
        return f"{out} ({fmt_count(n)} failed)" if n else out

    def header(self, power: int | None) -> str:
        return f"{self.title} (\u00d710^{power})" if power else self.title


@dataclass(frozen=True)
class Block:
    """A column group: its label, the key of the line's cells it reads, its columns."""

    label: str
    key: str
    columns: tuple[Column, ...]


@dataclass
class Line:
    """A body row: its label, its cells ``{(block key, column source): row or None}``."""

    label: str
    cells: dict[tuple[str, str], Row | None] = field(default_factory=dict)
    reference: bool = False  # floors and reference rows: never marked
    group: int = 0  # marks are compared within a group where the table says so; a new group starts a section
    lead: tuple[str, ...] = ()  # text cells after the label (a table's ``lead`` columns)
    failed: str = ""  # a run that did not finish: this text in the first column, the others blank
    floor: bool = False  # a floor: never marked; a best that does not beat it is not marked either
    identity: bool = False  # the identity floor: a method's cell that does not beat it is marked "worse"


def marks(values: Sequence[float | None], lower: bool, second: bool, bar: float | None = None) -> list[Mark]:
    """Best (and, with ``second``, second best) of ``values`` (None: not a candidate); ties share a mark;
    nothing is marked with fewer than two candidates, or where every candidate ties; with ``bar`` (the best
    floor's value), only a value strictly better than it."""
    cands = [v for v in values if v is not None]
    vals = sorted(set(cands), reverse=not lower)
    if len(cands) < 2 or len(vals) < 2:
        return [False] * len(values)

    def beats(v: float) -> bool:
        return bar is None or (v < bar if lower else v > bar)

    out: list[Mark] = []
    for v in values:
        if v is not None and v == vals[0] and beats(v):
            out.append("best")
        elif second and v is not None and v == vals[1] and beats(v):
            out.append("second")
        else:
            out.append(False)
    return out


def candidate(line: Line, col: Column, row: Row | None, power: int = 0) -> float | None:
    """The value a cell competes with for a mark (None: it does not): floors and references never do,
    nor a column that is not ranked, nor a method without parameters in a parameter count."""
    v = col.value(row, power)
    if (line.reference or line.floor or line.failed or not col.ranked or v is None
            or (col.keys == ("model/params",) and v == 0)):
        return None
    return v


def as_shown(v: float | None, fmt: Callable[[float], str]) -> float | None:
    """``v`` rounded as the column shows it (marks compare what a reader sees)."""
    if v is None:
        return None
    try:
        return float(fmt(v).replace(",", ""))
    except ValueError:
        return v


def column_power(col: Column, rows: Sequence[Row | None]) -> int:
    """A ``x10^k`` column's power: its own, raised (or lowered) so that the largest value shown is under 1000
    (and at least 0.01); 0 for any other column."""
    if col.power is None:
        return 0
    top = max((abs(v) for r in rows for v in col.values(r, col.power) if v is not None), default=0.0)
    if top == 0 or 1e-2 <= top < 1e3:
        return col.power
    return col.power + math.floor(math.log10(top))


def best_of(values: Sequence[float | None], lower: bool) -> float | None:
    vals = [v for v in values if v is not None]
    return (min(vals) if lower else max(vals)) if vals else None


def _bar(lines: Sequence[Line], col: Sequence[float | None], idx: Sequence[int], kind: str, lower: bool) -> float | None:
    """The best value of the ``kind`` lines (``floor`` or ``identity``) a cell of the lines ``idx`` must beat: those
    among ``idx`` where there are any (a table of one group per dataset), else every one (floors in a group of
    their own)."""
    of = [i for i, line in enumerate(lines) if getattr(line, kind) and not line.failed]
    mine = [i for i in of if i in idx] or of
    return best_of([col[i] for i in mine], lower)


def _fewest_failed(idx: Sequence[int], cand: list[float | None], failed: list[float | None]) -> list[float | None]:
    """``cand`` of the lines ``idx``, those with more failed pairs than the fewest left out (None)."""
    least = min((failed[i] or 0.0 for i in idx if cand[i] is not None), default=0.0)
    return [cand[i] if (failed[i] or 0.0) <= least else None for i in idx]


def grid(lines: Sequence[Line], blocks: Sequence[Block], scope: str = "all", second: bool = False,
         missing: str = MISSING, corner: str = "Method", lead: Sequence[str] = (), flat: bool = False) -> dict[str, Any]:
    """The table (see the module's docstring). Marks per column over every line (``scope="all"``), per
    column within each line group (``"group"``), within each block of one line (``"row"``: the paper's
    last/stop pairs), or none (``"none"``; the identity's mark still). ``lead``: titles of the lines' text
    columns after the corner; ``flat``: no column groups, each column titled ``"<block label> <column title>"``."""
    cols = [(b, c) for b in blocks for c in b.columns]
    rows = [[line.cells.get((b.key, c.source)) for b, c in cols] for line in lines]
    live = [i for i, line in enumerate(lines) if not line.failed]
    powers = [column_power(c, [rows[i][j] for i in live]) for j, (_, c) in enumerate(cols)]
    fmts = [c.fmt or number_format([c.value(rows[i][j], powers[j]) for i in live]
                                   + [v for i in live for v in (c.values(rows[i][j], powers[j]) if c.joined else [])])
            for j, (_, c) in enumerate(cols)]
    texts = [[line.failed] + [""] * (len(cols) - 1) if line.failed
             else [c.text(r, missing, fmts[j], powers[j]) for j, ((_, c), r) in enumerate(zip(cols, rs))]
             for line, rs in zip(lines, rows)]
    shown_at = [[as_shown(cols[j][1].value(rows[i][j], powers[j]), fmts[j]) for j in range(len(cols))]
                for i in range(len(lines))]
    cand = [[as_shown(candidate(line, c, r, powers[j]), fmts[j]) for j, ((_, c), r) in enumerate(zip(cols, rs))]
            for line, rs in zip(lines, rows)]
    groups = [line.group for line in lines]
    mk: list[list[Mark]] = [[False] * len(cols) for _ in lines]
    if scope == "row":
        for i in range(len(lines)):
            j = 0
            for b in blocks:
                n = len(b.columns)
                for k, m in enumerate(marks(cand[i][j:j + n], b.columns[0].lower, second)):
                    mk[i][j + k] = m
                j += n
    elif scope != "none":
        scopes = [0] * len(lines) if scope == "all" else groups
        for j, (_, c) in enumerate(cols):
            failed = [c.failed(rows[i][j]) for i in range(len(lines))]
            for g in dict.fromkeys(scopes):
                idx = [i for i, gi in enumerate(scopes) if gi == g]
                bar = _bar(lines, [shown_at[i][j] for i in range(len(lines))], idx, "floor", c.lower) if c.accuracy else None
                col_cand = _fewest_failed(idx, [cand[i][j] for i in range(len(lines))], failed)
                for i, m in zip(idx, marks(col_cand, c.lower, second, bar)):
                    mk[i][j] = m
    for j, (_, c) in enumerate(cols):  # the identity's bar, in every scope
        if not c.accuracy or not c.ranked:
            continue
        col = [shown_at[i][j] for i in range(len(lines))]
        for i, line in enumerate(lines):
            bar = _bar(lines, col, [k for k, g in enumerate(groups) if g == groups[i]], "identity", c.lower)
            v = col[i]
            if bar is not None and not (line.floor or line.failed or v is None or mk[i][j]) \
                    and not (v < bar if c.lower else v > bar):
                mk[i][j] = "worse"
    body = [[(line.label, False)] + [(s, False) for s in line.lead] + list(zip(ts, ms))
            for line, ts, ms in zip(lines, texts, mk)]
    sections = [i for i in range(1, len(lines)) if lines[i].group != lines[i - 1].group]
    heads = [c.header(p) for (_, c), p in zip(cols, powers)]
    if flat:
        return {"header": [corner, *lead] + [f"{b.label} {h}".strip() for (b, _), h in zip(cols, heads)],
                "groups": [], "body": body, "sections": sections, "lead": len(lead)}
    return {"header": [corner, *lead] + heads,
            "groups": [("", 1 + len(lead))] + [(b.label, len(b.columns)) for b in blocks],
            "body": body, "sections": sections}


def shown(lines: Sequence[Line]) -> list[Row]:
    """The rows a table shows, each once."""
    out: dict[int, Row] = {}
    for line in lines:
        for r in line.cells.values():
            if r is not None:
                out.setdefault(id(r), r)
    return list(out.values())


def entry(title: str, table: dict[str, Any], rows: Sequence[Row], stat: str, caption: str = "", tab_id: str = "",
          experiment: str = "", note: str = "") -> dict[str, Any]:
    """A page's entry for ``table`` (see the module's docstring)."""
    return {"id": tab_id, "title": title, "caption": caption, "table": table, "rows": list(rows), "stat": stat,
            "note": note, "experiment": experiment}
