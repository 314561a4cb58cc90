"""A shipped model scored again on its test split, as its cell scored it (tests/test_shipped_weights.py): its own
module, above the runner's cell and suite, which the weights module sits under."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from ..checkpoint import CheckpointError
from . import weights
from .cell import Suite
from .models import data_digest
from .suite import rr_thresholds


def test_split(entry: Mapping[str, Any], cache_dir: Path):
    """The test split shipped model ``entry`` was scored on, rebuilt from its dataset's config at the entry's
    preset and seed; a split that is not that one (its digest) is a :class:`CheckpointError`."""
    from ..config import data_config
    from ..data import registry as data_registry

    built = data_registry.build(str(entry["data_name"]), data_config(str(entry["data_name"]), str(entry["preset"])),
                                int(entry["data_seed"]), Path(cache_dir), progress=False)
    if entry["dataset"] not in built:
        raise CheckpointError(f"shipped {entry['name']}: its dataset {entry['dataset']} is not a variant of "
                              f"{entry['data_name']} any more ({', '.join(built)})")
    test = built[str(entry["dataset"])].test
    if data_digest(test) != entry["test"]["digest"] or len(test) != entry["test"]["pairs"]:
        raise CheckpointError(f"shipped {entry['name']}: the test split is not the one it was scored on "
                              f"({len(test)} pairs, digest {data_digest(test)}; recorded {entry['test']})")
    return test


def score(method, test, name: str, preset: str, seed: int) -> dict[str, float]:
    """``method`` (built, trained) on ``test`` as a cell scores it: the runner's evaluation, the teacher's output
    where the method has one, the cell's metrics; the :data:`weights.SHIPPED_METRICS` of them."""
    from .evaluate import cell_metrics, evaluate, pair_table
    from .log import seed_everything

    from ..config import _yaml, conf_dir

    seed_everything(int(seed))
    batch = int(_yaml(conf_dir() / "preset" / f"{preset}.yaml").get("eval_batch_size", 64))  # the preset's own
    # the default suite's RR protocol: what experiment=weights logs (its entries' gt/rr)
    cfg = {"preset": {"name": preset, "eval_batch_size": batch}, "method_overrides": {}, "rr_protocol": "paper"}
    suite = Suite(None, "", cfg, {}, rr_thresholds(cfg), False)
    ev = evaluate(method, test, suite.eval_batch_size, "cpu", False, desc=name)
    teacher_name = getattr(method, "teacher", None)
    teacher = (suite.teacher_eval(teacher_name, name, test, getattr(method, "teacher_cfg", None))
               if teacher_name else None)
    cols = pair_table(test, ev, teacher, test.meta.get("direction", "tgt_to_src"))
    metrics, _, _ = cell_metrics(cols, ev, teacher, test, method, suite.thresholds)
    return weights.shipped_metrics(metrics)


def evaluate_entry(folder: Path, entry: Mapping[str, Any], cache_dir: Path) -> dict[str, float]:
    """Evaluate shipped model ``entry`` again on its test split, as its cell scored it (inference only): the
    split rebuilt (:func:`test_split`), the model loaded (checksum checked), :func:`score`."""
    from .. import registry

    test = test_split(entry, cache_dir)
    payload = weights.load(folder, entry)
    method = registry.build(str(payload["bench_method"]), dict(payload["method_cfg"]))
    method.load_state_dict(payload["state"])
    return score(method, test, str(entry["dataset"]), str(entry["preset"]), int(entry["seed"]))


def identity_floor(entry: Mapping[str, Any], cache_dir: Path) -> dict[str, float]:
    """The identity floor on ``entry``'s test split, scored as a cell (what a shipped model must beat)."""
    from .. import registry

    return score(registry.build("identity", {}), test_split(entry, cache_dir), str(entry["dataset"]),
                 str(entry["preset"]), int(entry["seed"]))
