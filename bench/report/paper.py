"""Every table of the paper (``nar-icp.tex``), laid out as the paper lays them out, from the rows
of logged runs: rows in, table structures out (render them with :func:`bench.report.tables.markdown_table`,
:func:`~bench.report.tables.latex_table`, :func:`~bench.report.tables.csv_rows` or the HTML page).

``paper_tables(rows_by_table)`` takes the rows of each experiment (table config) by its name:

* ``algorithms``: Tables II, IV, VIII, IX (``tab:y_good``, ``tab:y_icp_rte_rre``, ``tab:mse_pred``,
  ``tab:class_pred``);
* ``ground_truth_step``: Tables III, XI, XII (``tab:y_gt_rte_rre``, ``tab:mse_optimisation``,
  ``tab:classification``);
* ``termination``: Tables VII and X (``tab:time``, with the teachers' rows of ``algorithms`` where the
  termination suite has none, and ``tab:terminations``);
* ``benchmarks`` (or ``benchmarks_cpu``): Tables V and VI (``tab:benchmarks``,
  ``tab:learned_runtime_params_transposed``);
* ``ablation_processors``, ``ablation_hints``: Tables XIII and XIV; ``ablation_teacher_forcing``: the
  box statistics behind the paper's figure ``fig:ablation_teacher``.

Table numbers count the paper's tables in the order of its source (Table I is its probes table).
An experiment that is absent gives none of its tables; a (method, dataset) with no finished run shows
``missing``, a run that did not log a metric ``n/a``. Floor rows are never marked best.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

from .tables import _dataset_key, _fmt, _num

Row = dict[str, Any]
Mark = str | bool

TEACHERS = ("p2p_icp", "p2l_icp", "g_icp")
#: the paper's learned baselines, in its order
LEARNED = ("geotransformer_lite", "predator_lite", "difficp", "dgr", "dcp")
#: every known method in the paper's order (variants of a method follow it)
ORDER = ("identity", "constant_motion", "descriptor_match", "icp_one_step", "p2p_icp", "naricp_p2pv1", "naricp_p2pv1_plus",
         "naricp_p2pv2", "naricp_p2pv2_plus", "nar_clrs", "nar_clrs_reference", "p2l_icp", "naricp_p2l", "naricp_p2l_plus", "g_icp",
         "naricp_gicp", "naricp_gicp_plus") + LEARNED
LABELS = {"icp_one_step": "One ICP step", "p2p_icp": "P2P-ICP", "p2l_icp": "P2L-ICP", "g_icp": "G-ICP", "naricp_p2pv1": "NAR-P2Pv1",
          "naricp_p2pv1_plus": "NAR-P2Pv1+", "naricp_p2pv2": "NAR-P2Pv2", "naricp_p2pv2_plus": "NAR-P2Pv2+",
          "nar_clrs": "NAR-CLRS", "nar_clrs_reference": "CLRS learner (reference)", "naricp_p2l": "NAR-P2L", "naricp_p2l_plus": "NAR-P2L+", "naricp_gicp": "NAR-GICP",
          "naricp_gicp_plus": "NAR-GICP+", "geotransformer_lite": "GeoTransformer (lite)",
          "predator_lite": "Predator (lite)", "difficp": "DiffICP", "dgr": "DGR", "dcp": "DCP"}
#: the NAR methods' settings, for rows whose ``method_cfg`` lacks them (bench/conf/method/*.yaml)
NAR_DEFAULTS: dict[str, dict[str, str]] = {
    "naricp_p2pv1": {"algorithm": "p2p_icp", "hints": "P2", "plus": "False"},
    "naricp_p2pv1_plus": {"algorithm": "p2p_icp", "hints": "P2", "plus": "True"},
    "naricp_p2pv2": {"algorithm": "p2p_icp", "hints": "P12", "plus": "False"},
    "naricp_p2pv2_plus": {"algorithm": "p2p_icp", "hints": "P12", "plus": "True"},
    "nar_clrs": {"algorithm": "p2p_icp", "hints": "P12", "plus": "False", "termination": "False"},
    "naricp_p2l": {"algorithm": "p2l_icp", "hints": "P12", "plus": "False"},
    "naricp_p2l_plus": {"algorithm": "p2l_icp", "hints": "P12", "plus": "True"},
    "naricp_gicp": {"algorithm": "g_icp", "hints": "P12", "plus": "False"},
    "naricp_gicp_plus": {"algorithm": "g_icp", "hints": "P12", "plus": "True"},
}
PROCESSORS = {"pgn": "PGN", "gat": "GAT-Full", "triplet_mpnn": "Triplet-MPNN", "gatv2": "GATv2-Full", "mpnn": "MPNN"}
#: the hint configurations in the paper's order (each is its own label)
HINT_ORDER = ("P2", "P12", "P1I", "P1I2")
MSE_T = ("teacher/mse_x", "teacher/mse_y", "teacher/mse_z")
MSE_GT = ("gt/mse_x", "gt/mse_y", "gt/mse_z")
MEANS = "means over all test pairs"


# ---------------------------------------------------------------- what a row is


def base_of(row: Row) -> str:
    """The registered method a row's method is built on."""
    return row.get("method_base") or row["method"]


