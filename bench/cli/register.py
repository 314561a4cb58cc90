"""``bench register SOURCE TARGET --method M``: one pair registered, ``T_tgt_src`` printed; its
``--set`` and ``--init`` parsers.

The reported ``seconds`` are the registration's own: the method is first warmed up, untimed, on a subset of the
pair (:func:`warm_up_pair`: imports, compiled kernels loaded from their cache, Open3D's first call), and what
came before the timed call (reading the clouds, building the method, the warm-up) is ``startup_seconds``;
``wall_seconds`` is the whole command, from the process's start (the interpreter and every import included).

A classical method gets the pair as numpy arrays (:meth:`bench.api.Method.register_pair`): torch is imported only
where the method needs it (neither the Open3D peers nor our teachers on a scan pair do; our teachers on an
object-level pair do), and a learned model's batch is built with it. Nothing here imports hydra or mlflow.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import TYPE_CHECKING, Sequence

from .. import registry
from ..api import BenchError, Trainable
from ..config import method_config
from .clock import wall_seconds

if TYPE_CHECKING:
    from ..api import PairBatch


#: the warm-up subset's size (:func:`warm_up_batch`): a scan's is above the 5,000 points beyond which the classical
#: methods take their scan path (``downsample_above``), so its warm-up takes that path too; a small cloud's is tiny
WARM_SCAN, WARM_SMALL, SCAN_POINTS = 6000, 256, 5000


def cmd_register(args: argparse.Namespace) -> int:
    t_start = time.perf_counter()
    import numpy as np

    from ..io import read_cloud

    src = read_cloud(args.source)
    tgt = read_cloud(args.target)
    shipped = shipped_model(args) if getattr(args, "model", None) else None
    if shipped is not None and args.checkpoint:
        raise BenchError("--model and --checkpoint both name a model: pass one")
    if not args.method:
        if shipped is None:
            raise BenchError("bench register: --method is required (bench list), or --model METHOD@DATASET")
        args.method = shipped["bench_method"]
    cls = registry.resolve(args.method)
    T_init = read_init(args.init) if args.init else None
    settings = parse_settings(args.set or [])
    cfg = method_config(args.method, args.preset, settings)
    state = trained_on = None
    if args.checkpoint or shipped is not None:
        if not issubclass(cls, Trainable):
            raise BenchError(f"{'--model' if shipped else '--checkpoint'}: method {args.method!r} is not trainable")
        where = f"--model {args.model}" if shipped is not None else f"--checkpoint {args.checkpoint}"
        if shipped is None:
            from ..checkpoint import load_checkpoint

            state = load_checkpoint(args.checkpoint)
        else:
            state = shipped
        if "state" in state and "method_cfg" in state:  # model.pt of a `bench run` cell: self-describing
            if state.get("bench_method") != args.method:
                raise BenchError(f"{where} holds a {state.get('bench_method')!r} model, not {args.method!r}")
            trained_on = state.get("trained_on")
            check_settings(where, cls, dict(state["method_cfg"]), settings)
            cfg, state = {**dict(state["method_cfg"]), **settings}, state["state"]
    elif issubclass(cls, Trainable):
        raise BenchError(f"method {args.method!r} is learned: pass --checkpoint model.pt "
                         "(the artifact of its cell in a `bench run`) or --model METHOD@DATASET (a shipped one)")
    method = registry.build(args.method, cfg)
    if state is not None:
        method.load_state_dict(state)
    names = (os.path.basename(args.source), os.path.basename(args.target))
    if issubclass(cls, Trainable):  # as its training clouds were: object centroids or as many points, said here
        T, seconds, startup = _register_learned(args, method, trained_on, src, tgt, cfg, names, T_init, t_start)
    else:  # a pair of numpy arrays (Method.register_pair): no torch where the method needs none
        if T_init is not None:  # start from the guess: register the moved source, then compose
            src = src @ T_init[:3, :3].T + T_init[:3, 3]
        w_src, w_tgt = warm_up_pair(src, tgt)
        _say_registering(args.method, method, len(src), len(tgt), len(w_src), len(w_tgt), "points")
        try:
            method.register_pair(w_src, w_tgt, names[0])
        except Exception:  # noqa: BLE001 - the timed call says what is wrong
            pass
        t0 = time.perf_counter()
        startup = t0 - t_start
        T, ok = method.register_pair(src, tgt, names[0])
        seconds = time.perf_counter() - t0
        if not ok:
            raise BenchError(f"{args.method} could not register {args.source} to {args.target}")
        T = np.asarray(T, dtype=np.float64)
    if T_init is not None:
        T = T @ T_init
    if args.json:
        print(json.dumps({"T_tgt_src": T.tolist(), "seconds": seconds, "startup_seconds": startup,
                          "wall_seconds": wall_seconds(), "method": args.method}))
    else:
        print(f"T_tgt_src ({args.method}, {seconds:.3f} s; start-up {startup:.1f} s: reading, building, warm-up; "
              f"{wall_seconds():.1f} s in all):")
        print(np.array2string(T, precision=6, suppress_small=True))
    return 0


def _say_registering(method_name: str, method, n_src: int, n_tgt: int, w_src: int, w_tgt: int, what: str) -> None:
    print(f"bench: registering {n_src:,} onto {n_tgt:,} {what} with {method_name} "
          f"(prepares: {method.prepares}), after an untimed warm-up on {w_src:,} and "
          f"{w_tgt:,} of them...", file=sys.stderr, flush=True)


def _register_learned(args, method, trained_on, src, tgt, cfg, names, T_init, t_start):
    """A learned model's pair, as a batch of what it was trained on: ``(T_tgt_src, seconds, startup_seconds)``."""
    import torch

    batch = _as_trained(args, trained_on, src, tgt, bool(cfg.get("use_features", False)), names)
    if T_init is not None:  # start from the guess: register the moved source, then compose
        T = torch.as_tensor(T_init, dtype=batch.src.dtype)
        batch = batch.replace(src=batch.src @ T[:3, :3].T + T[:3, 3])
    warm = warm_up_batch(batch)
    _say_registering(args.method, method, batch.src.shape[1], batch.tgt.shape[1], warm.src.shape[1],
                     warm.tgt.shape[1], "nodes")
    try:
        method.register(warm)
    except Exception:  # noqa: BLE001 - the timed call says what is wrong
        pass
    t0 = time.perf_counter()
    startup = t0 - t_start
    reg = method.register(batch)
    seconds = time.perf_counter() - t0
    if not bool(reg.ok_mask[0]):
        raise BenchError(f"{args.method} could not register {args.source} to {args.target}")
    return reg.T_tgt_src[0].double().cpu().numpy(), seconds, startup


