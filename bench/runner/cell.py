"""One cell: a method on one dataset variant, in its own child run: fit (learned
methods) -> evaluate -> the teacher's output on the same pairs -> metrics -> MLflow."""
from __future__ import annotations

import inspect
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .. import metrics as M
from .. import registry
from ..api import BenchError, Registration, Trainable
from ..config import method_config
from ..data import PairSet, Splits
from ..tracking import finite
from . import weights
from .evaluate import cell_metrics, evaluate, pair_table
from .fit import fit_cell
from .log import cell_seed, killed_reason, log, seed_everything
from .plan import MethodSpec


@dataclass
class Suite:
    """What every cell of one suite shares: the store, the config, and the evaluations
    already made (a teacher's output is computed once per dataset and settings)."""

    tracker: Any
    suite_id: str
    cfg: Mapping[str, Any]
    tags: dict[str, str]
    thresholds: M.RRThresholds
    progress: bool
    own: dict[tuple[str, str], Registration] = field(default_factory=dict)
    teachers: dict[tuple[str, str, str], Registration] = field(default_factory=dict)

    @property
    def workdir(self) -> Path:
        return Path(self.cfg["workdir"])

    @property
    def eval_batch_size(self) -> int:
        return int(self.cfg["preset"]["eval_batch_size"])

    @property
    def device(self) -> str:
        return self.cfg.get("device", "cpu")

    def teacher_eval(self, name: str, vname: str, test: PairSet, settings: Mapping[str, Any] | None) -> Registration:
        """The teacher's output on the test pairs, run with the settings that made the
        model's hints (``settings``: the model's ``teacher_cfg``, restricted to the keys the
        teacher method takes). Reuses the teacher's own row when the settings agree."""
        mcfg = method_config(name, self.cfg["preset"]["name"], (self.cfg.get("method_overrides") or {}).get(name))
        params = inspect.signature(registry.resolve(name)).parameters
        merged = {**mcfg, **{k: v for k, v in (settings or {}).items() if k in params}}
        if merged == mcfg and (name, vname) in self.own:
            return self.own[(name, vname)]
        key = (name, vname, repr(sorted(merged.items())))
        if key not in self.teachers:
            self.teachers[key] = evaluate(registry.build(name, merged), test, self.eval_batch_size, self.device,
                                          self.progress, desc=f"{name} (teacher) on {vname}")
        return self.teachers[key]


