"""The paper's ablations: Tables XIII (processors) and XIV (hint configurations), and the statistics
behind its teacher-forcing figure (``fig:ablation_teacher``)."""
from __future__ import annotations

from typing import Any, Mapping, Sequence

from ..grid import Block, Column, Line, fmt_count, grid, num
from ..rows import Row, cells, datasets_of, is_nar, is_plus, methods, per_dataset, setting, standins
from .algorithms import MEANS, MSE_GT, MSE_T, paper_entry

#: the processors in the paper's order, as it names them
PROCESSORS = {"pgn": "PGN", "gat": "GAT-Full", "triplet_mpnn": "Triplet-MPNN", "gatv2": "GATv2-Full", "mpnn": "MPNN"}
#: the hint configurations in the paper's order (each is its own label)
HINT_ORDER = ("P2", "P12", "P1I", "P1I2")


def _ablation(rows: Sequence[Row], key: str, order: Sequence[str], groups: tuple[str, str],
              names: Mapping[str, str]) -> tuple[list[Line], list[Block], list[str]]:
    """Lines per value of the NAR setting ``key`` (one block of lines per dataset; the values of ``order``
    first, in its order, each labelled ``names.get(value, value)``): its + model's MSE^GT, F1^GT, A^GT and its
    model's MSE^T, F1^T, A^T."""
    datasets = datasets_of(rows)
    found = cells(rows)
    nar = [m for m in methods(rows) if is_nar(m) and setting(m, key)]
    present = list(dict.fromkeys(setting(m, key) for m in nar))
    values = [v for v in order if v in present] + [v for v in present if v not in order]
    lines = []
    for g, ds in enumerate(datasets):
        for v in values:
            line = Line(names.get(v, v) + (f" ({ds})" if len(datasets) > 1 else ""), group=g)
            for part, plus in (("plus", True), ("base", False)):
                hits = [found[(m["method"], ds)] for m in nar
                        if setting(m, key) == v and is_plus(m) == plus and (m["method"], ds) in found]
                line.cells[(part, "")] = hits[0] if hits else None
            lines.append(line)
    blocks = [Block(groups[0], "plus", (Column("MSE^GT", MSE_GT), Column("F1^GT", ("gt/f1",), False),
                                        Column("A^GT", ("gt/balanced_acc",), False))),
              Block(groups[1], "base", (Column("MSE^T", MSE_T), Column("F1^T", ("teacher/f1",), False),
                                        Column("A^T", ("teacher/balanced_acc",), False)))]
    return lines, blocks, datasets


def _ablation_table(rows: Sequence[Row], missing: str, experiment: str, key: str, order: Sequence[str],
                    groups: tuple[str, str], tab_id: str, title: str, what: str, second: bool,
                    names: Mapping[str, str] | None = None) -> list[dict[str, Any]]:
    """Tables XIII and XIV: one line per setting of ``key``, the + model's and the plain model's scores."""
    lines, blocks, datasets = _ablation(rows, key, order, groups, names or {})
    if not lines:
        return []
    marks_text = "best in bold" + (", second underlined" if second else "")
    return [paper_entry(tab_id, title,
                        f"Per {what}: the + model's mean MSE^GT (m^2, mean of x/y/z), F1^GT and balanced accuracy A^GT, "
                        f"and the model's (no ground-truth step) mean MSE^T, F1^T and A^T; {marks_text}"
                        f"{' within each dataset' if len(datasets) > 1 else ''}. " + standins(datasets, rows),
                        grid(lines, blocks, "group", second, missing, corner=what.split()[0].capitalize()), lines,
                        MEANS + " (MSE: mean of the three axes' means)", experiment)]


def processors(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    return _ablation_table(rows, missing, experiment, "processor", list(PROCESSORS), ("NAR-P2Pv2+", "NAR-P2Pv2"),
                           "tab:ablation_model", "Table XIII (tab:ablation_model): processors", "processor", False,
                           PROCESSORS)


def hints(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    return _ablation_table(rows, missing, experiment, "hints", HINT_ORDER, ("NAR-P2P+", "NAR-P2P"), "tab:ablation_hints",
                           "Table XIV (tab:ablation_hints): hint configurations", "hints configuration", True)


def teacher_forcing(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    """The statistics of the paper's teacher-forcing figure: MSE^t median, IQR and outliers per P_T."""
    datasets = datasets_of(rows)
    found = cells(rows)
    nar = [m for m in methods(rows) if is_nar(m) and setting(m, "teacher_forcing")]
    keys = list(dict.fromkeys((setting(m, "teacher_forcing"), is_plus(m)) for m in nar))
    keys.sort(key=lambda k: (num(k[0]) if num(k[0]) is not None else float("inf"), k[1]))
    plus_and_not = len({p for _, p in keys}) > 1
    lines = []
    for tf, plus in keys:
        line = Line(f"P_T = {tf}" + (" (+)" if plus_and_not and plus else ""))
        for ds in datasets:
            hits = [found[(m["method"], ds)] for m in nar
                    if (setting(m, "teacher_forcing"), is_plus(m)) == (tf, plus) and (m["method"], ds) in found]
            line.cells[(ds, "")] = hits[0] if hits else None
        lines.append(line)
    if not lines:
        return []
    cols = (Column("median", ("step/mse_median",)), Column("IQR", ("step/mse_iqr",)),
            Column("outliers", ("step/mse_outliers",), fmt=fmt_count))
    return [paper_entry("fig:ablation_teacher", "Fig. ablation_teacher: MSE^t per teacher-forcing probability",
                        "The paper shows box plots only: here their median, interquartile range and number of outliers "
                        "(1.5 IQR) of the per-step MSE^t (m^2) of each model's steps against its teacher's, per "
                        "teacher-forcing probability P_T; best in bold, second underlined. " + standins(datasets, rows),
                        grid(lines, per_dataset(datasets, cols), "all", True, missing, corner="P_T"), lines,
                        "statistics of every model step of every test pair", experiment)]
