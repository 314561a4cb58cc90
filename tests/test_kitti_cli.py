"""``bench data kitti`` (through bench.data.cli until bench/cli/ wires it)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench.data import cli

ROOT = Path(__file__).resolve().parents[2] / "shared" / "data" / "semantickitti"


@pytest.mark.skipif(not (ROOT / "sequences" / "00").is_dir(), reason="shared SemanticKITTI test data absent")
def test_data_kitti_summary_ends_with_json(tmp_path, capsys):
    rc = cli.main(["kitti", "--root", str(ROOT), "--out", str(tmp_path), "--geometry-only", "--sequences", "00", "--quiet"])
    assert rc == 0
    lines = capsys.readouterr().out.strip().splitlines()
    last = json.loads(lines[-1])
    assert set(last) == {"pairs", "nodes_per_scan", "seconds_per_scan"}
    assert set(last["pairs"]) == {"1.6", "11.3", "24"} and all(n > 0 for n in last["pairs"].values())
    assert 20 < last["nodes_per_scan"] < 200 and last["seconds_per_scan"] > 0
    assert any("classes: object" in ln for ln in lines)


def test_data_kitti_bad_root_exit_2(tmp_path, capsys):
    assert cli.main(["kitti", "--root", str(tmp_path / "nope"), "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "nope" in err and "kitti_root=PATH" in err
