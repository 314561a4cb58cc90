"""A table (:mod:`bench.report.grid`) as text: Markdown, LaTeX and CSV rows (the HTML is
:mod:`bench.report.html`'s)."""
from __future__ import annotations

import re
import unicodedata
from typing import Any

from .grid import WORSE_LEGEND, WORSE_SIGN


def mark_of(mark: Any) -> str | None:
    """A cell's mark as ``"best"``, ``"second"``, ``"worse"`` (no better than the identity) or None (unmarked)."""
    return mark if mark in ("best", "second", "worse") else None


def legend(t: dict[str, Any]) -> list[str]:
    """The legend lines of the marks a table holds that its caption cannot know of (the identity's bar)."""
    return [WORSE_LEGEND] if any(mark_of(m) == "worse" for parts in t["body"] for _, m in parts) else []


def column_names(t: dict[str, Any]) -> list[str]:
    """One name per column: the header, prefixed with its column group (``"synthetic RTE"``)
    where the table has groups (``t["groups"]``: ``[(label, span), ...]``)."""
    header = list(t["header"])
    groups = t.get("groups") or []
    if not groups:
        return header
    labels: list[str] = []
    for label, span in groups:
        labels += [label] * span
    return [f"{g} {h}".strip() if g else h for g, h in zip(labels, header)]


def markdown_table(t: dict[str, Any]) -> list[str]:
    """Markdown lines of a table (best values in **bold**, second best <u>underlined</u>; column
    groups, where there are any, prefix their columns' titles)."""
    names = column_names(t)
    lines = ["| " + " | ".join(names) + " |", "|---|" + "---|" * (len(names) - 1)]
    for parts in t["body"]:
        cells = []
        for s, mark in parts:
            m = mark_of(mark)
            cells.append(f"**{s}**" if m == "best" else f"<u>{s}</u>" if m == "second"
                         else f"{s}{WORSE_SIGN}" if m == "worse" else s)
        lines.append("| " + " | ".join(cells) + " |")
    return lines


#: LaTeX's special characters and the few symbols the tables use, as LaTeX text
_TEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{",
        "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "<": r"$<$", ">": r"$>$", "|": r"$|$",
        "\u00b1": r"$\pm$", "\u00d7": r"$\times$", "\u2014": "---", "\u2013": "--", "\u2193": r"$\downarrow$",
        "\u2191": r"$\uparrow$", "\u2020": r"$^\dagger$", "\u2264": r"$\leq$", "\u2265": r"$\geq$",
        "\u2248": r"$\approx$", "\u2192": r"$\rightarrow$", "\u00b7": r"$\cdot$", "\u00b0": r"$^\circ$",
        "\u00b2": r"$^2$", "\u00b3": r"$^3$", "\u2212": "-", "\u2019": "'", "\u201c": "``", "\u201d": "''"}
#: ``X^GT``, ``m^2``, ``10^-2``: a superscript, set in math mode
_SUP = re.compile(r"\^([A-Za-z0-9+\-]+)")


def _tex_char(c: str) -> str:
    if c in _TEX:
        return _TEX[c]
    if ord(c) < 128:
        return c
    plain = unicodedata.normalize("NFKD", c).encode("ascii", "ignore").decode()  # an accented letter: its letter
    return plain or "?"


def tex(text: str) -> str:
    """``text`` as LaTeX that compiles with no package: special characters escaped (a method's name keeps its
    underscores, ``o3d\\_gicp``), ``X^GT`` as ``X$^{GT}$``, symbols in math mode, any other character that is
    not ASCII as its letter."""
    parts, last = [], 0
    for m in _SUP.finditer(str(text)):
        parts.append("".join(_tex_char(c) for c in str(text)[last:m.start()]))
        parts.append(f"$^{{{m.group(1)}}}$")
        last = m.end()
    parts.append("".join(_tex_char(c) for c in str(text)[last:]))
    return "".join(parts)


def latex_table(t: dict[str, Any]) -> str:
    """A plain ``tabular`` as the paper's: best in ``\\textbf``, second in ``\\underline``, column
    groups as ``\\multicolumn`` (``||`` after the first, ``|`` between the others), ``\\hline``
    under the header and where a section starts."""
    header, groups = list(t["header"]), list(t.get("groups") or [])
    first = groups[0][1] if groups else 1 + int(t.get("lead") or 0)  # the label (and text) columns
    spans = [span for _, span in groups[1:]] if groups else [len(header) - first]
    seps = ["||" if i == 0 and len(spans) > 1 else "|" for i in range(len(spans) - 1)] + [""]
    spec = "l" * first + "|" + "".join("c" * span + sep for span, sep in zip(spans, seps))
    lines = [f"\\begin{{tabular}}{{{spec}}}"]
    if groups:
        label = tex(groups[0][0])
        cells = [label if first == 1 else f"\\multicolumn{{{first}}}{{l|}}{{{label}}}"]
        cells += [f"\\multicolumn{{{span}}}{{c{sep}}}{{{tex(g)}}}" for (g, span), sep in zip(groups[1:], seps)]
        lines.append(" & ".join(cells) + " \\\\")
    lines.append(" & ".join(tex(h) for h in header) + " \\\\ \\hline")
    sections = set(t.get("sections") or [])
    for i, parts in enumerate(t["body"]):
        if i in sections:
            lines.append("\\hline")
        cells = []
        for s, mark in parts:
            m = mark_of(mark)
            cells.append(f"\\textbf{{{tex(s)}}}" if m == "best" else f"\\underline{{{tex(s)}}}" if m == "second"
                         else tex(s + WORSE_SIGN) if m == "worse" else tex(s))
        lines.append(" & ".join(cells) + " \\\\")
    lines.append("\\end{tabular}")
    return "\n".join(lines)


def csv_rows(t: dict[str, Any]) -> list[dict[str, str]]:
    """One dict per body row, ``{column name: text as shown}`` (see :func:`column_names`)."""
    names = column_names(t)
    seen: dict[str, int] = {}
    keys = []
    for n in names:  # a name twice (two groups with one label) gets a count
        seen[n] = seen.get(n, 0) + 1
        keys.append(n if seen[n] == 1 else f"{n} ({seen[n]})")
    return [{k: s + (WORSE_SIGN if mark_of(m) == "worse" else "") for k, (s, m) in zip(keys, parts)}
            for parts in t["body"]]
