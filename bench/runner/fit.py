"""A learned cell's model: the shipped one where its training identity matches (:mod:`.weights`), else one
another suite trained from the same config, data, seed and commit (:mod:`.models`), else trained here; then its
``model.pt`` (``bench register --checkpoint``) logged with what its training clouds were."""
from __future__ import annotations

import contextlib
import time
from pathlib import Path
from typing import Any, Mapping

from ..api import FitContext, Trainable
from ..checkpoint import save_checkpoint
from ..data import Splits
from ..data.model_inputs import describe as describe_training
from ..data.model_inputs import training_record
from ..tracking import finite
from . import models, weights
from .log import log
from .plan import MethodSpec


def fit_cell(suite, run_id: str, key: str, spec: MethodSpec, vname: str, method: Trainable, splits: Splits,
         seed: int, train_name: str) -> dict[str, Any]:
    """Train on the cell's train split (checkpoints under the suite's id, so a resume continues
    them) and store the trained method as ``model.pt`` (``bench register --checkpoint``), with what its
    training clouds were (``trained_on``, :func:`bench.data.model_inputs.training_record`: register gives a
    user's clouds the same object extraction or node count). Shipped weights whose whole training identity
    matches (:mod:`bench.runner.weights`; not with ``train=true``) are loaded instead,
    and where none match the cell says why it trains. A model another suite already trained from the same
    config, data, seed and commit is loaded instead of training it again (:mod:`bench.runner.models`; tag
    ``bench.model_reused_from`` names the run that trained it). Returns what :func:`weights.ship` needs."""
    tracker, cfg = suite.tracker, suite.cfg
    ckpt = suite.workdir / ".bench" / "checkpoints" / suite.suite_id / spec.name / vname.replace("@", "_at_")
    train_cfg = models.training_config(method, spec.cfg)
    name = weights.entry_name(spec.base, train_name)
    identity = weights.identity(spec.base, cfg["preset"]["name"], train_cfg, splits.train, splits.val, seed,
                                suite.device)
    ships = spec.cls.kind == "learned"  # the floors that fit (the mean motion) train in no time: never shipped
    entry, why = (None, "") if not ships or cfg.get("train") else \
        weights.find(weights.weights_dir(cfg), name, identity)
    if entry is not None:
        summary, fit_s, source = {}, _load_shipped(suite, run_id, key, method, entry), "shipped"
    else:
        if why:
            log(f"{key}: trains ({why})")
            tracker.set_tags(run_id, {"bench.weights": f"trained: {why}"[:4000]})
        summary, fit_s = _train_or_reuse(suite, run_id, key, spec, method, splits, seed, train_cfg, ckpt)
        source = "trained"
    tracker.log_metrics(run_id, finite({**{f"fit/{k}": v for k, v in summary.items()}, "time/fit_s": fit_s}))
    trained_on = training_record(train_name, splits.train)
    payload = {"bench_method": spec.base, "method_cfg": spec.cfg, "state": method.state_dict(),
               "trained_on": trained_on}
    model_path = save_checkpoint(ckpt / "model.pt", payload, key=key)
    tracker.log_file(run_id, model_path)
    model_id = tracker.log_model(run_id, f"{spec.name}-{vname}".replace('@', '_at_').replace('.', '_'), model_path,
                                 {"bench.method": spec.name, "bench.dataset": vname,
                                  "bench.trained_on": describe_training(trained_on),
                                  "bench.load": "bench register --checkpoint model.pt (torch.load weights_only=True)"},
                                 {"method_cfg": spec.cfg, "trained_on": trained_on})
    if model_id:
        tracker.set_tags(run_id, {"bench.model_id": model_id})
    commit = suite.tags.get("bench.git_commit", "") + (" (dirty)" if suite.tags.get("bench.git_dirty") == "true" else "")
    return {"source": source, "name": name, "identity": identity, "payload": payload, "fit_s": fit_s,
            "commit": commit}


def _load_shipped(suite, run_id: str, key: str, method: Trainable, entry: Mapping[str, Any]) -> float:
    """Load shipped model ``entry`` into ``method`` (its checksum checked: a mismatch fails the cell); its
    training seconds."""
    folder = weights.weights_dir(suite.cfg)
    stored = weights.load(folder, entry)
    method.to(suite.device)
    method.load_state_dict(stored["state"])
    method.to(suite.device)
    fit_s = float(entry.get("train_seconds", float("nan")))
    commit = str(entry.get("commit", "?"))
    suite.tracker.set_tags(run_id, {"bench.weights": f"shipped {entry['file']} (trained at {commit})"})
    log(f"{key}: shipped weights {folder / entry['file']} (trained at {commit[:12]} in {fit_s:.0f} s; "
        "train=true trains instead)")
    return fit_s


def _train_or_reuse(suite, run_id: str, key: str, spec: MethodSpec, method: Trainable, splits: Splits,
                    seed: int, train_cfg: Mapping[str, Any], ckpt: Path) -> tuple[dict[str, float], float]:
    """Train ``method``, or load the model another suite trained from the same config, data, seed and commit;
    ``(the training's summary, its seconds)``."""
    tracker = suite.tracker
    shared = models.model_key(spec.base, train_cfg, splits.train, splits.val, seed, suite.device, suite.tags,
                              str(suite.cfg.get("share_models", "auto")))
    with (models.locked(suite.workdir, shared) if shared else contextlib.nullcontext()):
        stored = models.load_shared(suite.workdir, shared) if shared else None
        method.to(suite.device)
        if stored is not None:
            method.load_state_dict(stored["state"])
            method.to(suite.device)
            tracker.set_tags(run_id, {"bench.model_reused_from": str(stored.get("run_id", "")),
                                      "bench.model_key": shared})
            log(f"{key}: the model trained by run {stored.get('run_id', '?')} (same config, data, seed and commit)")
            return dict(stored.get("summary") or {}), float(stored.get("fit_s", float("nan")))
        ctx = FitContext(seed=seed, device=suite.device, progress=suite.progress, checkpoint_dir=str(ckpt),
                         cache_dir=str(suite.workdir / ".bench" / "cache"),
                         log=lambda m, step: tracker.log_metrics(
                             run_id, finite({f"train/{k}": v for k, v in m.items()}), step))
        t0 = time.perf_counter()
        summary = method.fit(splits.train, splits.val, ctx) or {}
        fit_s = time.perf_counter() - t0
        if shared:
            models.store_shared(suite.workdir, shared, {"state": method.state_dict(), "summary": dict(summary),
                                                        "fit_s": fit_s, "run_id": run_id, "suite_id": suite.suite_id})
            tracker.set_tags(run_id, {"bench.model_key": shared})
        return summary, fit_s
