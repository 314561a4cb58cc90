"""The one report pipeline: which page a request is (the paper's page for a tables experiment, the
suite page otherwise), built from the logged runs and written by :func:`bench.report.page.write`."""
from __future__ import annotations

import os
from pathlib import Path

from ..config import experiment_tables
from ..tracking import resolve_uri
from . import calibration
from .paper.page import render_paper
from .suite import render_suite


def render(uri: str | None = None, suite: str = "last", out_dir: str | os.PathLike = "reports",
           experiment: str = "bench", name: str | None = None) -> list[Path]:
    """Render the report of the suites ``suite`` (or of the suites that ran ``experiment=<name>``; a
    tables experiment, ``experiment=paper``, renders the paper's page) into ``out_dir``; returns the
    paths written (``index.html`` last). ``experiment`` is the MLflow experiment that holds them."""
    uri = resolve_uri(uri)
    if name in calibration.NAMES:  # the teachers' calibration sweeps: their own page
        return calibration.render(uri, out_dir, experiment, name)
    if name is not None and experiment_tables(name):
        return render_paper(uri, out_dir, experiment, name)
    return render_suite(uri, suite, out_dir, experiment, name)
