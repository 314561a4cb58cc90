"""Paper-style wide tables: one row per method, one column group per dataset."""
from __future__ import annotations

import math
import re
from typing import Any, Sequence

#: (section title, [(column title, metric key)], lower_is_better, which rows)
SECTIONS: list[tuple[str, list[tuple[str, str]], bool | tuple[bool, ...], str]] = [
    ("Benchmark (paper Tables \"benchmarks\" and runtime/parameters): RTE^GT (m), RRE^GT (deg), RR^GT (%), "
     "seconds per pair, parameters",
     [("RTE", "gt/rte_m"), ("RRE", "gt/rre_deg"), ("RR", "gt/rr"), ("s", "time/s_per_pair"), ("params", "model/params")],
     (True, True, False, True, True), "learned"),
    ("Registration against the ground truth (paper Tables I and II): RTE^GT (m) / RRE^GT (deg), mean over all pairs",
     [("RTE", "gt/rte_m"), ("RRE", "gt/rre_deg")], True, "all"),
    ("Registration recall RR^GT (%), headline protocol", [("RR", "gt/rr")], False, "all"),
    ("Registration recall under both protocols (%): paper (RTE < 2 m, RRE < 0.6 deg) / GeoTransformer (RRE < 5 deg)",
     [("paper", "gt/rr_paper"), ("geotr.", "gt/rr_geotransformer")], False, "all"),
    ("Medians over all pairs: RTE^GT (m) / RRE^GT (deg)",
     [("RTE med", "gt/rte_m_median"), ("RRE med", "gt/rre_deg_median")], True, "all"),
    ("Against the teacher (paper Table III): RTE^T (m) / RRE^T (deg)",
     [("RTE", "teacher/rte_m"), ("RRE", "teacher/rre_deg")], True, "taught"),
    ("Correspondences against the ground truth (paper Tables VII and IX): F1 / balanced accuracy",
     [("F1", "gt/f1"), ("A", "gt/balanced_acc")], False, "all"),
    ("Predicted moved source against the teacher's, MSE^T (m^2) per axis (paper Table VI)",
     [("x", "teacher/mse_x"), ("y", "teacher/mse_y"), ("z", "teacher/mse_z")], True, "taught"),
    ("Per-step error against the teacher, MSE^t (m^2): median / IQR / outliers (paper Fig. 5)",
     [("med", "step/mse_median"), ("IQR", "step/mse_iqr"), ("out", "step/mse_outliers")], True, "taught"),
    ("Runtime (paper Tables V and XI): seconds per pair / mean steps / training seconds",
     [("s", "time/s_per_pair"), ("steps", "steps/mean"), ("fit s", "time/fit_s")], True, "all"),
]


