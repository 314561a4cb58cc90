"""``bench list`` (issue 29 item 8): instant (no torch, open3d, mlflow, hydra or model imported), one line
per method, each description one whole sentence read from the method's own config file."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from bench import registry
from bench.config import conf_dir, first_sentence, method_description, summary
from conftest import ROOT, run_cli

HEAVY = ("torch", "open3d", "mlflow", "hydra", "omegaconf", "kiss_icp", "matplotlib", "pandas", "scipy")


def test_list_imports_nothing_heavy():
    code = ("import io, contextlib, sys\n"
            "from bench.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    assert main(['list']) == 0\n"
            f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]", f"bench list imported {r.stdout.strip()}"


def test_list_is_one_line_a_method_each_a_whole_sentence_from_its_config():
    r = run_cli("list")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == len(registry.available())  # one line a method
    for line in lines:
        name, kind, text = line.split(None, 2)
        text, note, why = text.partition(" (unavailable: ")  # an optional extra not installed here
        assert not note or (why.endswith(")") and "pip install" in why), line
        assert text.endswith("."), line
        assert text.count("(") == text.count(")"), line  # never cut inside a bracket
        assert kind == method_description(name).kind
        assert text == summary(conf_dir() / "method" / f"{name}.yaml")
    rows = {line.split()[0]: line for line in lines}
    # the three Open3D peers say which algorithm each is; the descriptions cut before were whole sentences
    assert len({rows[n].split(None, 2)[2] for n in ("o3d_p2p", "o3d_p2l", "o3d_gicp")}) == 3
    for name in ("descriptor_match", "dgr", "predator_lite"):
        assert not rows[name].endswith(("then one", "in FCGF's", "encoder without")), rows[name]


def test_list_json_and_prepares():
    rows = {r["name"]: r for r in json.loads(run_cli("list", "--json").stdout)}
    assert rows["identity"]["kind"] == "floor" and "prepares" not in rows["identity"]
    assert rows["naricp_gicp"]["description"].startswith("NAR-GICP")


@pytest.mark.parametrize("text, sentence", [
    ("One thing. Another.", "One thing."),
    ("Nearest neighbour, then one\n Procrustes: a floor. More.", "Nearest neighbour, then one Procrustes: a floor."),
    ("DGR (Choy et al. 2020), adapted. Next", "DGR (Choy et al. 2020), adapted."),
    ("Features (k-NN. See X) kept, e.g. Open3D's. Then", "Features (k-NN. See X) kept, e.g. Open3D's."),
    ('As the paper\'s "Learned. Baselines" says. Then', 'As the paper\'s "Learned. Baselines" says.'),
    ("no full stop at the end", "no full stop at the end."),
    ("", ""),
])
def test_first_sentence_is_whole(text, sentence):
    assert first_sentence(text) == sentence


def test_summary_skips_the_package_line(tmp_path):
    p = tmp_path / "x.yaml"
    p.write_text("# @package _global_\n# What it is: a study\n# of two lines. Then more.\nname: x\n# not this\n")
    assert summary(p) == "What it is: a study of two lines."
    p.write_text("name: x\n")
    assert summary(p) == ""
    p.write_text("# Every table, one command (tables.py):\n#   bench run experiment=paper  # quick\n# More.\n")
    assert summary(p) == "Every table, one command (tables.py)."  # an example command ends the paragraph
    p.write_text("# Robustness against the noise std\n#\n# Then more\n")
    assert summary(p) == "Robustness against the noise std."


def test_a_missing_extra_is_said_with_its_install_command(monkeypatch):
    from importlib import metadata

    from bench.cli import listing

    assert method_description("nar_clrs_reference").extra == "clrs"
    monkeypatch.setattr(metadata, "requires", lambda dist: ['torch>=2.4', 'dm-clrs==2.0.3; extra == "clrs"',
                                                            'jax; extra == "clrs"', 'ruff; extra == "dev"'])

    def version(dist):
        if dist == "dm-clrs":
            raise metadata.PackageNotFoundError(dist)
        return "1.0"

    monkeypatch.setattr(metadata, "version", version)
    assert listing.extra_missing("clrs") == "unavailable: dm-clrs not installed (pip install -e '.[clrs]')"
    monkeypatch.setattr(metadata, "version", lambda dist: "1.0")
    assert listing.extra_missing("clrs") == ""


def test_an_installed_plugin_is_listed_from_its_own_yaml(tmp_path):
    from conftest import installed_plugin

    r = run_cli("list", env=installed_plugin(tmp_path))
    assert r.returncode == 0, r.stderr
    line = next(x for x in r.stdout.splitlines() if x.startswith("soft_match "))
    assert line.split()[1] == "learned"
    assert line.endswith("SoftMatch (tests/plugins/soft_match): found beside its module, as a plugin's config is.")