def run_cell(suite: Suite, spec: MethodSpec, vname: str, splits: Splits,
             training: tuple[str, Splits] | None = None) -> tuple[bool, dict[str, Any]]:
    """One (method, dataset) cell in its own child run: a learned method trains on
    ``training`` (variant name and splits; default: ``vname``'s own) and is tested on
    ``splits.test``. Returns ``(True, metrics)``, or ``(False, {"error": message})`` if it
    crashed (the run is then FAILED; the suite goes on)."""
    train_name, train_splits = training if training is not None else (vname, splits)
    import pandas as pd

    key = f"{spec.name}|{vname}"
    tracker, cfg = suite.tracker, suite.cfg
    # a variant that uses another method's model (model_of) takes that method's seed: the shared model is the same
    seed = (int(cfg["seed"]) if cfg.get("cell_seeds") == "suite"
            else cell_seed(int(cfg["seed"]), f"{spec.model_of or spec.name}|{vname}"))
    seed_everything(seed)
    params = {"method": spec.name, "dataset": vname, "method_cfg": spec.cfg, "data_cfg": cfg_for_log(splits),
              "seed": int(cfg["seed"]), "cell_seed": seed, "preset": cfg["preset"]["name"]}
    learned = issubclass(spec.cls, Trainable)
    if learned and train_name != vname:
        params["train_dataset"] = train_name
    run_id = tracker.start_cell(suite.suite_id, key, f"{spec.name} on {vname}",
                                {**suite.tags, "bench.method": spec.name, "bench.method_base": spec.base,
                                 "bench.dataset": vname,
                                 "bench.method_kind": spec.cls.kind,
                                 "bench.train_dataset": train_name if learned else "",
                                 "bench.simulated": str(bool(splits.test.meta.get("simulated", False))).lower(),
                                 **plugin_tags(spec)},
                                params)
    try:
        why = getattr(spec.cls, "unavailable", lambda: "")()  # an optional extra that is not installed
        if why:
            raise BenchError(f"method {spec.name!r}: {why}")
        method = registry.build(spec.base, spec.cfg)
        method.name = spec.name
        tracker.set_tags(run_id, {"bench.prepares": method.prepares})
        _log_datasets(tracker, run_id, vname, splits, learned=False)
        if isinstance(method, Trainable):
            if train_name != vname or train_splits is not splits:
                _log_datasets(tracker, run_id, train_name, train_splits, learned=True, test=False)
            else:
                _log_datasets(tracker, run_id, vname, splits, learned=True, test=False)
            fitted = fit_cell(suite, run_id, key, spec, vname, method, train_splits, seed, train_name)
        ev = evaluate(method, splits.test, suite.eval_batch_size, suite.device, suite.progress,
                      desc=f"{spec.name} on {vname}")
        suite.own[(spec.name, vname)] = ev
        teacher_name = getattr(method, "teacher", None)
        teacher = (suite.teacher_eval(teacher_name, vname, splits.test, getattr(method, "teacher_cfg", None))
                   if teacher_name else None)
        cols = pair_table(splits.test, ev, teacher, splits.test.meta.get("direction", "tgt_to_src"))
        metrics, step_values, curve = cell_metrics(cols, ev, teacher, splits.test, method, suite.thresholds)
        tracker.log_metrics(run_id, finite(metrics))
        # a registered method's own model (a variant's config is not the method's: never shipped under its name)
        if (learned and spec.cls.kind == "learned" and spec.name == spec.base and cfg.get("ship_weights")
                and fitted["source"] != "shipped"):
            entry = weights.ship(weights.weights_dir(cfg), fitted["name"], fitted["identity"], fitted["payload"],
                                 method=spec.name, dataset=train_name, commit=fitted["commit"],
                                 train_seconds=fitted["fit_s"], metrics=weights.shipped_metrics(finite(metrics)),
                                 test=splits.test, data_seed=int(cfg["seed"]))
            tracker.set_tags(run_id, {"bench.weights_shipped": entry["file"]})
            log(f"{key}: shipped as {weights.weights_dir(cfg) / entry['file']}")
        tracker.log_table(run_id, pd.DataFrame(cols), "pairs.csv")
        if step_values is not None:
            tracker.log_text(run_id, "\n".join(f"{v:.9g}" for v in step_values), "step_mse.txt")
        if curve is not None:  # MSE^t per step against the teacher (issue 25's curve)
            tracker.log_table(run_id, pd.DataFrame(curve), "step_mse_curve.csv")
        traj = trajectory(splits.test, ev, teacher, spec.name, teacher_name, vname)
        if traj is not None:
            import json

            tracker.log_text(run_id, json.dumps(traj), "trajectory.json")
        tracker.log_text(run_id, _yaml({"method": spec.name, "method_cfg": spec.cfg, "dataset": vname,
                                        "data_meta": splits.test.meta, "suite_cfg": dict(cfg)}), "config.yaml")
        errors = ev.info.get("errors", [])
        if errors:
            tracker.log_text(run_id, "\n".join(errors), "pair_errors.txt")
        tracker.set_tags(run_id, {"bench.teacher": teacher_name or "", "bench.rr_protocol": suite.thresholds.name,
                                  "bench.failed_pairs": str(int((~ev.ok_mask).sum())),
                                  "bench.fail_rte_m": f"{M.FAIL_RTE_M:g}"})  # the bound of the *_bounded means
        tracker.end(run_id, "FINISHED")
        return True, finite(metrics)
    except KeyboardInterrupt as e:
        log(f"{key} KILLED: {killed_reason(e)}")
        tracker.set_tags(run_id, {"bench.error": killed_reason(e)})
        tracker.end(run_id, "KILLED")
        raise
    except Exception as e:  # noqa: BLE001 - a crashing method never stops the suite
        msg = f"{type(e).__name__}: {e}"
        log(f"{key} FAILED: {msg}")
        tracker.set_tags(run_id, {"bench.error": msg[:4000]})
        tracker.log_text(run_id, traceback.format_exc(), "error.txt")
        tracker.end(run_id, "FAILED")
        return False, {"error": msg}