def shipped_model(args: argparse.Namespace) -> dict:
    """The payload of shipped model ``--model METHOD@DATASET`` (its checksum checked against the manifest)."""
    from ..runner import weights

    folder = weights.weights_dir({"weights_dir": getattr(args, "weights_dir", None)})
    models = weights.read_manifest(folder)
    entry = models.get(args.model)
    if entry is None:
        have = ", ".join(sorted(models)) or f"none: {folder / weights.MANIFEST} does not exist"
        raise BenchError(f"--model {args.model}: no such shipped model in {folder} (shipped: {have})")
    if args.method and entry.get("base") != args.method:
        raise BenchError(f"--model {args.model} is a {entry.get('base')!r} model, not --method {args.method!r}")
    if entry.get("preset") != args.preset:
        raise BenchError(f"--model {args.model} was trained at preset {entry.get('preset')!r}, not --preset "
                         f"{args.preset!r}: its weights are the {entry.get('preset')} sizes (leave --preset out)")
    return weights.load(folder, entry)


def check_settings(where: str, cls: type, trained: dict, settings: dict) -> None:
    """``--set`` on a trained model may change only how it is used (the method's ``inference_keys``); a key that
    changes the model itself is refused, naming what it was trained with."""
    allowed = set(getattr(cls, "inference_keys", ()) or ())
    bad = [k for k, v in settings.items() if k not in allowed and trained.get(k, "<unset>") != v]
    if bad:
        said = "; ".join(f"--set {k}={settings[k]!r} (trained with {trained.get(k, '<unset>')!r})" for k in bad)
        raise BenchError(f"{where}: {said}: the model was trained with another setting; only its inference keys "
                         f"({', '.join(sorted(allowed)) or 'none'}) can be set on a trained model")


def warm_up_size(n: int) -> int | None:
    """How many points of each cloud the warm-up takes when the larger cloud has ``n``: None (the pair itself)
    up to :data:`WARM_SMALL`, :data:`WARM_SCAN` for a scan (over :data:`SCAN_POINTS`), else :data:`WARM_SMALL`."""
    if n <= WARM_SMALL:
        return None
    return WARM_SCAN if n > SCAN_POINTS else WARM_SMALL


def warm_up_pair(src, tgt, seed: int = 0):
    """:func:`warm_up_batch`'s rule on a pair of numpy arrays: the pair itself where both clouds hold at most
    :data:`WARM_SMALL` points, else a seeded random subset of each (in the cloud's order) of :data:`WARM_SCAN`
    points where a cloud is a scan (over :data:`SCAN_POINTS`), else of :data:`WARM_SMALL`."""
    import numpy as np

    k = warm_up_size(max(len(src), len(tgt)))
    if k is None:
        return src, tgt
    rng = np.random.default_rng(seed)
    return tuple(x[np.sort(rng.permutation(len(x))[:k])] for x in (src, tgt))


