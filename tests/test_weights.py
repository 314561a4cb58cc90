"""Shipped weights (bench.runner.weights): a trained cell is written with its manifest entry; a later run whose
cell matches loads it (and says so), one that differs trains and names the difference, a tampered file is refused."""
from __future__ import annotations

import json

import pytest

TINY = ["datasets=[synthetic]", "+data_overrides.synthetic.sizes={train: 8, val: 4, test: 6}",
        "+data_overrides.synthetic.num_points=12", "progress=false", "share_models=never",
        "+method_overrides.difficp.steps=4", "+method_overrides.naricp_p2pv1={steps: 3, hidden: 8}"]
METHODS = "methods=[identity,difficp,naricp_p2pv1]"


def _run(tmp_path, *extra, workdir="a", methods=METHODS):
    from bench.config import compose
    from bench.runner import run

    return run(compose([methods, *TINY, f"workdir={tmp_path / workdir}", f"weights_dir={tmp_path / 'weights'}",
                        *extra]))


def _tags(workdir, suite_id):
    from mlflow.tracking import MlflowClient

    c = MlflowClient(f"sqlite:///{workdir / 'mlflow.db'}")
    exp = c.get_experiment_by_name("bench").experiment_id
    return {r.data.tags["bench.cell"]: r.data.tags
            for r in c.search_runs([exp], filter_string=f"tags.`mlflow.parentRunId` = '{suite_id}'")}


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("weights")
    out = _run(tmp, "ship_weights=true")
    return tmp, out


def test_shipping_only_the_missing_ones_loads_the_rest(shipped, tmp_path, capfd):
    import shutil

    src, _ = shipped
    shutil.copytree(src / "weights", tmp_path / "weights")
    (tmp_path / "weights" / "naricp_p2pv1_at_synthetic.pt").unlink()
    before = json.loads((tmp_path / "weights" / "manifest.json").read_text())["models"]
    del before["naricp_p2pv1@synthetic"]
    (tmp_path / "weights" / "manifest.json").write_text(json.dumps({"format": 1, "models": before}))
    _run(tmp_path, "ship_weights=true", "train=false")
    said = capfd.readouterr().err
    after = json.loads((tmp_path / "weights" / "manifest.json").read_text())["models"]
    assert after["difficp@synthetic"] == before["difficp@synthetic"]  # loaded, not trained or written again
    assert "difficp|synthetic: shipped weights" in said and "naricp_p2pv1|synthetic: shipped as" in said
    from bench.runner import weights

    new = after["naricp_p2pv1@synthetic"]
    assert new["sha256"] == weights.sha256(tmp_path / "weights" / new["file"])


def test_a_shipping_run_writes_each_learned_model_with_its_manifest_entry(shipped):
    from bench.checkpoint import load_checkpoint
    from bench.runner import weights

    tmp, out = shipped
    manifest = json.loads((tmp / "weights" / "manifest.json").read_text())
    models = manifest["models"]
    assert sorted(models) == ["difficp@synthetic", "naricp_p2pv1@synthetic"]  # the learned ones, not the floor
    for name, e in models.items():
        path = tmp / "weights" / e["file"]
        assert e["sha256"] == weights.sha256(path) and e["bytes"] == path.stat().st_size
        assert e["method"] == name.split("@")[0] and e["dataset"] == "synthetic" and e["preset"] == "quick"
        assert e["data"]["train_pairs"] == 8 and e["data"]["val_pairs"] == 4
        assert e["train_seconds"] > 0 and e["commit"]
        # the test metrics it reached, as the run logged them
        logged = out["results"][e["method"]]["synthetic"]
        assert e["metrics"] and all(e["metrics"][k] == pytest.approx(logged[k]) for k in e["metrics"])
        payload = load_checkpoint(path)  # weights_only=True: tensors and plain data only
        assert payload["bench_method"] == e["method"] and "state" in payload  # what model.pt holds: register reads it
    assert models["naricp_p2pv1@synthetic"]["config"]["hidden"] == 8


