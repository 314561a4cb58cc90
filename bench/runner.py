"""The one runner: datasets x methods -> fit (learned) -> evaluate -> metrics -> MLflow.

``run(cfg)`` is a plain function of a config mapping (the composed hydra config);
``bench run`` is a thin door in front of it. Everything that can be a user's
mistake (unknown method or dataset, bad config key, missing data) is checked
before anything is written to the tracking store.
"""
from __future__ import annotations

import hashlib
import inspect
import json
import random
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

from . import metrics as M
from . import registry
from .api import BenchError, FitContext, Method, Registration, Trainable
from .config import data_config, method_config
from .data import PairSet, Splits
from .data import registry as data_registry


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)


def cell_seed(seed: int, key: str) -> int:
    """A per-cell seed independent of the order cells run in (so resumes match)."""
    h = int(hashlib.sha256(key.encode()).hexdigest()[:8], 16)
    return (int(seed) * 1_000_003 + h) % (2**31 - 1)


def _log(msg: str) -> None:
    print(f"bench: {msg}", file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- evaluation


@dataclass
class Evaluation:
    """A method's outputs on a whole test split, concatenated over batches."""

    T: torch.Tensor
    ok: torch.Tensor
    seconds: np.ndarray
    steps: torch.Tensor | None = None
    src_final: torch.Tensor | None = None
    adj: torch.Tensor | None = None
    trace: torch.Tensor | None = None
    trace_steps: torch.Tensor | None = None
    errors: list[str] = field(default_factory=list)

    def trace_lengths(self) -> torch.Tensor:
        """Valid steps of ``trace`` per pair: ``trace_steps``, else ``steps``, else all."""
        for t in (self.trace_steps, self.steps):
            if t is not None:
                return t
        return torch.full((self.T.shape[0],), self.trace.shape[1] if self.trace is not None else 0)


def _register_safely(method: Method, batch) -> tuple[Registration, list[str]]:
    """Register a batch; if the method raises, retry pair by pair and mark the pairs
    that still raise as not registered (identity, ok=False)."""
    try:
        return method.register(batch), []
    except BenchError:
        raise
    except Exception:
        pass
    regs, errors = [], []
    from . import geometry as G

    for b in range(batch.batch_size):
        one = batch.select([b])
        try:
            regs.append(method.register(one))
        except Exception as e:  # noqa: BLE001 - recorded per pair
            errors.append(f"{one.ids[0] if one.ids else b}: {type(e).__name__}: {e}")
            regs.append(Registration(T_tgt_src=G.identity(1, batch.src.dtype, batch.device),
                                     ok=torch.zeros(1, dtype=torch.bool, device=batch.device)))
    return _concat(regs), errors


def _pad_cat(parts: list[torch.Tensor | None], dim: int = 1) -> torch.Tensor | None:
    if any(p is None for p in parts):
        return None
    width = max(p.shape[dim] for p in parts)
    out = []
    for p in parts:
        if p.shape[dim] < width:
            shape = list(p.shape)
            shape[dim] = width - p.shape[dim]
            p = torch.cat([p, p.new_zeros(shape)], dim)
        out.append(p)
    return torch.cat(out, 0)


def _concat(regs: list[Registration]) -> Registration:
    cat = lambda name: (None if any(getattr(r, name) is None for r in regs)  # noqa: E731
                        else torch.cat([getattr(r, name) for r in regs]))
    return Registration(
        T_tgt_src=torch.cat([r.T_tgt_src for r in regs]),
        ok=torch.cat([r.ok_mask for r in regs]),
        src_final=cat("src_final"), adj=cat("adj"), steps=cat("steps"), trace_steps=cat("trace_steps"),
        trace=_pad_cat([r.trace for r in regs]),
        seconds=sum(r.seconds or 0.0 for r in regs),
    )


def evaluate(method: Method, test: PairSet, batch_size: int, device: str = "cpu", progress: bool = True,
             desc: str = "evaluate") -> Evaluation:
    """Register every test pair in batches. Per-pair seconds are the batch's wall
    clock divided by its size; one warm-up pair is registered first and not timed."""
    from tqdm.auto import tqdm

    method.to(device)
    if len(test):
        try:
            method.register(test.batch(slice(0, 1)).to(device))  # warm-up, excluded
        except Exception:  # noqa: BLE001 - the timed pass records the failure
            pass
    regs, seconds, errors = [], [], []
    n_batches = (len(test) + batch_size - 1) // batch_size
    for batch in tqdm(test.batches(batch_size), total=n_batches, desc=desc, disable=not progress, leave=False):
        batch = batch.to(device)
        t0 = time.perf_counter()
        reg, errs = _register_safely(method, batch)
        dt = time.perf_counter() - t0
        errors += errs
        regs.append(Registration(
            T_tgt_src=reg.T_tgt_src.detach().cpu(), ok=reg.ok_mask.detach().cpu(),
            src_final=None if reg.src_final is None else reg.src_final.detach().cpu(),
            adj=None if reg.adj is None else reg.adj.detach().cpu(),
            steps=None if reg.steps is None else reg.steps.detach().cpu(),
            trace=None if reg.trace is None else reg.trace.detach().cpu(),
            trace_steps=None if reg.trace_steps is None else reg.trace_steps.detach().cpu(),
        ))
        seconds += [dt / batch.batch_size] * batch.batch_size
    r = _concat(regs)
    ok = r.ok_mask & torch.isfinite(r.T_tgt_src).flatten(1).all(-1)
    return Evaluation(T=r.T_tgt_src, ok=ok, seconds=np.asarray(seconds), steps=r.steps,
                      src_final=r.src_final, adj=r.adj, trace=r.trace, trace_steps=r.trace_steps, errors=errors)


def pair_table(test: PairSet, ev: Evaluation, teacher: Evaluation | None, direction: str) -> dict[str, np.ndarray]:
    """Per-pair columns: id, ok, seconds, steps, gt/<metric>, teacher/<metric>."""
    cols: dict[str, np.ndarray] = {
        "id": np.asarray(test.ids if test.ids else [str(i) for i in range(len(test))]),
        "ok": ev.ok.numpy().astype(bool),
        "seconds": ev.seconds,
    }
    if ev.steps is not None:
        cols["steps"] = ev.steps.double().numpy()
    T = torch.where(torch.isfinite(ev.T), ev.T, torch.eye(4).expand_as(ev.T))
    gt = M.per_pair(test.src, test.tgt, test.src_mask, test.tgt_mask, T, test.T_gt,
                    src_final=ev.src_final, adj=ev.adj, adj_ref=test.adj_gt, direction=direction)
    for k, v in gt.items():
        cols[f"gt/{k}"] = v.numpy()
    if teacher is not None:
        ref_adj = teacher.adj
        tt = M.per_pair(test.src, test.tgt, test.src_mask, test.tgt_mask, T, teacher.T,
                        src_final=ev.src_final, adj=ev.adj, src_ref=teacher.src_final, adj_ref=ref_adj,
                        direction=direction)
        for k, v in tt.items():
            cols[f"teacher/{k}"] = v.numpy()
    return cols


def cell_metrics(cols: Mapping[str, np.ndarray], ev: Evaluation, teacher: Evaluation | None, test: PairSet,
                 method: Method, thresholds: M.RRThresholds) -> tuple[dict[str, float], np.ndarray | None]:
    out = M.summarize(cols, "gt/", thresholds)
    if teacher is not None:
        out.update(M.summarize(cols, "teacher/", thresholds))
    out["time/s_per_pair"] = float(np.mean(ev.seconds)) if len(ev.seconds) else float("nan")
    if ev.steps is not None:
        out["steps/mean"] = float(ev.steps.double().mean())
    out["model/params"] = float(method.num_parameters())
    step_values = None
    if teacher is not None and ev.trace is not None and teacher.trace is not None:
        per = M.step_mse(ev.trace, ev.trace_lengths(), teacher.trace, teacher.trace_lengths(), test.src_mask)
        step_values = np.concatenate(per) if per else np.zeros(0)
        for k, v in M.box_stats(step_values).items():
            out[f"step/mse_{k}"] = v
    return out, step_values


# ----------------------------------------------------------------------------- the suite


@dataclass
class Plan:
    """Everything checked and built before the store is touched."""

    methods: list[tuple[str, type[Method], dict[str, Any]]]
    variants: dict[str, Splits]
    data_cfgs: dict[str, dict[str, Any]]


def _as_dict(cfg: Any) -> dict[str, Any]:
    try:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    except ImportError:  # pragma: no cover
        pass
    return dict(cfg)


def _check_kwargs(name: str, cls: type, kwargs: Mapping[str, Any]) -> None:
    try:
        inspect.signature(cls).bind(**kwargs)
    except TypeError as e:
        raise BenchError(f"method {name!r}: bad config in method/{name}.yaml or overrides: {e}") from None


def plan(cfg: Mapping[str, Any]) -> Plan:
    preset = cfg["preset"]["name"]
    method_over = cfg.get("method_overrides") or {}
    data_over = cfg.get("data_overrides") or {}
    methods = []
    names = list(cfg["methods"])
    if not names:
        raise BenchError("methods=[] is empty: name at least one method (bench list)")
    for name in names:
        cls = registry.resolve(name)
        mcfg = method_config(name, preset, method_over.get(name))
        _check_kwargs(name, cls, mcfg)
        methods.append((name, cls, mcfg))
    teachers = {getattr(cls, "teacher", None) for _, cls, _ in methods} - {None}
    for t in teachers:
        registry.resolve(t)
    cache_dir = Path(cfg["workdir"]) / ".bench" / "cache"
    variants: dict[str, Splits] = {}
    data_cfgs: dict[str, dict[str, Any]] = {}
    if not list(cfg["datasets"]):
        raise BenchError("datasets=[] is empty: name at least one dataset")
    for dname in cfg["datasets"]:
        build = data_registry.resolve(dname)
        dcfg = data_config(dname, preset, data_over.get(dname))
        if cfg.get("kitti_root") and dname.startswith("kitti"):
            dcfg["root"] = cfg["kitti_root"]
        built = build(dcfg, int(cfg["seed"]), cache_dir, progress=bool(cfg.get("progress", True)))
        for vname, splits in built.items():
            variants[vname] = splits
            data_cfgs[vname] = dcfg
    return Plan(methods, variants, data_cfgs)


#: config keys a resume takes from the command line; every other key comes from the suite
RESUME_LOCAL_KEYS = ("resume", "progress", "device", "workdir", "tracking_uri")
#: metrics of a cell run that are not part of its result row (training curves, fit figures)
_NOT_RESULT = ("train/", "fit/", "val/", "time/fit_s")


def _resumed_cfg(cfg: dict[str, Any], stored: dict[str, Any] | None, suite_id: str) -> dict[str, Any]:
    """The killed suite's own config, with the local keys of this command line."""
    if stored is None:
        _log(f"resume: suite {suite_id} has no suite_config.json; using this command line's config")
        return cfg
    out = {**stored, **{k: cfg[k] for k in RESUME_LOCAL_KEYS if k in cfg}}
    differ = sorted(k for k in cfg if k not in RESUME_LOCAL_KEYS and k in stored and cfg[k] != stored[k])
    if differ:
        _log(f"resume: keeping suite {suite_id}'s own {', '.join(differ)} (a resume finishes the same suite)")
    return out


def _install_sigterm() -> Any:
    """SIGTERM (cluster pre-emption, `kill`) ends the suite like Ctrl-C: the running
    cell and the suite are marked KILLED, so a resume redoes only that cell."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):  # noqa: ARG001
        raise KeyboardInterrupt(f"signal {signum}")

    try:
        return signal.signal(signal.SIGTERM, handler)
    except (ValueError, OSError):  # pragma: no cover
        return None


def run(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """Run a suite. Returns ``{"suite_run_id": ..., "results": {method: {dataset: {metric: v}}}}``.

    ``resume=<suite_run_id>`` or ``resume=last`` finishes a killed suite with its own
    config: finished cells are kept (not recomputed, not logged again), the cell that
    was running is redone (training continues from its last checkpoint, which lives
    under the suite's id), and the results equal an uninterrupted run's."""
    import signal

    from .tracking import Tracker, provenance, resolve_uri

    cfg = _as_dict(cfg)
    workdir = Path(cfg["workdir"])
    uri = resolve_uri(cfg.get("tracking_uri"), workdir)
    tracker = None
    suite_id = None
    if cfg.get("resume"):
        tracker = Tracker(uri, cfg.get("experiment_name", "bench"), workdir)
        suite_id = tracker.last_suite() if cfg["resume"] == "last" else str(cfg["resume"])
        tracker.get_suite(suite_id)
        text = tracker.load_text(suite_id, "suite_config.json")
        cfg = _resumed_cfg(cfg, json.loads(text) if text else None, suite_id)
    seed = int(cfg["seed"])
    seed_everything(seed)
    progress = bool(cfg.get("progress", True))
    the_plan = plan(cfg)
    thresholds = M.RRThresholds(*M.RR_PROTOCOLS[cfg.get("rr_protocol", "paper")], name=cfg.get("rr_protocol", "paper")) \
        if cfg.get("rr_protocol", "paper") in M.RR_PROTOCOLS else None
    if thresholds is None:
        raise BenchError(f"rr_protocol={cfg.get('rr_protocol')!r}: use one of {sorted(M.RR_PROTOCOLS)}")

    if tracker is None:
        tracker = Tracker(uri, cfg.get("experiment_name", "bench"), workdir)
    tags = provenance(seed)
    done: dict[str, dict[str, float]] = {}
    redo: dict[str, list[str]] = {}
    if suite_id is not None:
        for key, runs in tracker.cells(suite_id).items():
            finished = [c for c in runs if c.status == "FINISHED"]
            if finished:
                done[key] = {k: v for k, v in finished[0].metrics.items() if not k.startswith(_NOT_RESULT)}
            else:  # killed (running when the suite died), or failed: redone, the old run superseded
                redo[key] = [c.run_id for c in runs]
        tracker.reopen_suite(suite_id)
        _log(f"resuming suite {suite_id}: {len(done)} finished cell(s) kept, {len(redo)} to redo")
    else:
        suite_id = tracker.start_suite(f"suite-seed{seed}", tags, cfg)
        tracker.log_text(suite_id, json.dumps(cfg, sort_keys=True, default=str), "suite_config.json")
    _log(f"tracking store: {tracker.uri} (suite {suite_id})")

    results: dict[str, dict[str, dict[str, float]]] = {}
    teacher_cache: dict[tuple[str, str], Evaluation] = {}
    own_evals: dict[tuple[str, str], Evaluation] = {}
    failed = 0
    status = "FINISHED"
    old_sigterm = _install_sigterm()
    try:
        for name, cls, mcfg in the_plan.methods:
            for vname, splits in the_plan.variants.items():
                key = f"{name}|{vname}"
                if key in done:
                    results.setdefault(name, {})[vname] = done[key]
                    continue
                for old in redo.get(key, []):
                    tracker.set_tags(old, {"bench.superseded": "true"})
                    if tracker.status(old) == "RUNNING":
                        tracker.end(old, "KILLED")
                ok = _run_cell(tracker, suite_id, key, name, cls, mcfg, vname, splits, cfg, tags, thresholds,
                               teacher_cache, own_evals, results, progress)
                failed += 0 if ok else 1
    except KeyboardInterrupt:
        status = "KILLED"
        raise
    except BaseException:
        status = "FAILED"
        raise
    finally:
        if old_sigterm is not None:
            signal.signal(signal.SIGTERM, old_sigterm)
        tracker.set_tags(suite_id, {"bench.failed_cells": str(failed)})
        tracker.end(suite_id, status)
        if tracker.notice():
            _log(tracker.notice())
    hint = "bench report" if workdir.resolve() == Path.cwd().resolve() else f"bench report --workdir {workdir}"
    _log(f"suite {suite_id} finished ({failed} failed cell(s)); store: {tracker.uri}; "
         f"`{hint}` renders its tables into {workdir / 'reports'}")
    return {"suite_run_id": suite_id, "results": results}


def _teacher_eval(name: str, vname: str, test: PairSet, cfg: Mapping[str, Any], cache: dict,
                  own: dict, progress: bool, settings: Mapping[str, Any] | None = None) -> Evaluation:
    """The teacher's output on the test pairs, run with the settings that made the
    model's hints (``settings``: the model's ``teacher_cfg``, restricted to the keys the
    teacher method takes). Reuses the teacher's own row when the settings agree."""
    mcfg = method_config(name, cfg["preset"]["name"], (cfg.get("method_overrides") or {}).get(name))
    params = inspect.signature(registry.resolve(name)).parameters
    merged = {**mcfg, **{k: v for k, v in (settings or {}).items() if k in params}}
    if merged == mcfg and (name, vname) in own:
        return own[(name, vname)]
    key = (name, vname, repr(sorted(merged.items())))
    if key not in cache:
        teacher = registry.create(name, **merged)
        cache[key] = evaluate(teacher, test, int(cfg["preset"]["eval_batch_size"]), cfg.get("device", "cpu"),
                              progress, desc=f"{name} (teacher) on {vname}")
    return cache[key]


def _run_cell(tracker, suite_id: str, key: str, name: str, cls: type[Method], mcfg: dict, vname: str,
              splits: Splits, cfg: Mapping[str, Any], tags: dict, thresholds: M.RRThresholds,
              teacher_cache: dict, own_evals: dict, results: dict, progress: bool) -> bool:
    """One (method, dataset) cell in its own child run. Returns False if it crashed."""
    from .tracking import finite

    import pandas as pd

    seed = cell_seed(int(cfg["seed"]), key)
    seed_everything(seed)
    params = {"method": name, "dataset": vname, "method_cfg": mcfg, "data_cfg": cfg_for_log(splits),
              "seed": int(cfg["seed"]), "cell_seed": seed, "preset": cfg["preset"]["name"]}
    run_id = tracker.start_cell(suite_id, key, f"{name} on {vname}",
                                {**tags, "bench.method": name, "bench.dataset": vname, "bench.method_kind": cls.kind,
                                 "bench.simulated": str(bool(splits.test.meta.get("simulated", False))).lower()},
                                params)
    try:
        method = registry.build(name, mcfg)
        tracker.set_tags(run_id, {"bench.prepares": method.prepares})
        device = cfg.get("device", "cpu")
        if isinstance(method, Trainable):
            ckpt = Path(cfg["workdir"]) / ".bench" / "checkpoints" / suite_id / name / vname.replace("@", "_at_")
            log = lambda m, step: tracker.log_metrics(run_id, finite({f"train/{k}": v for k, v in m.items()}), step)  # noqa: E731
            ctx = FitContext(seed=seed, device=device, progress=progress, log=log, checkpoint_dir=str(ckpt),
                             cache_dir=str(Path(cfg["workdir"]) / ".bench" / "cache"))
            method.to(device)
            t0 = time.perf_counter()
            summary = method.fit(splits.train, splits.val, ctx) or {}
            tracker.log_metrics(run_id, finite({**{f"fit/{k}": v for k, v in summary.items()},
                                                "time/fit_s": time.perf_counter() - t0}))
            # the trained method, loadable with `bench register --checkpoint model.pt`
            from .checkpoint import save_checkpoint

            model_path = save_checkpoint(ckpt / "model.pt", {"bench_method": name, "method_cfg": mcfg,
                                                             "state": method.state_dict()}, key=f"{name}|{vname}")
            tracker.log_file(run_id, model_path)
        ev = evaluate(method, splits.test, int(cfg["preset"]["eval_batch_size"]), device, progress,
                      desc=f"{name} on {vname}")
        own_evals[(name, vname)] = ev
        teacher_name = getattr(method, "teacher", None)
        teacher = (_teacher_eval(teacher_name, vname, splits.test, cfg, teacher_cache, own_evals, progress,
                                 getattr(method, "teacher_cfg", None))
                   if teacher_name else None)
        direction = splits.test.meta.get("direction", "tgt_to_src")
        cols = pair_table(splits.test, ev, teacher, direction)
        metrics, step_values = cell_metrics(cols, ev, teacher, splits.test, method, thresholds)
        tracker.log_metrics(run_id, finite(metrics))
        tracker.log_table(run_id, pd.DataFrame(cols), "pairs.csv")
        if step_values is not None:
            tracker.log_text(run_id, "\n".join(f"{v:.9g}" for v in step_values), "step_mse.txt")
        tracker.log_text(run_id, _yaml({"method": name, "method_cfg": mcfg, "dataset": vname,
                                        "data_meta": splits.test.meta, "suite_cfg": dict(cfg)}), "config.yaml")
        if ev.errors:
            tracker.log_text(run_id, "\n".join(ev.errors), "pair_errors.txt")
        tracker.set_tags(run_id, {"bench.teacher": teacher_name or "", "bench.rr_protocol": thresholds.name,
                                  "bench.failed_pairs": str(int((~ev.ok).sum()))})
        tracker.end(run_id, "FINISHED")
        results.setdefault(name, {})[vname] = finite(metrics)
        return True
    except KeyboardInterrupt:
        tracker.end(run_id, "KILLED")
        raise
    except Exception as e:  # noqa: BLE001 - a crashing method never stops the suite
        msg = f"{type(e).__name__}: {e}"
        _log(f"{key} FAILED: {msg}")
        tracker.set_tags(run_id, {"bench.error": msg[:4000]})
        tracker.log_text(run_id, traceback.format_exc(), "error.txt")
        tracker.end(run_id, "FAILED")
        results.setdefault(name, {})[vname] = {"error": msg}  # type: ignore[dict-item]
        return False


def cfg_for_log(splits: Splits) -> dict[str, Any]:
    meta = dict(splits.test.meta)
    meta.pop("cache_path", None)
    return {"meta": meta, "sizes": {k: len(v) for k, v in splits.items()}, "nodes": [splits.test.num_src, splits.test.num_tgt]}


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