def warm_up_batch(batch: PairBatch, seed: int = 0) -> PairBatch:
    """The pair a method is warmed up on before the timed call: ``batch`` itself where both clouds hold at most
    :data:`WARM_SMALL` points (a learned model's nodes), else a seeded random subset of each cloud (its masks and
    features with it) of :data:`WARM_SCAN` points where a cloud is a scan (over :data:`SCAN_POINTS`), else of
    :data:`WARM_SMALL`: the same code path as the pair's, at a fraction of its cost."""
    import torch

    from ..api import PairBatch

    k = warm_up_size(max(batch.src.shape[1], batch.tgt.shape[1]))
    if k is None:
        return batch
    g = torch.Generator().manual_seed(seed)
    fields = {}
    for side in ("src", "tgt"):
        x = getattr(batch, side)
        keep = torch.randperm(x.shape[1], generator=g)[:k].sort().values.to(x.device)
        for name in (side, f"{side}_mask", f"{side}_feat"):
            v = getattr(batch, name)
            fields[name] = None if v is None else v[:, keep]
    return PairBatch(**fields, ids=batch.ids)


def _as_trained(args: argparse.Namespace, trained_on, src, tgt, features: bool, names: tuple[str, str]) -> PairBatch:
    """The pair as a learned model's training clouds were (:mod:`bench.data.model_inputs`), said on stderr. A
    model.pt that records no training data (saved before it was recorded) gets clouds as given, and no scan."""
    import numpy as np
    import torch

    from ..api import PairBatch
    from ..data.model_inputs import SCAN_ABOVE, describe, prepare

    def say(msg: str) -> None:
        print(f"bench: {msg}", file=sys.stderr, flush=True)

    if not trained_on:
        big = max(len(src), len(tgt))
        if big > SCAN_ABOVE:
            raise BenchError(f"--checkpoint {args.checkpoint}: it records no training data (a model.pt saved before "
                             f"bench recorded it), and the clouds hold {len(src):,} and {len(tgt):,} points; a learned "
                             "model trained on tens of nodes is not given a scan: train it again with `bench run` (its "
                             f"model.pt then says what it was trained on), or pass clouds of at most {SCAN_ABOVE:,} "
                             "points (e.g. object centroids)")
        say(f"--checkpoint {args.checkpoint} records no training data: the clouds are given as they are "
            f"({len(src):,} and {len(tgt):,} points)")
        return PairBatch(src=torch.as_tensor(src, dtype=torch.float32)[None],
                         tgt=torch.as_tensor(tgt, dtype=torch.float32)[None], ids=names[:1])
    say(f"{args.method} was trained on {describe(trained_on)}; each cloud is given to it the same way:")
    ready = []
    for name, cloud in zip(names, (src, tgt)):
        p = prepare(trained_on, cloud, name, features)
        say(f"  {name}: {p.said}")
        ready.append(p)
    s, t = ready

    def stack(a) -> torch.Tensor:
        return torch.as_tensor(np.asarray(a))[None]

    return PairBatch(src=stack(s.points).float(), tgt=stack(t.points).float(), src_mask=stack(s.mask),
                     tgt_mask=stack(t.mask), src_feat=None if s.feat is None else stack(s.feat).float(),
                     tgt_feat=None if t.feat is None else stack(t.feat).float(), ids=names[:1])


def parse_settings(items: Sequence[str]) -> dict:
    """``--set key=value`` pairs, values read as YAML (``k_normals=10``, ``max_correspondence_distance=null``)."""
    import yaml

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise BenchError(f"--set {item!r}: expected key=value")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError as e:
            raise BenchError(f"--set {item!r}: the value is not YAML ({str(e).splitlines()[0]})") from None
    return out


def read_init(path: str):
    """``--init T.txt``: a 4x4 (or 3x4) rigid transform mapping the source into the target."""
    import numpy as np

    try:
        T = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except OSError:
        raise BenchError(f"--init {path}: no such file") from None
    except ValueError as e:
        raise BenchError(f"--init {path}: not a matrix of numbers ({e})") from None
    if T.shape == (3, 4):
        T = np.vstack([T, [0, 0, 0, 1]])
    if T.shape != (4, 4):
        raise BenchError(f"--init {path}: expected a 4x4 (or 3x4) transform, got shape {T.shape}")
    R = T[:3, :3]
    if not np.isfinite(T).all() or np.abs(R @ R.T - np.eye(3)).max() > 1e-3 or abs(np.linalg.det(R) - 1) > 1e-3 \
            or np.abs(T[3] - [0, 0, 0, 1]).max() > 1e-9:
        raise BenchError(f"--init {path}: not a rigid transform (its 3x3 block must be a rotation, last row 0 0 0 1)")
    U, _, Vt = np.linalg.svd(R)  # written-out rotations are orthonormal only to their printed digits
    T = T.copy()
    T[:3, :3] = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    return T