def test_each_entry_evaluates_again_to_its_recorded_metrics(shipped, tmp_path):
    """What tests/test_shipped_weights.py does for the repository's own weights, on the fixture's."""
    from bench.runner import weights

    src, _ = shipped
    folder = src / "weights"
    over = {"data_overrides": {"synthetic": {"sizes": {"train": 8, "val": 4, "test": 6}, "num_points": 12}}}
    for name, entry in weights.read_manifest(folder).items():
        entry = {**entry}
        # the fixture's data are not the preset's: rebuild them with the run's overrides
        got = _evaluate_with_overrides(folder, entry, tmp_path, over["data_overrides"]["synthetic"])
        assert got.keys() == entry["metrics"].keys(), name
        for k, v in entry["metrics"].items():
            assert got[k] == pytest.approx(v, rel=1e-6, abs=1e-9), (name, k)


def _evaluate_with_overrides(folder, entry, tmp_path, data_over):
    from unittest import mock

    from bench import config
    from bench.runner import rescore

    real = config.data_config

    def data_config(name, preset, overrides=None):
        return real(name, preset, {**data_over, **dict(overrides or {})})

    with mock.patch.object(config, "data_config", data_config):
        return rescore.evaluate_entry(folder, entry, tmp_path / "cache")


def test_a_matching_run_loads_the_shipped_models_and_gets_their_metrics(shipped, capfd):
    tmp, first = shipped
    out = _run(tmp, workdir="b")
    said = capfd.readouterr().err
    tags = _tags(tmp / "b", out["suite_run_id"])
    for m in ("difficp", "naricp_p2pv1"):
        assert tags[f"{m}|synthetic"]["bench.weights"].startswith(f"shipped {m}_at_synthetic.pt")
        assert f"{m}|synthetic: shipped weights {tmp / 'weights' / f'{m}_at_synthetic.pt'}" in said
        for k, v in first["results"][m]["synthetic"].items():
            if not k.startswith(("time/", "fit/")):
                assert out["results"][m]["synthetic"][k] == pytest.approx(v, rel=1e-9, abs=1e-12), (m, k)
    assert "bench.weights" not in tags["identity|synthetic"]


def test_another_setting_trains_and_says_which_key_differs(shipped, capfd):
    tmp, _ = shipped
    out = _run(tmp, "method_overrides.naricp_p2pv1.hidden=16", workdir="c")
    said = capfd.readouterr().err
    tags = _tags(tmp / "c", out["suite_run_id"])
    why = tags["naricp_p2pv1|synthetic"]["bench.weights"]
    assert why.startswith("trained: the shipped naricp_p2pv1@synthetic was trained with another setting")
    assert "hidden=16 (shipped: 8)" in why and "hidden=16 (shipped: 8)" in said
    assert tags["difficp|synthetic"]["bench.weights"].startswith("shipped ")
    # other data, another seed: named too
    out = _run(tmp, "seed=3", "train=false", workdir="d", methods="methods=[difficp]")
    why = _tags(tmp / "d", out["suite_run_id"])["difficp|synthetic"]["bench.weights"]
    assert "seed" in why


def test_train_true_trains_even_where_the_weights_match(shipped):
    tmp, _ = shipped
    out = _run(tmp, "train=true", workdir="e", methods="methods=[difficp]")
    tags = _tags(tmp / "e", out["suite_run_id"])
    assert "bench.weights" not in tags["difficp|synthetic"] and "bench.weights_shipped" not in tags["difficp|synthetic"]


def test_a_tampered_file_is_refused_naming_it(shipped, tmp_path):
    import shutil

    src, _ = shipped
    shutil.copytree(src / "weights", tmp_path / "weights")
    path = tmp_path / "weights" / "difficp_at_synthetic.pt"
    blob = bytearray(path.read_bytes())
    blob[-10] ^= 0xFF
    path.write_bytes(bytes(blob))
    out = _run(tmp_path, methods="methods=[identity,difficp]")
    assert out["failed_cells"] == ["difficp|synthetic"]
    err = out["results"]["difficp"]["synthetic"]["error"]
    assert f"shipped weights {path}: checksum" in err and "refused" in err


