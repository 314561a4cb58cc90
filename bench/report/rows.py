"""What a logged row is, as every table asks it: its method's group, label and place, read from the
method's own config file (its ``describe:`` block, :func:`bench.config.method_description`), and
its settings, read from the run (``method_cfg``) or else from the same file. Nothing here lists
methods: a new method appears in the right group of every table by describing itself.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Any, Sequence

from .. import registry
from ..api import BenchError
from ..config import GROUPS, Description, described, method_config, method_description
from .grid import Block, Column, Line, num

Row = dict[str, Any]


def describe(name: str) -> Description:
    """How tables show method ``name`` (nothing, for a name no config file describes)."""
    try:
        return method_description(name)
    except BenchError:
        return Description()


def base_of(row: Row) -> str:
    """The registered method a row's method is built on."""
    return row.get("method_base") or row["method"]


def group_of(row: Row) -> str:
    """The row's group (:data:`bench.config.GROUPS`): its method's description, else the kind the
    run logged (a method that describes nothing: ``floor``, ``teacher``, ``classical`` or ``learned``)."""
    return describe(base_of(row)).group or row.get("kind") or ""


def is_floor(row: Row) -> bool:
    """A floor: a reference every method must beat, never marked best."""
    return group_of(row) == "floor"


#: the registered floor that returns the identity transform (registers nothing): a method's value that does
#: not beat it is marked so in every table
IDENTITY = "identity"


def is_identity(row: Row) -> bool:
    """The identity floor (a variant of it too)."""
    return base_of(row) == IDENTITY


def is_nar(row: Row) -> bool:
    """A NAR-*ICP model (NAR-CLRS included)."""
    return group_of(row) == "nar"


def is_teacher(row: Row) -> bool:
    """An algorithm NAR models are trained on."""
    return group_of(row) == "teacher"


def is_learned(row: Row) -> bool:
    """A learned baseline (not a NAR model)."""
    return group_of(row) == "learned"


def learns(row: Row) -> bool:
    """The method learns (its class's kind, as the run logged it)."""
    return row.get("kind") == "learned"


def teachers() -> list[str]:
    """Every registered teacher, in its described order."""
    return described("teacher")


@lru_cache(maxsize=None)
def _defaults(base: str, preset: str, target: str | None) -> dict[str, Any]:
    try:
        return method_config(base, preset)
    except BenchError:
        return {}


def setting(row: Row, key: str) -> str:
    """A NAR setting (``algorithm``, ``hints``, ``plus``, ``termination``, ``processor``, ...) as the
    run logged it, else its method's config file; ``""`` where neither says (``termination``: ``True``,
    the NAR constructor's default, which no file repeats)."""
    value = (row.get("method_cfg") or {}).get(key)
    if value is None:
        base = base_of(row)
        value = _defaults(base, row.get("preset") or "quick", registry.available().get(base)).get(key)
    if value is None:
        value = "True" if key == "termination" else ""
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


def label(row: Row) -> str:
    """The method's name as the paper writes it (a config variant: its base's, and its own name)."""
    own = describe(row["method"]).label
    if own:
        return own
    base = base_of(row)
    of_base = describe(base).label if base != row["method"] else ""
    return f"{of_base} ({row['method']})" if of_base else row["method"]


def order_of(name: str) -> float:
    """Method ``name``'s place in a table (after every described one where it has none)."""
    order = describe(name).order
    return float("inf") if order is None else order


def dataset_key(name: str) -> tuple[str, float]:
    """``street_sim@11.3`` sorts as ``("street_sim", 11.3)``, a dataset without a band before its bands."""
    base, _, band = name.partition("@")
    try:
        return base, float(band)
    except ValueError:
        return base, -1.0


def dataset_label(ds: str) -> str:
    """``street_sim@11.3`` as ``street_sim @ 11.3 m``."""
    base, sep, band = ds.partition("@")
    return f"{base} @ {band} m" if sep and num(band) is not None else ds


def datasets_of(rows: Sequence[Row], kitti_first: bool = False) -> list[str]:
    """The datasets of ``rows``: synthetic first (as the paper's algorithm tables), or last
    (``kitti_first``: the benchmark, whose paper table is SemanticKITTI's); bands in order."""
    names = list(dict.fromkeys(r["dataset"] for r in rows))

    def key(ds: str) -> tuple[bool, str, float]:
        synthetic = ds.startswith("synthetic")
        return (synthetic if kitti_first else not synthetic, *dataset_key(ds))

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


def methods(rows: Sequence[Row]) -> list[Row]:
    """One representative row per method (its first), in the described order (a config variant
    right after its base; methods described nowhere last, as they appear)."""
    first: dict[str, Row] = {}
    for r in rows:
        first.setdefault(r["method"], r)
    appearance = {m: i for i, m in enumerate(first)}

    def rank(r: Row) -> tuple[float, int, int]:
        m = r["method"]
        own = describe(m).order
        if own is not None:
            return own, 0, appearance[m]
        return order_of(base_of(r)), 1, appearance[m]

    return sorted(first.values(), key=rank)


def cells(rows: Sequence[Row]) -> dict[tuple[str, str], Row]:
    """(method, dataset) -> its first finished row."""
    out: dict[tuple[str, str], Row] = {}
    for r in rows:
        if r.get("status") == "FINISHED":
            out.setdefault((r["method"], r["dataset"]), r)
    return out


def method_line(method: Row, found: dict[tuple[str, str], Row], datasets: Sequence[str], name: str = "",
                reference: bool = False, group: int = 0) -> Line:
    """A method's line: its finished row (of ``found``, :func:`cells`) on each dataset (a floor's line is
    a floor's, :class:`bench.report.grid.Line`)."""
    return Line(name or label(method), {(ds, ""): found.get((method["method"], ds)) for ds in datasets},
                reference, group, floor=is_floor(method), identity=is_identity(method))


def grouped(rows: Sequence[Row]) -> list[Row]:
    """One representative row per method (as :func:`methods`), by group (:data:`bench.config.GROUPS`: floors,
    peers, teachers, NAR models, learned baselines, references; a method of no group last), each group in its
    described order: the suite page's order, whatever order the suites listed their methods in."""
    rank = {g: i for i, g in enumerate(GROUPS)}
    ms = methods(rows)
    return sorted(ms, key=lambda r: rank.get(group_of(r), len(GROUPS)))  # stable: the described order within


def per_dataset(datasets: Sequence[str], columns: Sequence[Column], labels: bool = True) -> list[Block]:
    """One block of ``columns`` per dataset (``labels``: titled as :func:`dataset_label`, else by name)."""
    return [Block(dataset_label(ds) if labels else ds, ds, tuple(columns)) for ds in datasets]