def plugin_tags(spec: MethodSpec) -> dict[str, str]:
    """``bench.plugin.*``: the distribution, version, module and file of a method another package provides
    (empty for bench's own)."""
    found = registry.origin(spec.base)
    if not found:
        return {}
    try:
        found["file"] = inspect.getfile(spec.cls)
    except TypeError:  # a class without a source file
        pass
    return {f"bench.plugin.{k}": v for k, v in found.items()}


def _log_datasets(tracker, run_id: str, vname: str, splits: Splits, learned: bool, test: bool = True) -> None:
    """The cell's data as MLflow dataset inputs (test; train and val for a learned method),
    digest = the dataset's config hash."""
    for split, ps in splits.items():
        if (split != "test" and not learned) or (split == "test" and not test):
            continue
        meta = ps.meta
        digest = str(meta.get("hash") or meta.get("config_hash") or "")
        if not digest:
            from ..cache import config_hash

            digest = config_hash({k: v for k, v in meta.items() if k != "cache_path"})
        try:
            tracker.log_dataset(run_id, f"{vname}:{split}", digest, f"bench:{meta.get('dataset', vname.split('@')[0])}", split,
                                {"pairs": len(ps), "nodes": [ps.num_src, ps.num_tgt],
                                 "simulated": bool(meta.get("simulated", False))})
        except Exception as e:  # noqa: BLE001 - the Datasets panel is a convenience
            log(f"warning: could not log {vname}/{split} as an MLflow dataset ({type(e).__name__}: {e})")


def trajectory(test: PairSet, ev: Registration, teacher: Registration | None, method: str,
               teacher_name: str | None, vname: str, index: int = 0) -> dict[str, Any] | None:
    """One test pair's step-by-step outputs (``trajectory.json``, the report's qualitative figure):
    the pair's real points, its ground truth, the method's per-step moved source and the
    teacher's on the same pair. None where the method records no steps."""
    if ev.trace is None or len(test) <= index:
        return None

    def run(reg: Registration) -> dict[str, Any] | None:
        if reg.trace is None:
            return None
        n = int(reg.trace_lengths()[index])
        return {"trace": reg.trace[index, :n][:, src_keep].tolist(), "T": reg.T_tgt_src[index].tolist(), "steps": n}

    src_keep = test.src_mask[index].bool()
    return {"pair": test.ids[index] if test.ids else str(index), "index": index, "dataset": vname, "method": method,
            "teacher": teacher_name or None, "direction": test.meta.get("direction", "tgt_to_src"),
            "src": test.src[index][src_keep].tolist(), "tgt": test.tgt[index][test.tgt_mask[index].bool()].tolist(),
            "T_gt": test.T_gt[index].tolist(), "model": run(ev),
            "teacher_run": run(teacher) if teacher is not None else None}


def cfg_for_log(splits: Splits) -> dict[str, Any]:
    meta = dict(splits.test.meta)
    meta.pop("cache_path", None)
    return {"meta": meta, "sizes": {k: len(v) for k, v in splits.items()},
            "nodes": [splits.test.num_src, splits.test.num_tgt]}


def _yaml(obj: Any) -> str:
    import yaml

    return yaml.safe_dump(_plain(obj), sort_keys=False)


def _plain(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (str, int, float, bool)) or obj is None:
        return obj
    return str(obj)
