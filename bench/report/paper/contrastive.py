"""The paper's integration tables (its section "Integration of NAR-*ICP in Learning Pipelines"): Tables XV
(``tab:contrastive_rte_rre``: RTE/RRE against the teacher and the ground truth) and XVI
(``tab:contrastive_mse_f1``: after the ground-truth step, RTE, RRE, MSE, F1 and A against the ground truth).

Each NAR-*ICP model on contrastive object embeddings (a ``*_contrastive`` method, :mod:`bench.methods.naricp.contrastive`)
sits under the same model on coordinates, one group each, as the paper compares them; the better of each group
is marked. A row is contrastive when its method has the ``contrastive_*`` settings (``base/contrastive.yaml``).
"""
from __future__ import annotations

from typing import Any, Sequence

from ..grid import Column, Line, grid
from ..rows import (Row, cells, datasets_of, is_nar, is_plus, method_line, methods, per_dataset, setting, standins,
                    stops, teacher_of)
from .algorithms import MEANS, MSE_GT, RTE_RRE_GT, paper_entry

RTE_RRE_T_GT = (Column("RTE^T", ("teacher/rte_m",)), Column("RRE^T", ("teacher/rre_deg",)),
                Column("RTE^GT", ("gt/rte_m",)), Column("RRE^GT", ("gt/rre_deg",)))
AFTER_GT = (*RTE_RRE_GT, Column("MSE", MSE_GT), Column("F1", ("gt/f1",), False), Column("A", ("gt/balanced_acc",), False))


def is_contrastive(m: Row) -> bool:
    """The model reads contrastive object embeddings (it has an embedding width), not coordinates."""
    return setting(m, "contrastive_dim") != ""


def _lines(rows: Sequence[Row], plus: bool) -> list[Line]:
    """Per NAR family (teacher, hints, plus; in the described order) its coordinate model, then its contrastive one."""
    found = cells(rows)
    nar = [m for m in methods(rows) if is_nar(m) and stops(m) and is_plus(m) == plus]
    if not any(is_contrastive(m) for m in nar):
        return []
    families: dict[tuple[str, str], list[Row]] = {}
    for m in nar:
        families.setdefault((teacher_of(m), setting(m, "hints")), []).append(m)
    datasets = datasets_of(rows)
    lines = []
    for g, members in enumerate(families.values(), start=1):
        lines += [method_line(m, found, datasets, group=g) for m in sorted(members, key=is_contrastive)]
    return lines


def tables(rows: Sequence[Row], missing: str, experiment: str) -> list[dict[str, Any]]:
    """Tables XV and XVI from the rows of the contrastive experiments (none where no contrastive model ran)."""
    datasets = datasets_of(rows)
    note = (" A contrastive model's input nodes are the embeddings of each object's points by its SimCLR EdgeConv "
            "encoder, trained first on the training split's objects; its teacher runs on the centroids. Where a model "
            "trained on another dataset, the protocol names it (trained elsewhere). " + standins(datasets, rows))
    out = []
    base = _lines(rows, plus=False)
    if base:
        out.append(paper_entry(
            "tab:contrastive_rte_rre", "Table XV (tab:contrastive_rte_rre): the integrated pipeline, RTE / RRE against "
            "the teacher and the ground truth",
            "RTE^T (m) and RRE^T (deg) of each NAR-*ICP model's final step against its teacher's final step, and RTE^GT, "
            "RRE^GT against the ground truth, of each model on contrastive object embeddings (contrastive) under the "
            "same model on coordinates; the better of each pair in bold." + note,
            grid(base, per_dataset(datasets, RTE_RRE_T_GT), "group", False, missing), base, MEANS, experiment))
    plus = _lines(rows, plus=True)
    if plus:
        out.append(paper_entry(
            "tab:contrastive_mse_f1", "Table XVI (tab:contrastive_mse_f1): the integrated pipeline after the "
            "ground-truth step",
            "RTE^GT (m), RRE^GT (deg), mean MSE^GT (m^2, the mean of the x/y/z means) of the predicted moved source, "
            "F1^GT and balanced accuracy A^GT of the final correspondences, of each + model on contrastive object "
            "embeddings (contrastive) under the same + model on coordinates; the better of each pair in bold." + note,
            grid(plus, per_dataset(datasets, AFTER_GT), "group", False, missing), plus,
            MEANS + " (MSE: mean of the three axes' means)", experiment))
    return out
