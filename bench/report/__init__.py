"""Tables and figures rendered from logged runs only (never typed by hand).

``render()`` (:mod:`.pipeline`) reads suites back from MLflow and writes one page into ``out_dir``:
the suite page (:mod:`.suite`: ``suite.md``, ``suite.csv``, ``suite.tex``, the figures) or, for a
tables experiment (``--experiment paper``), the paper's page (:mod:`.paper.page`: ``paper.md``,
``paper.tex``, ``paper.csv``, the figures); both with ``index.html`` (every table and figure on one
self-contained page, :mod:`.html`) and ``report.json`` (:mod:`.index`), through one writer
(:mod:`.page`). Every table is built by one table model (:mod:`.grid`) from table specs (the suite's
:mod:`.suite_tables`, the paper's :mod:`.paper`), asking :mod:`.rows` what each row's method is: its
group, label and order come from the method's own config file (``describe:``).
"""
from __future__ import annotations

from .paper import paper_tables
from .pipeline import render
from .suite import load_suites
from .suite_tables import dataset_tables, suite_tables

__all__ = ["dataset_tables", "load_suites", "paper_tables", "render", "suite_tables"]
