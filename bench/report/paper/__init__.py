"""Every table of the paper (``nar-icp.tex``), laid out as the paper lays them out, from the rows
of logged runs: rows in, table entries out (:mod:`bench.report.grid`; the page is :mod:`.page`). The
builders are :mod:`.algorithms`, :mod:`.runtime`, :mod:`.ablations` and :mod:`.contrastive`; what a row is
(group, label, order, settings) is :mod:`bench.report.rows`'s, read from each method's config file.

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
  box statistics behind the paper's figure ``fig:ablation_teacher``;
* ``contrastive`` and ``contrastive_semantic`` (their rows pooled: the synthetic set and the simulator, the real
  semantic pairs): Tables XV and XVI (``tab:contrastive_rte_rre``, ``tab:contrastive_mse_f1``).

Table numbers count the paper's tables in the order of its source (Table I is its probes table).
An experiment that is absent gives none of its tables; a (method, dataset) with no finished run shows
``missing``, a run that did not log a metric ``n/a``. Floor rows are never marked best.
"""
from __future__ import annotations

from typing import Any

from ..grid import MISSING
from ..rows import Row
from . import ablations, algorithms, contrastive, runtime


#: the table experiments of the integration tables (XV, XVI), pooled into one set of columns
CONTRASTIVE = ("contrastive", "contrastive_semantic")


def paper_tables(rows_by_table: dict[str, list[Row]], missing: str = MISSING) -> list[dict[str, Any]]:
    """Every paper table whose experiment's rows are here, in the paper's order:
    ``[{"id", "title", "caption", "table", "rows", "stat", "experiment"}, ...]``."""
    def rows_of(name: str) -> list[Row]:
        return list(rows_by_table.get(name) or [])

    bench_name = next((n for n in ("benchmarks", "benchmarks_cpu") if rows_by_table.get(n)), "benchmarks")
    algs, gt_step, term = rows_of("algorithms"), rows_of("ground_truth_step"), rows_of("termination")
    bench = rows_of(bench_name)
    nar_tabs = algorithms.nar_only(algs, missing, "algorithms") if algs else []
    out: list[dict[str, Any]] = []
    if algs:
        out += algorithms.y_good(algs, missing, "algorithms")
    if gt_step:
        out += algorithms.y_good(gt_step, missing, "ground_truth_step")
    out += [t for t in nar_tabs if t["id"] == "tab:y_icp_rte_rre"]
    if bench:
        out += runtime.benchmarks(bench, missing, bench_name)
    if term:
        out += runtime.time_table(term, algs, missing, "termination")
    out += [t for t in nar_tabs if t["id"] != "tab:y_icp_rte_rre"]
    if term:
        out += runtime.terminations(term, missing, "termination")
    if gt_step:
        out += algorithms.optimisation(gt_step, missing, "ground_truth_step")
    for name, build in (("ablation_processors", ablations.processors),
                        ("ablation_teacher_forcing", ablations.teacher_forcing), ("ablation_hints", ablations.hints)):
        if rows_of(name):
            out += build(rows_of(name), missing, name)
    integration = [n for n in CONTRASTIVE if rows_of(n)]
    if integration:
        out += contrastive.tables([r for n in integration for r in rows_of(n)], missing, ", ".join(integration))
    return out
