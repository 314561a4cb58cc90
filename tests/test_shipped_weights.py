"""The repository's shipped weights (weights/, issue 30): every file is the manifest's (checksum, size), nothing
else is there, and every model evaluated again on its manifest's test split reaches the manifest's metrics
(inference only: the data rebuilt from their config, the runner's own evaluation)."""
from __future__ import annotations

import pytest

from bench.runner import rescore, weights

FOLDER = weights.weights_dir({})
ENTRIES = weights.read_manifest(FOLDER)


def test_the_repository_ships_weights_and_each_file_is_the_manifests():
    assert ENTRIES, f"no shipped weights in {FOLDER} (bench run experiment=weights writes them)"
    listed = {e["file"] for e in ENTRIES.values()}
    present = {p.name for p in FOLDER.iterdir() if p.is_file() and not p.name.startswith(".")} - {weights.MANIFEST}
    assert present == listed, f"files not in the manifest: {sorted(present - listed)}; missing: {sorted(listed - present)}"
    for name, e in ENTRIES.items():
        path = FOLDER / e["file"]
        assert path.stat().st_size == e["bytes"], name
        assert weights.sha256(path) == e["sha256"], f"{path}: checksum is not the manifest's"
        assert name == weights.entry_name(e["base"], e["dataset"]) and e["preset"] == "quick"
        assert e["commit"] and not e["commit"].endswith("(dirty)"), f"{name} was trained from a dirty tree"
    assert sum(e["bytes"] for e in ENTRIES.values()) < 64 * 2**20  # a few tens of MB at most


@pytest.mark.parametrize("name", sorted(ENTRIES))
def test_a_shipped_model_reaches_its_manifests_metrics_again(name, tmp_path_factory):
    entry = ENTRIES[name]
    cache = tmp_path_factory.getbasetemp() / "shipped-weights-cache"  # one data build for every entry
    got = rescore.evaluate_entry(FOLDER, entry, cache)
    assert got.keys() == entry["metrics"].keys()
    for k, v in entry["metrics"].items():
        assert got[k] == pytest.approx(v, rel=1e-5, abs=1e-7), (name, k)
