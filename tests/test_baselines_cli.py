"""Every learned baseline, as a user takes it away from a suite: the cell's `model.pt` through
`bench register --checkpoint` gives the suite's own result on a test pair, and the same seed
gives the same metrics."""
from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest
import torch

from bench import metrics as M

BASELINES = ["dcp", "difficp", "dgr", "geotransformer_lite", "predator_lite"]
DATA = ["datasets=[synthetic]", "+data_overrides.synthetic.sizes={train: 8, val: 2, test: 3}",
        "+data_overrides.synthetic.num_points=16", "progress=false"]


def _suite(name, workdir, seed=0):
    from bench.config import compose
    from bench.config import method_config
    from bench.runner import run

    keys = method_config(name, "quick")
    small = {"steps": 3, "val_every": 1000, "checkpoint_every": 1000, "batch_size": 4}
    over = [f"+method_overrides.{name}.{k}={v}" for k, v in small.items() if k in keys]
    return run(compose([f"workdir={workdir}", f"methods=[{name}]", f"seed={seed}", *DATA, *over]))


@pytest.mark.parametrize("name", BASELINES)
def test_model_pt_registers_from_the_cli_as_in_the_suite(name, tmp_path):
    from bench.cli import main
    from bench.config import data_config
    from bench.data import synthetic
    from bench.tracking import Tracker, default_uri

    torch.set_num_threads(1)
    out = _suite(name, tmp_path)
    assert "error" not in out["results"][name]["synthetic"], out["results"][name]
    tr = Tracker(default_uri(tmp_path), "bench", tmp_path)
    (cell,) = tr.cells(out["suite_run_id"])[f"{name}|synthetic"]
    model = tr.client.download_artifacts(cell.run_id, "model.pt", str(tmp_path / "dl"))
    pairs = tr.load_table(cell.run_id, "pairs.csv")
    test = synthetic.build(data_config("synthetic", "quick", {"sizes": {"train": 8, "val": 2, "test": 3},
                                                              "num_points": 16}),
                           0, tmp_path / ".bench" / "cache", progress=False)["synthetic"].test
    np.save(tmp_path / "s.npy", test.src[0].double().numpy())
    np.save(tmp_path / "t.npy", test.tgt[0].double().numpy())
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        rc = main(["register", str(tmp_path / "s.npy"), str(tmp_path / "t.npy"), "--method", name,
                   "--checkpoint", model, "--json"])
    assert rc == 0
    T = torch.as_tensor(json.loads(buf.getvalue())["T_tgt_src"])[None]
    assert float(M.rte_m(T, test.T_gt[:1].double())[0]) == pytest.approx(float(pairs["gt/rte_m"].iloc[0]), abs=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("name", BASELINES)
def test_same_seed_same_metrics(name, tmp_path):
    a = _suite(name, tmp_path / "a", seed=3)["results"][name]["synthetic"]
    b = _suite(name, tmp_path / "b", seed=3)["results"][name]["synthetic"]
    drop = ("time/", "fit/")
    assert {k: v for k, v in a.items() if not k.startswith(drop)} == {k: v for k, v in b.items() if not k.startswith(drop)}