def is_nar(row: Row) -> bool:
    """A NAR-*ICP model (NAR-CLRS included)."""
    base = base_of(row)
    return base.startswith("naricp_") or base == "nar_clrs"


def setting(row: Row, key: str) -> str:
    """A NAR setting (``algorithm``, ``hints``, ``plus``, ``termination``, ``processor``, ...) as the
    run logged it, else its method's default; ``""`` where neither says."""
    value = (row.get("method_cfg") or {}).get(key)
    if value is None:
        value = NAR_DEFAULTS.get(base_of(row), {}).get(key, "True" if key == "termination" else "")
    return str(value)


def _true(value: str) -> bool:
    return value.strip().lower() in ("true", "1", "yes")


def is_plus(row: Row) -> bool:
    """Trained with the ground-truth step (a ``+`` model)."""
    return _true(setting(row, "plus"))


def stops(row: Row) -> bool:
    """Has the learned termination (False: a "last" model, NAR-CLRS)."""
    return _true(setting(row, "termination"))


def teacher_of(row: Row) -> str:
    """The algorithm a NAR model was trained on."""
    return row.get("teacher") or setting(row, "algorithm")


def is_teacher(row: Row) -> bool:
    return base_of(row) in TEACHERS and not is_nar(row)


def label(row: Row) -> str:
    """The method's name as the paper writes it (a config variant: its base's, and its own name)."""
    if row["method"] in LABELS:
        return LABELS[row["method"]]
    base = base_of(row)
    return f"{LABELS[base]} ({row['method']})" if base in LABELS else row["method"]


def dataset_label(ds: str) -> str:
    """``street_sim@11.3`` as ``street_sim @ 11.3 m``."""
    base, sep, band = ds.partition("@")
    return f"{base} @ {band} m" if sep and _num(band) is not None else ds


def datasets_of(rows: Sequence[Row], kitti_first: bool = False) -> list[str]:
    """The datasets of ``rows``: synthetic first (as the paper's algorithm tables), or last
    (``kitti_first``: the benchmark, whose paper table is SemanticKITTI's); bands in order."""
    names = list(dict.fromkeys(r["dataset"] for r in rows))

    def key(ds: str) -> tuple[bool, str, float]:
        synthetic = ds.startswith("synthetic")
        return (synthetic if kitti_first else not synthetic, *_dataset_key(ds))

    return sorted(names, key=key)


def standins(datasets: Sequence[str], rows: Sequence[Row]) -> str:
    """Which of the paper's datasets each of ours stands in for."""
    out = []
    for ds in datasets:
        band = ds.partition("@")[2]
        at = f" @ {band} m" if band else ""
        simulated = any(r.get("simulated") for r in rows if r["dataset"] == ds)
        if ds.startswith("street_sim"):
            out.append(f"{ds}: simulated street scenes, a stand-in for the paper's KITTI{at}")
        elif ds.startswith("kitti_objects"):
            out.append(f"{ds}: SemanticKITTI object centroids, the paper's KITTI{at}")
        elif ds.startswith("synthetic"):
            out.append(f"{ds}: the synthetic set, generated as the paper's")
        else:
            out.append(f"{ds}{' (simulated)' if simulated else ''}")
    return "Datasets: " + "; ".join(out) + "." if out else ""


