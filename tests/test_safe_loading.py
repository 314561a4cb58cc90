"""Guard: nothing in bench unpickles untrusted files. Every torch.load passes
weights_only=True, no np.load allows pickles, and pickle.load(s) is not used."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted((ROOT / "bench").rglob("*.py")) + sorted((ROOT / "scripts").rglob("*.py"))


def _calls(path: Path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            owner = f.value.id if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) else ""
            kw = {k.arg: k.value for k in node.keywords}
            yield node.lineno, owner, name, kw


def _true(node) -> bool:
    return isinstance(node, ast.Constant) and node.value is True


@pytest.mark.parametrize("path", SOURCES, ids=[str(p.relative_to(ROOT)) for p in SOURCES])
def test_no_unsafe_loads(path):
    bad = []
    for line, owner, name, kw in _calls(path):
        if owner == "torch" and name == "load" and not _true(kw.get("weights_only")):
            bad.append(f"{line}: torch.load without weights_only=True")
        if owner in ("np", "numpy") and name == "load" and _true(kw.get("allow_pickle")):
            bad.append(f"{line}: np.load(allow_pickle=True)")
        if owner in ("pickle", "cPickle", "dill", "joblib") and name in ("load", "loads"):
            bad.append(f"{line}: {owner}.{name}")
    assert not bad, f"{path}: " + "; ".join(bad)


def test_the_guard_can_fail(tmp_path):
    p = tmp_path / "x.py"
    p.write_text("import torch, pickle\ntorch.load('a')\ntorch.load('b', weights_only=False)\npickle.loads(b'')\n")
    found = [(line, owner, name) for line, owner, name, kw in _calls(p)
             if (owner, name) in (("torch", "load"), ("pickle", "loads")) and not _true(kw.get("weights_only"))]
    assert [f[0] for f in found] == [2, 3, 4]
