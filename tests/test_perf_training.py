"""bench.perf.training: each learned method's quick training seconds, timed as the runner trains a cell."""
import json

import pytest

from bench.perf import training

TINY = ["+data_overrides.synthetic.sizes={train: 8, val: 4, test: 4}", "+data_overrides.synthetic.num_points=12"]


def test_a_probe_extrapolates_the_presets_length_from_the_loops_own_time_split(tmp_path, capsys):
    out = training.main(["--methods", "difficp", "naricp_p2pv1", "--datasets", "synthetic", "--probe", "2",
                         "--workdir", str(tmp_path), *TINY])
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == json.loads(json.dumps(out))
    cells = {c["method"]: c for c in out["cells"]}
    assert set(cells) == {"difficp", "naricp_p2pv1"}
    from bench.factory import create

    for name, c in cells.items():
        assert "error" not in c, c
        ts = create(name).train_settings
        assert c["steps"] == ts.total_steps() > 2 and c["timed_steps"] == 2
        assert c["how"] == "extrapolated from 2 steps"
        assert c["seconds"] == pytest.approx(c["fixed_seconds"] + c["seconds_per_step"] * c["steps"]
                                             + c["seconds_per_validation"] * c["validations"])
        assert c["validations"] == -(-c["steps"] // ts.val_every)
        assert c["seconds"] > c["timed_seconds"] - c["fixed_seconds"]
    assert out["per_method_max_s"].keys() == cells.keys()
    assert out["over_budget"] == sorted(m for m, s in out["per_method_max_s"].items() if s > out["budget_s"])


def test_probe_zero_trains_the_whole_preset_and_reports_what_it_took(tmp_path):
    out = training.main(["--methods", "difficp", "--datasets", "synthetic", "--probe", "0", "--workdir", str(tmp_path),
                         *TINY, "+method_overrides.difficp.steps=3"])
    (c,) = out["cells"]
    assert c["how"] == "measured" and c["steps"] == c["timed_steps"] == 3 and c["seconds"] == c["timed_seconds"]


def test_the_default_methods_are_every_learned_method_that_can_run_here():
    from bench import registry

    names = training.learned_methods()
    assert {"dcp", "difficp", "dgr", "geotransformer_lite", "predator_lite", "naricp_p2pv1", "nar_clrs"} <= set(names)
    assert all(registry.resolve(n).kind == "learned" for n in names)
    assert not {"identity", "p2p_icp", "o3d_gicp"} & set(names)


def test_a_method_that_reads_object_points_gets_datasets_that_keep_them(tmp_path):
    out = training.main(["--methods", "naricp_p2pv1_contrastive", "--datasets", "synthetic", "--probe", "1",
                         "--workdir", str(tmp_path), "--object-points", "4", *TINY,
                         "+method_overrides.naricp_p2pv1_contrastive={hidden: 8, contrastive_steps: 2}"])
    (c,) = out["cells"]
    assert "error" not in c, c
    assert c["timed_steps"] == 1
