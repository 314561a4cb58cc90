"""The one page writer: a page (its intro, sections of table entries, figures, LaTeX and CSV) in,
``<stem>.md``, ``<stem>.tex``, ``<stem>.csv``, ``report.json`` and ``index.html`` out, attached to
the runs it was read from. The suite page (:mod:`bench.report.suite`) and the paper's page
(:mod:`bench.report.paper.page`) are both a :class:`Page`.

Markdown: ``# title``, the intro as a list, then each section (``## heading`` and its note, its
tables one level down; a section without a heading puts its tables at ``##``), each table with its
caption (and paper label), the table, its legend, its note and its protocol line; then ``## Figures``;
then the footnotes that list the MLflow runs behind each protocol line. The HTML page
(:mod:`bench.report.html`) holds the same, with every figure embedded and the run ids in a collapsed
block; ``runs.csv`` lists them for machines (one row per table or figure, cell and run).
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from ..api import BenchError
from ..cache import atomic_write_text
from .html import Block, page
from .index import manifest
from .protocol import line, run_ids
from .runs import attach
from .text import legend, markdown_table


@dataclass
class Section:
    """Table entries (:mod:`bench.report.grid`) under one heading (``""``: none) and its note."""

    heading: str
    tables: list[dict[str, Any]]
    note: str = ""


@dataclass
class Page:
    """Everything one render writes. ``figures``: ``[{"path", "title", "caption", "rows", "stat"}]``,
    already drawn into the output folder; ``csv``: its rows (``<stem>.csv``); ``tex``: ``<stem>.tex``."""

    stem: str
    title: str
    html_title: str
    intro: list[str]
    sections: list[Section]
    manifest_title: str
    command: str
    tex: str = ""
    csv: list[dict[str, Any]] = field(default_factory=list)
    figures: list[dict[str, Any]] = field(default_factory=list)


def output_folder(out_dir: str | os.PathLike) -> Path:
    """``out_dir``, created; a file there is refused."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise BenchError(f"bench report --out {out}: that is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    return out


def markdown(p: Page) -> str:
    lines = [f"# {p.title}", ""] + [f"- {s}" for s in p.intro] + [""]
    notes: list[str] = []

    def protocol(title: str, rows: Sequence[dict[str, Any]], stat: str) -> str:
        note = f"runs-{len(notes) + 1}"
        if run_ids(rows):
            notes.append(f"[^{note}]: MLflow runs behind \"{title}\": {', '.join(run_ids(rows))}")
        return line(rows, stat, note)

    for s in p.sections:
        if s.heading:
            lines += [f"## {s.heading}", ""]
        if s.note:
            lines += [s.note, ""]
        level = "###" if s.heading else "##"
        for t in s.tables:
            lines += [f"{level} {t['title']}", ""]
            if t.get("caption"):
                lines += [t["caption"] + (f" (paper label `{t['id']}`)" if t.get("id") else ""), ""]
            lines += markdown_table(t["table"]) + [""]
            lines += [*legend(t["table"]), ""] if legend(t["table"]) else []
            if t.get("note"):
                lines += [t["note"], ""]
            lines += [protocol(t["title"], t["rows"], t["stat"]), ""]
    if p.figures:
        lines += ["## Figures", ""]
        for f in p.figures:
            lines += [f"### {f['title']}", "", f"![{f['title']}]({Path(f['path']).name})", "", f["caption"], "",
                      protocol(f["title"], f["rows"], f["stat"]), ""]
    return "\n".join(lines + [*notes, ""] if notes else lines)


def run_list(p: Page) -> list[dict[str, str]]:
    """``runs.csv``: one row per table or figure, cell and MLflow run behind it."""
    out = []
    items = [(t["title"], t["rows"]) for s in p.sections for t in s.tables] + [(f["title"], f["rows"]) for f in p.figures]
    for title, rows in items:
        for r in rows:
            ids = r.get("run_ids", [r.get("run_id")])
            suites = r.get("suites") or [r.get("suite", "")] * len(ids)
            out += [{"item": title, "method": r.get("method", ""), "dataset": r.get("dataset", ""), "suite": sid or "",
                     "run_id": rid} for sid, rid in zip(suites, ids) if rid]
    return out


def _plain(text: str) -> str:
    """Markdown's code and bold marks taken out (the HTML page shows the text)."""
    return re.sub(r"\*\*|`", "", text)


def html(p: Page) -> str:
    blocks: list[Block] = []
    for s in p.sections:
        if s.heading:
            blocks.append(Block("heading", s.heading))
        if s.note:
            blocks.append(Block("note", s.note))
        for t in s.tables:
            blocks.append(Block("table", t["title"], t["rows"], t["stat"], table=t["table"], caption=t.get("caption", "")))
            blocks += [Block("note", text) for text in legend(t["table"])]
            if t.get("note"):
                blocks.append(Block("note", t["note"]))
    if p.figures:
        blocks.append(Block("heading", "Figures"))
        blocks += [Block("figure", f["title"], f["rows"], f["stat"], image=f["path"], caption=f["caption"])
                   for f in p.figures]
    return page(p.html_title, [_plain(s) for s in p.intro], blocks)


def write(out: Path, p: Page, tracker, runs: Sequence) -> list[Path]:
    """Write page ``p`` into ``out`` (:func:`output_folder`) and attach the files to ``runs``; returns the
    paths written (``index.html`` last)."""
    import pandas as pd

    paths = [atomic_write_text(out / f"{p.stem}.md", markdown(p)),
             atomic_write_text(out / f"{p.stem}.tex", p.tex),
             atomic_write_text(out / f"{p.stem}.csv", pd.DataFrame(p.csv).to_csv(index=False)),
             atomic_write_text(out / "runs.csv", pd.DataFrame(run_list(p), columns=["item", "method", "dataset", "suite",
                                                                                 "run_id"]).to_csv(index=False))]
    paths += [Path(f["path"]) for f in p.figures]
    paths.append(manifest(out, p.manifest_title, runs, paths + [out / "index.html"], p.command))
    paths.append(atomic_write_text(out / "index.html", html(p)))
    attach(tracker, runs, paths)
    return paths