def _methods(rows: Sequence[Row]) -> list[Row]:
    """One representative row per method (its first), in the paper's order."""
    first: dict[str, Row] = {}
    for r in rows:
        first.setdefault(r["method"], r)
    appearance = {m: i for i, m in enumerate(first)}

    def rank(r: Row) -> tuple[int, int, int]:
        m, base = r["method"], base_of(r)
        if m in ORDER:
            return ORDER.index(m), 0, appearance[m]
        return (ORDER.index(base) if base in ORDER else len(ORDER)), 1, appearance[m]

    return sorted(first.values(), key=rank)


def _cells(rows: Sequence[Row]) -> dict[tuple[str, str], Row]:
    """(method, dataset) -> its first finished row."""
    out: dict[tuple[str, str], Row] = {}
    for r in rows:
        if r.get("status") == "FINISHED":
            out.setdefault((r["method"], r["dataset"]), r)
    return out


# ---------------------------------------------------------------- the table grid


@dataclass(frozen=True)
class Column:
    """One column: a metric (or the mean of several: MSE over x/y/z), scaled, and which way is better."""

    title: str
    keys: tuple[str, ...]
    lower: bool = True
    scale: float = 1.0
    source: str = ""  # which of a line's cells in the block it reads ("": the block's one)
    fmt: Callable[[float], str] = _fmt

    def value(self, row: Row | None) -> float | None:
        if row is None:
            return None
        vals = [_num(row.get(k)) for k in self.keys]
        if any(v is None for v in vals):
            return None
        return sum(vals) / len(vals) * self.scale  # type: ignore[arg-type]

    def text(self, row: Row | None, missing: str) -> str:
        """As shown: ``missing`` (no run), ``n/a`` (not logged), ``mean ± std`` (several seeds;
        a mean over axes has no std of its own and shows the mean only)."""
        if row is None:
            return missing
        v = self.value(row)
        if v is None:
            return "n/a"
        std = _num(row.get(f"{self.keys[0]}#std")) if len(self.keys) == 1 else None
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


def _count(v: float) -> str:
    return f"{v:.0f}" if v == int(v) else _fmt(v)


def _params(v: float) -> str:
    return f"{v:,.0f}"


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


def _candidate(line: Line, col: Column, row: Row | None) -> float | None:
    v = col.value(row)
    if line.reference or v is None or (col.keys == ("model/params",) and v == 0):
        return None
    return v


def grid(lines: Sequence[Line], blocks: Sequence[Block], scope: str = "all", second: bool = False,
         missing: str = "\u2014", corner: str = "Method") -> dict[str, Any]:
    """The table: ``{"header", "groups", "body", "sections"}``. Marks per column over every line
    (``scope="all"``), per column within each line group (``"group"``), or within each block of
    one line (``"row"``: the paper's last/stop pairs)."""
    cols = [(b, c) for b in blocks for c in b.columns]
    rows = [[line.cells.get((b.key, c.source)) for b, c in cols] for line in lines]
    texts = [[c.text(r, missing) for (_, c), r in zip(cols, rs)] for rs in rows]
    cand = [[_candidate(line, c, r) for (_, c), r in zip(cols, rs)] for line, rs in zip(lines, rows)]
    mk: list[list[Mark]] = [[False] * len(cols) for _ in lines]
    if scope == "row":
        for i in range(len(lines)):
            j = 0
            for b in blocks:
                n = len(b.columns)
                for k, m in enumerate(marks(cand[i][j:j + n], b.columns[0].lower, second)):
                    mk[i][j + k] = m
                j += n
    else:
        groups = [0] * len(lines) if scope == "all" else [line.group for line in lines]
        for g in dict.fromkeys(groups):
            idx = [i for i, gi in enumerate(groups) if gi == g]
            for j, (_, c) in enumerate(cols):
                for i, m in zip(idx, marks([cand[i][j] for i in idx], c.lower, second)):
                    mk[i][j] = m
    body = [[(line.label, False)] + list(zip(ts, ms)) for line, ts, ms in zip(lines, texts, mk)]
    sections = [i for i in range(1, len(lines)) if lines[i].group != lines[i - 1].group]
    return {"header": [corner] + [c.title for _, c in cols],
            "groups": [("", 1)] + [(b.label, len(b.columns)) for b in blocks],
            "body": body, "sections": sections}