def _num(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _fmt(v: float | None) -> str:
    if v is None:
        return "n/a"
    a = abs(v)
    if a == 0:
        return "0"
    if a >= 1000 or a < 1e-3:
        return f"{v:.2e}"
    return f"{v:.3f}" if a < 10 else f"{v:.1f}"


def cell_text(row: dict[str, Any] | None, key: str, fmt=None, missing: str = "n/a") -> str:
    """One value as shown: ``missing`` where there is no run, ``n/a`` where the run did not log
    the metric, ``mean ± std`` where several seeds ran (``<key>#std``)."""
    if row is None:
        return missing
    fmt = fmt or _fmt
    v = _num(row.get(key))
    if v is None:
        return "n/a"
    s = fmt(v)
    std = _num(row.get(f"{key}#std"))
    return f"{s} ± {fmt(std)}" if std is not None else s


def table(rows: list[dict[str, Any]], columns: Sequence[tuple[str, str]], lower_is_better: bool | Sequence[bool],
          methods: Sequence[str], datasets: Sequence[str], missing: str = "n/a") -> dict[str, Any]:
    """A wide table: rows = methods, columns = datasets x metrics, best per column marked
    (``lower_is_better``: one flag for every column, or one per column). Returns
    ``{"header": [...], "body": [[(text, best), ...], ...], "rows": the cells it shows}``;
    a (method, dataset) with no finished run shows ``missing``."""
    lower = ([bool(lower_is_better)] * len(columns) if isinstance(lower_is_better, bool)
             else [bool(v) for v in lower_is_better])
    cell = {(r["method"], r["dataset"]): r for r in rows if r.get("status") == "FINISHED"}
    floors = {r["method"] for r in rows if r.get("kind") == "floor"}  # reference rows: never "best"
    header = ["method"] + [f"{ds} {c}" for ds in datasets for c, _ in columns]
    best: dict[tuple[str, str], float] = {}
    for ds in datasets:
        for (_, key), low in zip(columns, lower):
            vals = [_num(cell[(m, ds)].get(key)) for m in methods if (m, ds) in cell and m not in floors]
            vals = [v for v in vals if v is not None and not (key == "model/params" and v == 0)]
            if len(vals) > 1 and key != "step/mse_outliers":
                best[(ds, key)] = min(vals) if low else max(vals)
    body = []
    for m in methods:
        parts = [(m, False)]
        for ds in datasets:
            for _, key in columns:
                r = cell.get((m, ds))
                v = _num(r.get(key)) if r is not None else None
                parts.append((cell_text(r, key, missing=missing),
                              v is not None and best.get((ds, key)) == v and m not in floors))
        body.append(parts)
    shown = [cell[(m, ds)] for m in methods for ds in datasets if (m, ds) in cell]
    return {"header": header, "body": body, "rows": shown}


def mark_of(mark: Any) -> str | None:
    """A cell's mark as ``"best"``, ``"second"`` or None: tables built by :func:`table` mark the
    best with True, the paper's tables (:mod:`bench.report.paper`) with ``"best"`` / ``"second"``."""
    if mark is True or mark == "best":
        return "best"
    if mark == "second":
        return "second"
    return None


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
            cells.append(f"**{s}**" if m == "best" else f"<u>{s}</u>" if m == "second" else s)
        lines.append("| " + " | ".join(cells) + " |")
    return lines


#: LaTeX's special characters and the few symbols the tables use, as LaTeX text
_TEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{",
        "}": r"\}", "~": r"\textasciitilde{}", "\u00b1": r"$\pm$", "\u00d7": r"$\times$", "\u2014": "---",
        "\u2193": r"$\downarrow$", "\u2191": r"$\uparrow$"}


def tex(text: str) -> str:
    """``text`` as LaTeX: special characters escaped, ``X^GT`` as a superscript."""
    out = "".join(_TEX.get(c, c) for c in str(text))
    return re.sub(r"\^([A-Za-z0-9+\-]+)", r"\\textsuperscript{\1}", out)


def latex_table(t: dict[str, Any]) -> str:
    """A plain ``tabular`` as the paper's: best in ``\\textbf``, second in ``\\underline``, column
    groups as ``\\multicolumn`` (``||`` after the first, ``|`` between the others), ``\\hline``
    under the header and where a section starts."""
    header, groups = list(t["header"]), list(t.get("groups") or [])
    first = groups[0][1] if groups else 1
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
                         else tex(s))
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
    return [{k: s for k, (s, _) in zip(keys, parts)} for parts in t["body"]]


def paper_tables(rows: list[dict[str, Any]], method_order: Sequence[str], missing: str = "n/a") -> list[tuple[str, dict[str, Any]]]:
    """Every section that has data: ``[(title, table), ...]`` (see :func:`table`)."""
    datasets = sorted({r["dataset"] for r in rows}, key=_dataset_key)
    present = {r["method"] for r in rows}
    methods = [m for m in method_order if m in present] + sorted(present - set(method_order))
    taught = [m for m in methods if any(r["method"] == m and r.get("teacher") for r in rows)]
    out: list[tuple[str, dict[str, Any]]] = []
    for title, columns, lower, which in SECTIONS:
        if which == "learned":
            ms = [m for m in methods if any(r["method"] == m and r.get("kind") == "learned" for r in rows)]
            if not ms:
                continue
            ms = [m for m in methods if m not in ms] + ms  # the floors and algorithms first, as the paper's table
        else:
            ms = taught if which == "taught" else methods
        keys = [k for _, k in columns]
        if not ms or not any(_num(r.get(k)) is not None for r in rows if r["method"] in ms for k in keys):
            continue
        out.append((title, table(rows, columns, lower, ms, datasets, missing)))
    return out


def _dataset_key(name: str) -> tuple[str, float]:
    base, _, band = name.partition("@")
    try:
        return base, float(band)
    except ValueError:
        return base, -1.0
