"""The one table model: lines (a body row each) x blocks of columns, every cell read from a logged
run's row, best (and second best) marked per column. Every table of every page is built here and
rendered by :mod:`bench.report.text` (Markdown, LaTeX, CSV) and :mod:`bench.report.html`.

A table is ``{"header": [...], "groups": [(label, span), ...], "body": [[(text, mark), ...], ...],
"sections": [line index, ...]}``: ``groups`` are the column groups over the header (empty: a flat
header), a mark is ``"best"``, ``"second"`` or False, and a section starts a new line group (a
rule above it). A page's entry wraps a table with what the page says about it:
``{"id", "title", "caption", "table", "rows" (the logged rows it shows), "stat", "note", "experiment"}``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

Row = dict[str, Any]
Mark = str | bool
#: what a cell with no run shows
MISSING = "\u2014"


def num(v: Any) -> float | None:
    """``v`` as a finite float (None: missing, not a number, or not finite)."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def fmt_value(v: float | None) -> str:
    """A value as every table shows it: 3 decimals under 10, 1 under 1000, else scientific."""
    if v is None:
        return "n/a"
    a = abs(v)
    if a == 0:
        return "0"
    if a >= 1000 or a < 1e-3:
        return f"{v:.2e}"
    return f"{v:.3f}" if a < 10 else f"{v:.1f}"


def fmt_count(v: float) -> str:
    return f"{v:.0f}" if v == int(v) else fmt_value(v)


def fmt_thousands(v: float) -> str:
    return f"{v:,.0f}"


def fmt_with(spec: str) -> Callable[[float], str]:
    """A formatter from a format string (``"{:.3f}"``)."""
    return spec.format


@dataclass(frozen=True)
class Column:
    """One column: a metric (or the mean of several: MSE over x/y/z; with ``joined`` each of them,
    joined by ``/``), scaled, and which way is better (``ranked``: whether it is marked at all)."""

    title: str
    keys: tuple[str, ...]
    lower: bool = True
    scale: float = 1.0
    source: str = ""  # which of a line's cells in the block it reads ("": the block's one)
    fmt: Callable[[float], str] = fmt_value
    ranked: bool = True
    joined: bool = False

    def value(self, row: Row | None) -> float | None:
        if row is None:
            return None
        vals = [num(row.get(k)) for k in self.keys]
        if any(v is None for v in vals):
            return None
        return sum(vals) / len(vals) * self.scale  # type: ignore[arg-type]

    def text(self, row: Row | None, missing: str = MISSING) -> str:
        """As shown: ``missing`` (no run), ``n/a`` (not logged), ``mean ± std`` (several seeds;
        a mean over axes has no std of its own and shows the mean only)."""
        if row is None:
            return missing
        if self.joined:
            vals = [num(row.get(k)) for k in self.keys]
            return "n/a" if any(v is None for v in vals) else "/".join(self.fmt(v * self.scale) for v in vals)
        v = self.value(row)
        if v is None:
            return "n/a"
        std = num(row.get(f"{self.keys[0]}#std")) if len(self.keys) == 1 else None
        return f"{self.fmt(v)} ± {self.fmt(std * self.scale)}" if std is not None else self.fmt(v)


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


def marks(values: Sequence[float | None], lower: bool, second: bool) -> list[Mark]:
    """Best (and, with ``second``, second best) of ``values`` (None: not a candidate); ties share
    a mark; nothing is marked with fewer than two candidates."""
    vals = sorted({v for v in values if v is not None}, reverse=not lower)
    if sum(v is not None for v in values) < 2:
        return [False] * len(values)
    out: list[Mark] = []
    for v in values:
        if v is not None and v == vals[0]:
            out.append("best")
        elif second and v is not None and len(vals) > 1 and v == vals[1]:
            out.append("second")
        else:
            out.append(False)
    return out


def candidate(line: Line, col: Column, row: Row | None) -> float | None:
    """The value a cell competes with for a mark (None: it does not): floors and references never do,
    nor a column that is not ranked, nor a method without parameters in a parameter count."""
    v = col.value(row)
    if line.reference or line.failed or not col.ranked or v is None or (col.keys == ("model/params",) and v == 0):
        return None
    return v


def grid(lines: Sequence[Line], blocks: Sequence[Block], scope: str = "all", second: bool = False,
         missing: str = MISSING, corner: str = "Method", lead: Sequence[str] = (), flat: bool = False) -> dict[str, Any]:
    """The table (see the module's docstring). Marks per column over every line (``scope="all"``), per
    column within each line group (``"group"``), within each block of one line (``"row"``: the paper's
    last/stop pairs), or none (``"none"``). ``lead``: titles of the lines' text columns after the
    corner; ``flat``: no column groups, each column titled ``"<block label> <column title>"``."""
    cols = [(b, c) for b in blocks for c in b.columns]
    rows = [[line.cells.get((b.key, c.source)) for b, c in cols] for line in lines]
    texts = [[line.failed] + [""] * (len(cols) - 1) if line.failed else [c.text(r, missing) for (_, c), r in zip(cols, rs)]
             for line, rs in zip(lines, rows)]
    cand = [[candidate(line, c, r) for (_, c), r in zip(cols, rs)] for line, rs in zip(lines, rows)]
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
        groups = [0] * len(lines) if scope == "all" else [line.group for line in lines]
        for g in dict.fromkeys(groups):
            idx = [i for i, gi in enumerate(groups) if gi == g]
            for j, (_, c) in enumerate(cols):
                for i, m in zip(idx, marks([cand[i][j] for i in idx], c.lower, second)):
                    mk[i][j] = m
    body = [[(line.label, False)] + [(s, False) for s in line.lead] + list(zip(ts, ms))
            for line, ts, ms in zip(lines, texts, mk)]
    sections = [i for i in range(1, len(lines)) if lines[i].group != lines[i - 1].group]
    if flat:
        return {"header": [corner, *lead] + [f"{b.label} {c.title}".strip() for b, c in cols], "groups": [],
                "body": body, "sections": sections}
    return {"header": [corner, *lead] + [c.title for _, c in cols],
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