def _shown(lines: Sequence[Line]) -> list[Row]:
    """The rows a table shows, each once."""
    out: dict[int, Row] = {}
    for line in lines:
        for r in line.cells.values():
            if r is not None:
                out.setdefault(id(r), r)
    return list(out.values())


def _line(method: Row, cells: dict[tuple[str, str], Row], datasets: Sequence[str], name: str = "",
          reference: bool = False, group: int = 0) -> Line:
    """A method's line: its finished row on each dataset."""
    return Line(name or label(method), {(ds, ""): cells.get((method["method"], ds)) for ds in datasets},
                reference, group)


def _per_dataset(datasets: Sequence[str], columns: Sequence[Column]) -> list[Block]:
    return [Block(dataset_label(ds), ds, tuple(columns)) for ds in datasets]


def _entry(tab_id: str, title: str, caption: str, table: dict[str, Any], lines: Sequence[Line], stat: str,
           experiment: str) -> dict[str, Any]:
    return {"id": tab_id, "title": title, "caption": caption, "table": table, "rows": _shown(lines),
            "stat": stat, "experiment": experiment}


# ---------------------------------------------------------------- the tables


def _teacher_groups(methods: Sequence[Row], keep: Callable[[Row], bool]) -> list[tuple[str, list[Row]]]:
    """``[(teacher, [its NAR models that ``keep``]), ...]`` in the paper's teacher order."""
    nar = [m for m in methods if is_nar(m) and keep(m)]
    teachers = list(TEACHERS) + [t for t in dict.fromkeys(teacher_of(m) for m in nar) if t not in TEACHERS]
    present = {m["method"] for m in methods if is_teacher(m)}
    return [(t, [m for m in nar if teacher_of(m) == t]) for t in teachers
            if t in present or any(teacher_of(m) == t for m in nar)]


def _algorithm_lines(rows: Sequence[Row], keep: Callable[[Row], bool], datasets: Sequence[str]) -> list[Line]:
    """Floors (unmarked), then per teacher its row and its NAR models, one group each."""
    methods, cells = _methods(rows), _cells(rows)
    lines = [_line(m, cells, datasets, reference=True) for m in methods if m.get("kind") == "floor"]
    by_name = {m["method"]: m for m in methods}
    for g, (teacher, models) in enumerate(_teacher_groups(methods, keep), start=1):
        if teacher in by_name:
            lines.append(_line(by_name[teacher], cells, datasets, group=g))
        lines += [_line(m, cells, datasets, group=g) for m in models]
    return lines


def _taught(m: Row) -> bool:
    """The paper's NAR-*ICP models of Tables II, IV, VIII, IX: no ground-truth step, learned termination."""
    return not is_plus(m) and stops(m)


def _plus(m: Row) -> bool:
    return is_plus(m) and stops(m)


RTE_RRE_GT = (Column("RTE", ("gt/rte_m",)), Column("RRE", ("gt/rre_deg",)))
RTE_RRE_T = (Column("RTE", ("teacher/rte_m",)), Column("RRE", ("teacher/rre_deg",)))


def _mse(keys: Sequence[str]) -> tuple[Column, ...]:
    """MSE per axis, times 100 as the paper's (\u00d710^-2)."""
    return tuple(Column(f"MSE_{k[-1]} (\u00d710^-2)", (k,), True, 100.0) for k in keys)


def _scores(prefix: str) -> tuple[Column, ...]:
    """F1, A, P, R (the paper's order)."""
    return tuple(Column(t, (f"{prefix}/{k}",), False) for t, k in
                 (("F1", "f1"), ("A", "balanced_acc"), ("P", "precision"), ("R", "recall")))


