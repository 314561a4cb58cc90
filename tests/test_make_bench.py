"""``make bench`` leaves the tree as it was (issue 30 item 4): everything the first command writes (the MLflow store,
the runner's cache and checkpoints, hydra's outputs, the rendered report) is in a path git ignores, so ``git status``
stays clean and the suites after it are logged as clean (a trained model is shared only from a clean tree)."""
from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _ignored(path: str) -> bool:
    return subprocess.run(["git", "check-ignore", "-q", path], cwd=ROOT).returncode == 0


@pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(), reason="needs a git checkout")
def test_what_make_bench_writes_is_ignored_by_git():
    recipe = re.search(r"^bench: .*?\n((?:\t.*\n)+)", (ROOT / "Makefile").read_text(), re.M).group(1)
    out = re.search(r"bench report --out (\S+)", recipe)
    assert out, f"make bench renders its report with --out into an ignored folder: {recipe}"
    for name in ("suite.md", "suite.csv", "suite.tex", "index.html", "report.json", "runs.csv", "rte_rre_boxes.png"):
        assert _ignored(f"{out.group(1)}/{name}"), f"{out.group(1)}/{name} is not ignored by git"
    for path in ("mlflow.db", "mlartifacts/x", ".bench/cache/x", "outputs/x", "multirun/x", ".venv/bin/python"):
        assert _ignored(path), f"{path} is not ignored by git"
    assert not _ignored("reports/quick_suite/suite.md")  # the committed copy stays committed
