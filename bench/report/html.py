"""``index.html``: one self-contained page (inline CSS, PNGs as base64 data URIs, no script,
nothing fetched from a network) with every table and figure of a render, each followed by
its protocol (:mod:`bench.report.protocol`)."""
from __future__ import annotations

import base64
import re
from dataclasses import dataclass, field
from html import escape
from pathlib import Path
from typing import Any, Sequence

from .grid import MISSING, WORSE_SIGN
from .protocol import facts, run_ids, runs_text
from .text import mark_of

CSS = """
body { font: 14px/1.45 system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto; max-width: 1400px;
       padding: 0 1.5em; color: #1a1a1a; }
h1 { font-size: 1.5em; } h2 { margin-top: 2em; border-bottom: 1px solid #ccc; } h3 { font-size: 1.05em; }
table { border-collapse: collapse; margin: .5em 0; font-variant-numeric: tabular-nums; }
th, td { border: 1px solid #d0d0d0; padding: .2em .5em; text-align: right; white-space: nowrap; }
th { background: #f2f2f2; } td:first-child, th:first-child { text-align: left; }
td.best { font-weight: bold; } td.second { text-decoration: underline; } td.worse { color: #8a6d00; }
td.missing { color: #999; text-align: center; }
th.group { text-align: center; } tr.section td { border-top: 2px solid #777; }
tr.failed td { color: #a00; }
.scroll { overflow-x: auto; }
.protocol { font-size: .85em; color: #444; margin: .2em 0 1.5em; }
.protocol dt { display: inline; font-weight: 600; } .protocol dd { display: inline; margin: 0 .8em 0 .2em; }
.protocol details { display: inline-block; vertical-align: top; }
.protocol details code { display: block; font-size: .9em; word-break: break-all; max-width: 1100px; }
figure { margin: 1em 0 2em; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption, p.caption { font-size: .9em; } p.caption { max-width: 1100px; }
nav ol { columns: 2; font-size: .9em; }
"""

@dataclass
class Block:
    """One table or figure of the page, with the cells (rows) behind it."""

    kind: str  # "table" | "figure" | "heading" | "note"
    title: str
    rows: Sequence[dict[str, Any]] = field(default_factory=list)
    stat: str = ""
    table: dict[str, Any] | None = None
    image: Path | None = None
    caption: str = ""


def _id(text: str, seen: set[str]) -> str:
    base = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")[:60] or "section"
    out, i = base, 2
    while out in seen:
        out, i = f"{base}-{i}", i + 1
    seen.add(out)
    return out


def _table(t: dict[str, Any]) -> str:
    """A table as HTML: column groups (``t["groups"]``, where there are any) as a first header row
    with colspans, best values bold and second best underlined (their ``class``), and a rule above
    each row that starts a section (``t["sections"]``)."""
    head = "".join(f"<th>{escape(h)}</th>" for h in t["header"])
    groups = t.get("groups") or []
    if groups:
        top = "".join(f'<th class="group" colspan="{span}">{escape(label)}</th>' if i else
                      f'<th colspan="{span}">{escape(label)}</th>' for i, (label, span) in enumerate(groups))
        head = f"<tr>{top}</tr><tr>{head}</tr>"
    else:
        head = f"<tr>{head}</tr>"
    sections = set(t.get("sections") or [])
    body = []
    for i, parts in enumerate(t["body"]):
        row_cls = ["failed"] if any(s.startswith("FAILED") or s.startswith("KILLED") for s, _ in parts[1:2]) else []
        if i in sections:
            row_cls.append("section")
        cells = []
        for s, mark in parts:
            c = mark_of(mark) or ("missing" if s in (MISSING, "n/a") else "")
            attr = f' class="{c}"' if c else ""
            cells.append(f"<td{attr}>{escape(s + (WORSE_SIGN if c == 'worse' else ''))}</td>")
        cls = f' class="{" ".join(row_cls)}"' if row_cls else ""
        body.append(f"<tr{cls}>{''.join(cells)}</tr>")
    return f'<div class="scroll"><table><thead>{head}</thead><tbody>{"".join(body)}</tbody></table></div>'


def _protocol(rows: Sequence[dict[str, Any]], stat: str) -> str:
    """The protocol (:func:`bench.report.protocol.facts`), the MLflow run ids collapsed in a ``<details>`` block."""
    items = [f"<dt>{escape(k)}:</dt><dd>{escape(v)}</dd>" for k, v in facts(rows, stat)]
    ids = run_ids(rows)
    if ids:
        items.append(f'<dt>runs:</dt><dd><details><summary>{escape(runs_text(rows, "runs.csv"))}</summary>'
                     f'<code>{escape(" ".join(ids))}</code></details></dd>')
    return f'<dl class="protocol">{"".join(items)}</dl>'


def data_uri(path: Path) -> str:
    data = Path(path).read_bytes()
    if not data.startswith(b"\x89PNG\r\n\x1a\n"):
        raise ValueError(f"{path} is not a PNG")
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def page(title: str, intro: Sequence[str], blocks: Sequence[Block]) -> str:
    """The whole page as text."""
    seen: set[str] = set()
    toc, body = [], []
    for b in blocks:
        if b.kind == "heading":
            body.append(f"<h2>{escape(b.title)}</h2>")
            continue
        if b.kind == "note":
            body.append(f"<p>{escape(b.title)}</p>")
            continue
        anchor = _id(b.title, seen)
        toc.append(f'<li><a href="#{anchor}">{escape(b.title)}</a></li>')
        if b.kind == "table":
            assert b.table is not None
            caption = f'<p class="caption">{escape(b.caption)}</p>' if b.caption else ""
            body.append(f'<section id="{anchor}"><h3>{escape(b.title)}</h3>{caption}{_table(b.table)}'
                        f"{_protocol(b.rows, b.stat)}</section>")
        else:
            assert b.image is not None
            body.append(f'<section id="{anchor}"><h3>{escape(b.title)}</h3><figure>'
                        f'<img src="{data_uri(b.image)}" alt="{escape(b.title)}">'
                        f"<figcaption>{escape(b.caption)}</figcaption></figure>{_protocol(b.rows, b.stat)}</section>")
    intro_html = "".join(f"<li>{escape(s)}</li>" for s in intro)
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{escape(title)}</title>"
            f"<style>{CSS}</style></head><body><h1>{escape(title)}</h1><ul>{intro_html}</ul>"
            f"<nav><ol>{''.join(toc)}</ol></nav>{''.join(body)}</body></html>\n")
