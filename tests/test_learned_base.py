"""The learned-method base: a 30-line method (tests/plugins/soft_match: a model, a loss and a
YAML) trains through it and passes the conformance test; the grown TrainConfig does what it says."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest
import torch

from bench import metrics as M
from bench import registry
from bench.api import BenchError, FitContext
from bench.config import method_config
from bench.data.synthetic import DEFAULTS, make_split
from bench.factory import create
from bench.train import TrainConfig, make_optimizer, train

PLUGIN = Path(__file__).resolve().parent / "plugins" / "soft_match"


@pytest.fixture
def soft_match(monkeypatch):
    monkeypatch.syspath_prepend(str(PLUGIN))
    monkeypatch.setattr(registry, "_entry_points", lambda: {"soft_match": "soft_match:SoftMatch"})
    return "soft_match"


def _data():
    cfg = dict(DEFAULTS, num_points=24, rotation_max_deg=20.0, translation_max_m=3.0)
    return make_split(cfg, 64, 0, "train"), make_split(cfg, 8, 1, "val"), make_split(cfg, 16, 2, "test")


def test_a_plugin_method_brings_its_yaml_and_learns(soft_match, tmp_path):
    cfg = method_config(soft_match)
    assert cfg["optimizer"] == "adamw" and cfg["schedule"] == "cosine"  # read from the YAML beside the module
    train_set, val, test = _data()
    m = create(soft_match)
    curve = []
    figures = m.fit(train_set, val, FitContext(seed=0, progress=False, checkpoint_dir=str(tmp_path / "ck"),
                                               log=lambda d, s: curve.append(d.get("loss"))))
    assert figures["steps"] == 150 and "val/loss" in figures
    losses = [c for c in curve if c is not None]
    assert losses[-1] < 0.2 * losses[0]
    b = test.batch(slice(0, len(test)))
    T = m.register(b).T_tgt_src
    eye = torch.eye(4).expand_as(T)
    assert float(M.rte_m(T, b.T_gt).mean()) < 0.5 * float(M.rte_m(eye, b.T_gt).mean())
    assert float(M.rre_deg(T, b.T_gt).mean()) < 0.5 * float(M.rre_deg(eye, b.T_gt).mean())
    # a checkpoint round trip predicts the same
    other = create(soft_match)
    other.load_state_dict(m.state_dict())
    assert torch.equal(other.register(b).T_tgt_src, T)


def test_the_plugin_passes_the_conformance_test(soft_match, tmp_path):
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from test_conformance import test_method_conformance

    test_method_conformance(soft_match, tmp_path)


def test_same_seed_same_weights_other_seed_other_weights(soft_match, tmp_path):
    train_set, val, _ = _data()

    def weights(seed, d):
        m = create(soft_match, steps=5)
        m.fit(train_set, val, FitContext(seed=seed, progress=False, checkpoint_dir=str(tmp_path / d)))
        return torch.cat([p.detach().flatten() for p in m.model.parameters()])

    assert torch.equal(weights(1, "a"), weights(1, "b"))
    assert not torch.equal(weights(1, "c"), weights(2, "d"))


def test_schedules_are_pure_functions_of_the_step():
    cos = TrainConfig(steps=100, lr=1.0, schedule="cosine", min_lr=0.1)
    assert cos.lr_at(0) == 1.0 and math.isclose(cos.lr_at(50), 0.55) and math.isclose(cos.lr_at(100), 0.1)
    step = TrainConfig(steps=100, lr=1.0, schedule="step", lr_step_every=10, lr_gamma=0.5)
    assert step.lr_at(9) == 1.0 and step.lr_at(10) == 0.5 and step.lr_at(35) == 0.125
    assert TrainConfig(lr=0.3).lr_at(999) == 0.3


def test_epochs_count_the_steps_of_the_data():
    assert TrainConfig(epochs=3, batch_size=8, num_pairs=100).total_steps() == 36
    assert TrainConfig(steps=7).total_steps() == 7
    with pytest.raises(BenchError, match="epochs"):
        TrainConfig(epochs=2, num_pairs=0)


@pytest.mark.parametrize("name,cls", [("adam", torch.optim.Adam), ("adamw", torch.optim.AdamW), ("sgd", torch.optim.SGD)])
def test_optimisers_and_weight_decay(name, cls):
    p = torch.nn.Parameter(torch.ones(3))
    opt = make_optimizer([p], TrainConfig(optimizer=name, weight_decay=0.5, lr=0.1))
    assert type(opt) is cls and opt.param_groups[0]["weight_decay"] == 0.5
    with pytest.raises(BenchError, match="optimizer='lion'"):
        TrainConfig(optimizer="lion")
    with pytest.raises(BenchError, match="schedule='linear'"):
        TrainConfig(schedule="linear")


def test_the_schedule_reaches_the_optimiser():
    p = torch.nn.Parameter(torch.zeros(1))
    module = torch.nn.Module()
    module.p = p
    seen = []
    train(module, lambda m, b, g: ((m.p - 1.0).square().sum(), {}), lambda s: None, None,
          TrainConfig(steps=4, lr=1.0, schedule="step", lr_step_every=2, lr_gamma=0.5, optimizer="sgd", momentum=0.0,
                      log_every=1, progress=False, val_every=100, checkpoint_every=100),
          lambda d, s: seen.append(d["lr"]), None)
    assert seen == [1.0, 1.0, 0.5, 0.5]


# ----------------------------------------------------------------------------- typed configs


def test_take_pops_its_fields_and_casts_them_to_their_declared_types():
    from dataclasses import dataclass

    from bench.methods.learned import take

    @dataclass(frozen=True)
    class Net:
        width: float = 1.0
        k: int = 4
        gate: float | None = 1.0
        layers: tuple[str, ...] = ("a",)
        on: bool = False

    cfg = {"width": 2, "k": 3.0, "gate": None, "layers": ["x", "y"], "x_on": True, "steps": 5}
    net = take(Net, cfg)
    assert net == Net(width=2.0, k=3, gate=None, layers=("x", "y")) and type(net.width) is float
    assert cfg == {"x_on": True, "steps": 5}  # what is not the group's stays for the next one
    assert take(Net, cfg, prefix="x_") == Net(on=True) and cfg == {"steps": 5}


LEARNED = ["dcp", "predator_lite", "difficp", "dgr", "geotransformer_lite"]


@pytest.mark.parametrize("name", LEARNED)
def test_every_yaml_key_lands_in_exactly_one_typed_group(name):
    """A learned baseline's flat YAML is dealt out to its typed groups (and TrainConfig) without a key
    in two groups or in none, each with the YAML's value; an unknown key is refused."""
    import dataclasses

    from bench.methods.augment import PREFIX, Augmentation

    cfg = method_config(name, "quick")
    m = create(name)
    found: dict[str, object] = {}
    for group in vars(m).values():
        if dataclasses.is_dataclass(group) and not isinstance(group, type):
            prefix = PREFIX if isinstance(group, Augmentation) else ""
            for f in dataclasses.fields(group):
                key = prefix + f.name
                assert key not in found, f"{key} in two groups"
                found[key] = getattr(group, f.name)
    found["use_features"] = m.use_features
    for key, value in cfg.items():
        assert key in found, key
        assert found[key] == (tuple(value) if isinstance(value, list) else value), key
    with pytest.raises(BenchError, match="hiden"):
        create(name, hiden=3)