def test_differences_name_each_key_and_split():
    from bench.runner.weights import differences

    want = {"format": 1, "base": "dcp", "preset": "quick", "config": {"hidden": 32, "lr": 0.001},
            "data": {"train": "a", "train_pairs": 8, "val": "b", "val_pairs": 4}, "seed": 1, "device": "cpu"}
    assert differences(want, want) == []
    other = {**want, "config": {"hidden": 64}, "data": {**want["data"], "train": "z"}, "device": "cuda"}
    diff = differences(other, want)
    assert "device 'cpu' (shipped: 'cuda')" in diff
    assert "hidden=32 (shipped: 64)" in diff and "lr=0.001 (shipped: '<unset>')" in diff
    assert any(d.startswith("the train split (8 pairs, hash a; shipped: 8 pairs, hash z)") for d in diff)


def _test_pair(tmp_path):
    import numpy as np

    from bench.config import data_config
    from bench.data import synthetic

    over = {"sizes": {"train": 8, "val": 4, "test": 6}, "num_points": 12}
    test = synthetic.build(data_config("synthetic", "quick", over), 0, tmp_path / "cache", progress=False)["synthetic"].test
    np.save(tmp_path / "s.npy", test.src[0].double().numpy())
    np.save(tmp_path / "t.npy", test.tgt[0].double().numpy())
    return str(tmp_path / "s.npy"), str(tmp_path / "t.npy")


def test_register_takes_a_shipped_model_by_name_as_the_suite_scored_it(shipped, tmp_path, capsys):
    import numpy as np
    from mlflow.tracking import MlflowClient

    from bench.cli import main

    src, _ = shipped
    s, t = _test_pair(tmp_path)
    folder = str(src / "weights")
    assert main(["register", s, t, "--model", "difficp@synthetic", "--weights-dir", folder, "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["method"] == "difficp"  # --method left out: the model's own
    # the same pair's result as the shipping suite logged it (the test split's first pair)
    c = MlflowClient(f"sqlite:///{src / 'a' / 'mlflow.db'}")
    exp = c.get_experiment_by_name("bench").experiment_id
    (cell,) = c.search_runs([exp], filter_string="tags.`bench.cell` = 'difficp|synthetic'")
    import pandas as pd

    pairs = pd.read_csv(c.download_artifacts(cell.info.run_id, "pairs.csv", str(tmp_path / "dl")))
    from bench.config import data_config
    from bench.data import synthetic

    test = synthetic.build(data_config("synthetic", "quick", {"sizes": {"train": 8, "val": 4, "test": 6},
                                                               "num_points": 12}), 0, tmp_path / "cache",
                           progress=False)["synthetic"].test
    T, G = np.asarray(out["T_tgt_src"]), test.T_gt[0].double().numpy()
    assert np.linalg.norm(T[:3, 3] - G[:3, 3]) == pytest.approx(pairs["gt/rte_m"].iloc[0], abs=1e-3)


def test_register_refuses_an_unknown_name_another_method_and_a_training_setting(shipped, tmp_path, capsys):
    from bench.cli import main

    src, _ = shipped
    s, t = _test_pair(tmp_path)
    folder = str(src / "weights")
    assert main(["register", s, t, "--model", "dcp@synthetic", "--weights-dir", folder]) == 2
    assert "no such shipped model" in capsys.readouterr().err
    assert main(["register", s, t, "--model", "difficp@synthetic", "--method", "dcp", "--weights-dir", folder]) == 2
    assert "is a 'difficp' model, not --method 'dcp'" in capsys.readouterr().err
    assert main(["register", s, t, "--model", "naricp_p2pv1@synthetic", "--weights-dir", folder,
                 "--set", "hidden=64"]) == 2
    err = capsys.readouterr().err
    assert "--set hidden=64 (trained with 8)" in err and "readout" in err  # the keys that may change are named
    # an inference key may change: the same model read out another way
    assert main(["register", s, t, "--model", "naricp_p2pv1@synthetic", "--weights-dir", folder,
                 "--set", "readout=correspondences"]) == 0
    assert main(["register", s, t, "--model", "difficp@synthetic", "--weights-dir", folder, "--preset", "paper"]) == 2
    assert "trained at preset 'quick'" in capsys.readouterr().err
