"""Configs are data: every file composes, every method and dataset config instantiates."""
import inspect

import pytest

from bench import registry
from bench.config import compose
from bench.config import conf_dir, data_config, method_config
from bench.data import registry as data_registry


@pytest.mark.parametrize("preset", sorted(p.stem for p in (conf_dir() / "preset").glob("*.yaml")))
def test_suite_config_composes(preset):
    cfg = compose([f"preset={preset}"])
    assert cfg.preset.name == preset and list(cfg.methods) and list(cfg.datasets)
    for m in cfg.methods:
        registry.resolve(m)


def test_every_method_has_a_config_and_every_config_a_method():
    files = {p.stem for p in (conf_dir() / "method").glob("*.yaml")}
    assert files == set(registry.BUILTIN)


@pytest.mark.parametrize("name", sorted(registry.BUILTIN))
@pytest.mark.parametrize("preset", ["quick", "paper"])
def test_method_config_instantiates(name, preset):
    cls = registry.resolve(name)
    cfg = method_config(name, preset)
    inspect.signature(cls).bind(**cfg)
    cls(**cfg)


def test_every_method_is_described_and_the_description_is_no_constructor_argument(tmp_path):
    """Every built-in method file says how tables show it (``describe:``: a group, a place), each
    place once; the block never reaches the constructor; a bad block is refused."""
    from bench.api import BenchError
    from bench.config import GROUPS, _describe_file, described, method_description

    orders = {}
    for name in registry.BUILTIN:
        d = method_description(name)
        assert d.group in GROUPS and d.order is not None, (name, d)
        assert d.kind == registry.resolve(name).kind, (name, d)  # what bench list shows without importing it
        orders.setdefault(d.order, []).append(name)
        assert "describe" not in method_config(name, "paper")
    assert all(len(v) == 1 for v in orders.values()), orders
    assert described("teacher") == ["p2p_icp", "p2l_icp", "g_icp"]
    assert method_description("naricp_p2pv2_plus") == method_description("naricp_p2pv2_plus")  # cached, same
    assert method_description("naricp_gicp").group == "nar"  # from base/naricp.yaml, the include
    assert method_description("no_such_method").label == ""
    bad = tmp_path / "bad.yaml"
    bad.write_text("describe: {group: teachers}\n")
    with pytest.raises(BenchError, match="teachers"):
        _describe_file(bad, 0)


def test_every_dataset_has_a_config():
    files = {p.stem for p in (conf_dir() / "data").glob("*.yaml")}
    assert files == set(data_registry.BUILTIN)
    for name in data_registry.BUILTIN:
        for preset in ("quick", "paper"):
            assert isinstance(data_config(name, preset), dict)
        assert callable(data_registry.resolve(name))


@pytest.mark.parametrize("exp", [pytest.param(e, marks=pytest.mark.slow) if e == "calibration" else e  # ~1,000 cells
                                 for e in sorted(p.stem for p in (conf_dir() / "experiment").glob("*.yaml"))])
def test_experiment_configs_compose(exp):
    from bench.runner.plan import check_model_of, method_spec
    from bench.runner.tables import table_jobs
    from bench.schema import validate

    cfg = validate(compose([f"experiment={exp}"]))
    # a registered method, or a variant of one, with a config that constructs; a model_of names a method that trains it
    check_model_of([method_spec(m, "quick", cfg["method_variants"], cfg["method_overrides"].get(m)) for m in cfg["methods"]])
    for d in cfg["datasets"]:
        data_registry.resolve(d)
    if cfg.get("tables"):  # experiment=paper: every table composes, at both presets
        for preset in ("quick", "paper"):
            over = [f"experiment={exp}", f"preset={preset}"]
            for job in table_jobs(validate(compose(over)), over):
                tcfg = validate(compose(job["overrides"]))
                for m in tcfg["methods"]:
                    method_spec(m, preset, tcfg["method_variants"], tcfg["method_overrides"].get(m))


def test_an_all_digit_group_id_stays_an_id():
    """hydra reads ``+group_id=341939088172`` as an integer; a uuid's first 12 hex digits are all digits
    about once in 300 tables runs, and the runner (or a user joining a seed) passes it on unquoted or quoted."""
    from bench.errors import BenchError
    from bench.schema import validate

    for arg in ("+group_id=341939088172", "+group_id='341939088172'"):
        assert validate(compose([arg]))["group_id"] == "341939088172"
    with pytest.raises(BenchError, match="group_id"):
        validate(compose(["+group_id=[1,2]"]))