def _y_good(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    """Table II (algorithms) and, from ground_truth_step rows, Table III."""
    datasets = datasets_of(rows)
    plus = experiment == "ground_truth_step"
    lines = _algorithm_lines(rows, _plus if plus else _taught, datasets)
    if not any(line.group for line in lines):
        return []
    t = grid(lines, _per_dataset(datasets, RTE_RRE_GT), "group", False, missing)
    if plus:
        return [_entry("tab:y_gt_rte_rre", "Table III (tab:y_gt_rte_rre): RTE^GT / RRE^GT after the ground-truth step",
                       "RTE^GT (m) and RRE^GT (deg) of each algorithm and of its NAR-*ICP models trained with the "
                       "ground-truth step (+), against the dataset's ground truth; best of each algorithm's group in "
                       "bold, floors (references) first and unmarked. " + standins(datasets, rows), t, lines, MEANS,
                       experiment)]
    return [_entry("tab:y_good", "Table II (tab:y_good): RTE^GT / RRE^GT of the algorithms and their neural execution",
                   "RTE^GT (m) and RRE^GT (deg) of each algorithm (teacher) and of the NAR-*ICP models trained on it "
                   "(learned termination, no ground-truth step), against the dataset's ground truth; best of each "
                   "algorithm's group in bold, floors (references) first and unmarked. " + standins(datasets, rows),
                   t, lines, MEANS, experiment)]


def _nar_only(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    """Tables IV, VIII, IX: the NAR models against their teachers."""
    datasets = datasets_of(rows)
    methods, cells = _methods(rows), _cells(rows)
    lines = [_line(m, cells, datasets) for m in methods if is_nar(m) and _taught(m)]
    if not lines:
        return []
    note = " " + standins(datasets, rows)
    return [
        _entry("tab:y_icp_rte_rre", "Table IV (tab:y_icp_rte_rre): RTE^T / RRE^T against the teacher",
               "RTE^T (m) and RRE^T (deg) of each NAR-*ICP model's final step against its teacher's final step on the "
               "same pairs; best in bold, second underlined." + note,
               grid(lines, _per_dataset(datasets, RTE_RRE_T), "all", True, missing), lines, MEANS, experiment),
        _entry("tab:mse_pred", "Table VIII (tab:mse_pred): MSE^T per axis (\u00d710^-2)",
               "MSE^T (m^2, \u00d710^-2: the logged value times 100) per axis of each NAR-*ICP model's predicted final "
               "moved source against its teacher's; best in bold." + note,
               grid(lines, _per_dataset(datasets, _mse(MSE_T)), "all", False, missing), lines, MEANS, experiment),
        _entry("tab:class_pred", "Table IX (tab:class_pred): correspondence scores against the teacher",
               "F1^T, balanced accuracy A^T, precision P^T and recall R^T of each NAR-*ICP model's final "
               "correspondences against its teacher's; best in bold." + note,
               grid(lines, _per_dataset(datasets, _scores("teacher")), "all", False, missing), lines, MEANS,
               experiment),
    ]


def _optimisation(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    """Tables XI and XII: each + model under its teacher's row (repeated for each model, as the paper)."""
    datasets = datasets_of(rows)
    methods, cells = _methods(rows), _cells(rows)
    by_name = {m["method"]: m for m in methods if is_teacher(m)}
    lines: list[Line] = []
    g = 0
    for teacher, models in _teacher_groups(methods, _plus):
        for m in models:
            g += 1
            if teacher in by_name:
                lines.append(_line(by_name[teacher], cells, datasets, group=g))
            lines.append(_line(m, cells, datasets, group=g))
    if not lines:
        return []
    note = (" Each model follows its teacher's row (repeated above each model, as the paper). "
            + standins(datasets, rows))
    return [
        _entry("tab:mse_optimisation", "Table XI (tab:mse_optimisation): MSE^GT per axis (\u00d710^-2) after the "
               "ground-truth step",
               "MSE^GT (m^2, \u00d710^-2: the logged value times 100) per axis of each algorithm's moved source and of "
               "its + model's prediction, against the ground truth; best of each pair in bold." + note,
               grid(lines, _per_dataset(datasets, _mse(MSE_GT)), "group", False, missing), lines, MEANS, experiment),
        _entry("tab:classification", "Table XII (tab:classification): correspondence scores against the ground truth "
               "after the ground-truth step",
               "F1^GT, balanced accuracy A^GT, precision P^GT and recall R^GT of each algorithm's final "
               "correspondences and its + model's; best of each pair in bold." + note,
               grid(lines, _per_dataset(datasets, _scores("gt")), "group", False, missing), lines, MEANS, experiment),
    ]


def _twins(methods: Sequence[Row]) -> list[tuple[Row, Row | None]]:
    """Each NAR model with learned termination and its "last" twin (same algorithm, hints and plus,
    no termination; NAR-CLRS is NAR-P2Pv2's), None where there is none."""
    def family(m: Row) -> tuple[str, str, bool]:
        return teacher_of(m), setting(m, "hints"), is_plus(m)

    nar = [m for m in methods if is_nar(m)]
    last = [m for m in nar if not stops(m)]
    return [(m, next((x for x in last if family(x) == family(m)), None)) for m in nar if stops(m)]


def _terminations(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    """Table X: mean MSE^T at the last step (the twin, NAR-CLRS) and at the learned stop."""
    datasets = datasets_of(rows)
    cells = _cells(rows)
    lines = []
    for stop, last in _twins(_methods(rows)):
        if last is None:
            continue
        line = Line(label(stop))
        for ds in datasets:
            line.cells[(ds, "last")] = cells.get((last["method"], ds))
            line.cells[(ds, "stop")] = cells.get((stop["method"], ds))
        lines.append(line)
    if not lines:
        return []
    cols = (Column("last", MSE_T, source="last"), Column("stop", MSE_T, source="stop"))
    pairs = "; ".join(f"{label(s)}: stop {s['method']}, last {t['method']}" for s, t in _twins(_methods(rows)) if t)
    return [_entry("tab:terminations", "Table X (tab:terminations): mean MSE^T at the last step and at the learned stop",
                   "Mean over x/y/z of MSE^T (m^2) of the predicted final moved source against the teacher's: "
                   f"'last' is the model run without termination for as many steps as the teacher (NAR-CLRS), 'stop' "
                   f"the model with the learned termination; the lower of each pair in bold. Pairs: {pairs}. "
                   + standins(datasets, rows), grid(lines, _per_dataset(datasets, cols), "row", False, missing), lines,
                   MEANS + " (mean of the three axes' means; no std across seeds of its own)", experiment)]


def _time(rows: Sequence[Row], algorithms: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    """Table VII: per algorithm its teacher's, its model's (stop) and the last twin's runtime and steps."""
    datasets = datasets_of(rows)
    cells, alg_cells = _cells(rows), _cells(algorithms)
    teachers = {m["method"]: m for m in _methods(list(rows) + list(algorithms)) if is_teacher(m)}
    lines: list[Line] = []
    borrowed = False
    for g, (stop, last) in enumerate(_twins(_methods(rows)), start=1):
        teacher = teachers.get(teacher_of(stop))
        if teacher is not None:
            line = Line(label(teacher), group=g)
            for ds in datasets:
                cell = cells.get((teacher["method"], ds))
                if cell is None and (teacher["method"], ds) in alg_cells:
                    cell, borrowed = alg_cells[(teacher["method"], ds)], True
                line.cells[(ds, "")] = cell
            lines.append(line)
        if last is not None:
            lines.append(_line(last, cells, datasets, f"{label(stop)} (last: {last['method']})", group=g))
        lines.append(_line(stop, cells, datasets, f"{label(stop)} (stop)", group=g))
    if not lines:
        return []
    cols = (Column("Time (s)", ("time/s_per_pair",)), Column("Avg. steps", ("steps/mean",)))
    source = (" The teacher's row comes from the algorithms suite where the termination suite has no run of it "
              "(other runs: compare times with care)." if borrowed else "")
    return [_entry("tab:time", "Table VII (tab:time): runtime and steps with (stop) and without (last) termination",
                   "Mean seconds per test pair and mean number of steps of each algorithm, its NAR-*ICP model with the "
                   "learned termination (stop) and the same model run for as many steps as the teacher (last, "
                   "NAR-CLRS); best of each group in bold." + source + " " + standins(datasets, rows),
                   grid(lines, _per_dataset(datasets, cols), "group", False, missing), lines,
                   "means over all test pairs (seconds per pair, steps per pair)", experiment)]


def _benchmarks(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    """Tables V (RTE/RRE/RR against the learned baselines) and VI (runtime and parameters)."""
    datasets = datasets_of(rows, kitti_first=True)
    methods, cells = _methods(rows), _cells(rows)
    floors = [m for m in methods if m.get("kind") == "floor"]
    learned = [m for m in methods if m.get("kind") == "learned" and not is_nar(m)]
    nar = [m for m in methods if is_nar(m)]
    refs = [m for m in methods if m not in floors and m not in learned and m not in nar]
    lines = ([_line(m, cells, datasets, reference=True, group=0) for m in floors]
             + [_line(m, cells, datasets, reference=True, group=1) for m in refs]
             + [_line(m, cells, datasets, group=2) for m in learned]
             + [_line(m, cells, datasets, group=3) for m in nar])
    if not learned and not nar:
        return []
    cols = (Column("RTE", ("gt/rte_m",)), Column("RRE", ("gt/rre_deg",)), Column("RR", ("gt/rr",), False))
    protocols = ", ".join(sorted({str(r.get("rr_protocol")) for r in rows if r.get("rr_protocol")})) or "not logged"
    out = [_entry("tab:benchmarks", "Table V (tab:benchmarks): against the learned registration baselines",
                  "RTE^GT (m), RRE^GT (deg) and RR^GT (%) of the learned baselines and the NAR-*ICP models; best in "
                  "bold, second underlined among them; floors and algorithms on top as references, unmarked. "
                  f"RR protocol: {protocols}. GeoTransformer (lite) and Predator (lite) are reduced re-implementations "
                  "of the paper's baselines. " + standins(datasets, rows),
                  grid(lines, _per_dataset(datasets, cols), "all", True, missing), lines, MEANS, experiment)]
    ds = datasets[0]
    shown = learned + nar
    cell_line = Line("", {(m["method"], ""): cells.get((m["method"], ds)) for m in shown})
    body = []
    for title, col in (("Time (s) (\u2193)", Column("", ("time/s_per_pair",))),
                       ("Parameters (\u2193)", Column("", ("model/params",), fmt=_params))):
        found = [cells.get((m["method"], ds)) for m in shown]
        ms = marks([_candidate(cell_line, col, r) for r in found], col.lower, True)
        body.append([(title, False)] + [(col.text(r, missing), mk) for r, mk in zip(found, ms)])
    groups = [(g, n) for g, n in (("Learned baselines", len(learned)), ("NAR-*ICP", len(nar))) if n]
    table = {"header": [""] + [label(m) for m in shown], "groups": [("", 1)] + groups, "body": body,
             "sections": [1]}
    out.append(_entry("tab:learned_runtime_params_transposed",
                      "Table VI (tab:learned_runtime_params_transposed): seconds per pair and parameters",
                      f"Mean inference seconds per test pair and number of network parameters of the learned baselines "
                      f"and the NAR-*ICP models on {ds} (the benchmark's first dataset); best in bold, second "
                      f"underlined. " + standins([ds], rows),
                      table, [cell_line], "means over all test pairs (seconds per pair)", experiment))
    return out


def _ablation(rows: Sequence[Row], key: str, order: Sequence[str], groups: tuple[str, str],
              names: Mapping[str, str]) -> tuple[list[Line], list[Block], list[str]]:
    """Lines per value of the NAR setting ``key`` (one block of lines per dataset; the values of ``order``
    first, in its order, each labelled ``names.get(value, value)``): its + model's MSE^GT, F1^GT, A^GT and its
    model's MSE^T, F1^T, A^T."""
    datasets = datasets_of(rows)
    methods, cells = _methods(rows), _cells(rows)
    nar = [m for m in methods if is_nar(m) and setting(m, key)]
    present = list(dict.fromkeys(setting(m, key) for m in nar))
    values = [v for v in order if v in present] + [v for v in present if v not in order]
    lines = []
    for g, ds in enumerate(datasets):
        for v in values:
            line = Line(names.get(v, v) + (f" ({ds})" if len(datasets) > 1 else ""), group=g)
            for part, plus in (("plus", True), ("base", False)):
                found = [cells[(m["method"], ds)] for m in nar
                         if setting(m, key) == v and is_plus(m) == plus and (m["method"], ds) in cells]
                line.cells[(part, "")] = found[0] if found else None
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
    return [_entry(tab_id, title,
                   f"Per {what}: the + model's mean MSE^GT (m^2, mean of x/y/z), F1^GT and balanced accuracy A^GT, and "
                   f"the model's (no ground-truth step) mean MSE^T, F1^T and A^T; {marks_text}"
                   f"{' within each dataset' if len(datasets) > 1 else ''}. " + standins(datasets, rows),
                   grid(lines, blocks, "group", second, missing, corner=what.split()[0].capitalize()), lines,
                   MEANS + " (MSE: mean of the three axes' means)", experiment)]


def _ablation_model(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    return _ablation_table(rows, missing, experiment, "processor", list(PROCESSORS), ("NAR-P2Pv2+", "NAR-P2Pv2"),
                           "tab:ablation_model", "Table XIII (tab:ablation_model): processors", "processor", False,
                           PROCESSORS)


def _ablation_hints(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    return _ablation_table(rows, missing, experiment, "hints", HINT_ORDER, ("NAR-P2P+", "NAR-P2P"), "tab:ablation_hints",
                           "Table XIV (tab:ablation_hints): hint configurations", "hints configuration", True)


def _teacher_forcing(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    """The statistics of the paper's teacher-forcing figure: MSE^t median, IQR and outliers per P_T."""
    datasets = datasets_of(rows)
    methods, cells = _methods(rows), _cells(rows)
    nar = [m for m in methods if is_nar(m) and setting(m, "teacher_forcing")]
    keys = list(dict.fromkeys((setting(m, "teacher_forcing"), is_plus(m)) for m in nar))
    keys.sort(key=lambda k: (_num(k[0]) if _num(k[0]) is not None else float("inf"), k[1]))
    plus_and_not = len({p for _, p in keys}) > 1
    lines = []
    for tf, plus in keys:
        line = Line(f"P_T = {tf}" + (" (+)" if plus_and_not and plus else ""))
        for ds in datasets:
            found = [cells[(m["method"], ds)] for m in nar
                     if (setting(m, "teacher_forcing"), is_plus(m)) == (tf, plus) and (m["method"], ds) in cells]
            line.cells[(ds, "")] = found[0] if found else None
        lines.append(line)
    if not lines:
        return []
    cols = (Column("median", ("step/mse_median",)), Column("IQR", ("step/mse_iqr",)),
            Column("outliers", ("step/mse_outliers",), fmt=_count))
    return [_entry("fig:ablation_teacher", "Fig. ablation_teacher: MSE^t per teacher-forcing probability",
                   "The paper shows box plots only: here their median, interquartile range and number of outliers "
                   "(1.5 IQR) of the per-step MSE^t (m^2) of each model's steps against its teacher's, per "
                   "teacher-forcing probability P_T; best in bold, second underlined. " + standins(datasets, rows),
                   grid(lines, _per_dataset(datasets, cols), "all", True, missing, corner="P_T"), lines,
                   "statistics of every model step of every test pair", experiment)]


def paper_tables(rows_by_table: dict[str, list[Row]], missing: str = "\u2014") -> list[dict[str, Any]]:
    """Every paper table whose experiment's rows are here, in the paper's order:
    ``[{"id", "title", "caption", "table", "rows", "stat", "experiment"}, ...]``."""
    def rows_of(name: str) -> list[Row]:
        return list(rows_by_table.get(name) or [])

    bench_name = next((n for n in ("benchmarks", "benchmarks_cpu") if rows_by_table.get(n)), "benchmarks")
    algorithms, gt_step, term = rows_of("algorithms"), rows_of("ground_truth_step"), rows_of("termination")
    bench = rows_of(bench_name)
    nar_tabs = _nar_only(algorithms, missing, "algorithms") if algorithms else []
    out: list[dict[str, Any]] = []
    if algorithms:
        out += _y_good(algorithms, missing, "algorithms")
    if gt_step:
        out += _y_good(gt_step, missing, "ground_truth_step")
    out += [t for t in nar_tabs if t["id"] == "tab:y_icp_rte_rre"]
    if bench:
        out += _benchmarks(bench, missing, bench_name)
    if term:
        out += _time(term, algorithms, missing, "termination")
    out += [t for t in nar_tabs if t["id"] != "tab:y_icp_rte_rre"]
    if term:
        out += _terminations(term, missing, "termination")
    if gt_step:
        out += _optimisation(gt_step, missing, "ground_truth_step")
    for name, build in (("ablation_processors", _ablation_model), ("ablation_teacher_forcing", _teacher_forcing),
                        ("ablation_hints", _ablation_hints)):
        if rows_of(name):
            out += build(rows_of(name), missing, name)
    return out
