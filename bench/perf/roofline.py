"""The roofline of one NAR-*ICP step: its FLOPs, the CPU's matmul throughput at the step's own shapes,
and the fraction of that throughput the step reaches (``python -m bench.perf.processor`` reports it).

*What is counted.* Every matrix product one step runs (``aten.mm``, ``addmm``, ``bmm``, ``baddbmm`` and
their in-place forms, recorded below autograd by a dispatch mode while the step runs): ``2 m k n`` FLOPs
each, counted from the operands' shapes. In the forward pass these are the encoders' and decoders'
linear layers, the processor's message layers (``m_*``, the message MLP on the ``(B, L, L, H)`` messages),
its triplet layers (``t*``, ``te*``, ``o3``) and output layers (``o1``, ``o2``), the distances' and the
Procrustes fit's products; in backward, the products of their input and weight gradients. Elementwise
work (additions, ReLU, the max aggregations, LayerNorm, softmax) is not counted: it is the overhead
the fraction measures. The forward FLOPs are split by the parameter each product reads
(:data:`PARTS`); a product that reads none (the distances, the fit) is ``other``.

*The throughput.* Each recorded product is timed alone, ``torch.mm``/``addmm``/``bmm`` on random tensors
of its shapes and strides, at the same thread count, into a preallocated output (in-place products into
their operand): their summed time ``matmul_s`` is the time the step would take if it were its matmul
kernels alone, and ``fraction = matmul_s / step_s`` (= the step's achieved GFLOP/s over the matmul
GFLOP/s at its shapes). ``matmul_alloc_s`` times the same calls with a fresh output each, as a plain call
allocates one: a large fresh output costs page faults (tens of ms for a ``(B, L, L, H)`` tensor at the
paper sizes), so ``fraction_alloc = matmul_alloc_s / step_s`` is the fraction of what the step's own
calls could reach as written.

*A step* (:func:`setup`): :meth:`NARModel._step` of the method's model at its preset sizes, on a batch of
synthetic pairs, from the initial hint state; ``train`` = forward, a sum-of-squares loss over every
decoded value, logit and the new hidden state, backward (the optimiser's update not included);
``infer`` = the forward under ``torch.no_grad``, decoding hard as the rollout does.
"""
from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial

import torch
from torch.utils._python_dispatch import TorchDispatchMode

aten = torch.ops.aten
#: the recorded products: op packet -> its name
_OPS = {aten.mm: "mm", aten.addmm: "addmm", aten.addmm_: "addmm_", aten.bmm: "bmm", aten.baddbmm: "baddbmm",
        aten.baddbmm_: "baddbmm_"}
#: the parts of a step by parameter name: (prefix, part); first match wins, no parameter: "other"
PARTS = (("encoders.", "encoders"),
         *((f"processor.{n}", "processor.messages") for n in ("m_recv", "m_send", "m_e", "m_g", "msg_mlp")),
         *((f"processor.{n}", "processor.triplets") for n in ("t1", "t2", "t3", "te1", "te2", "te3", "tg", "o3")),
         ("processor.", "processor.output"), ("decoders.", "decoders"))


@dataclass(frozen=True)
class Matmul:
    """One recorded product: ``op``, ``(shape, stride)`` of each tensor operand in order, the pass
    (``forward`` or ``backward``) and, in the forward pass, the part of the step it belongs to."""

    op: str
    args: tuple[tuple[tuple[int, ...], tuple[int, ...]], ...]
    phase: str
    part: str

    @property
    def flops(self) -> int:
        (a, _), (b, _) = self.args[-2:]  # the two factors: (..., m, k) @ (..., k, n)
        batch = a[0] if len(a) == 3 else 1
        return 2 * batch * a[-2] * a[-1] * b[-1]


class _Recorder(TorchDispatchMode):
    def __init__(self, owners: list[tuple[int, int, str]]):
        super().__init__()
        self.owners, self.calls, self.phase = owners, [], "forward"

    def _part(self, tensors) -> str:
        for t in tensors:
            p = t.data_ptr()
            for lo, hi, part in self.owners:
                if lo <= p < hi:
                    return part
        return "other"

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        name = _OPS.get(func.overloadpacket)
        if name is not None:
            ts = [a for a in args if isinstance(a, torch.Tensor)]
            self.calls.append(Matmul(name, tuple((tuple(t.shape), tuple(t.stride())) for t in ts), self.phase,
                                     self._part(ts) if self.phase == "forward" else ""))
        return func(*args, **(kwargs or {}))


def part_of(name: str) -> str:
    return next((part for prefix, part in PARTS if name.startswith(prefix)), "other")


def record(model: torch.nn.Module, forward: Callable[[], torch.Tensor | None], train: bool) -> list[Matmul]:
    """The products of one ``forward()`` (and, with ``train``, of the backward of the loss it returns)."""
    owners = [(p.data_ptr(), p.data_ptr() + p.numel() * p.element_size(), part_of(n))
              for n, p in model.named_parameters()]
    rec = _Recorder(owners)
    with rec:
        loss = forward()
        if train:
            rec.phase = "backward"
            loss.backward()
    return rec.calls


def _operand(shape: tuple[int, ...], stride: tuple[int, ...]) -> torch.Tensor:
    size = 1 + sum((s - 1) * st for s, st in zip(shape, stride)) if all(shape) else 0
    return torch.randn(size).as_strided(shape, stride)


def clock() -> Callable[[], float]:
    """The clock every time here is read on: with one thread, the thread's CPU time (user + system: a
    page fault counts, the time the thread waits for a core on a loaded machine does not); with more,
    the wall clock."""
    return time.thread_time if torch.get_num_threads() == 1 else time.perf_counter


def best_time(fn: Callable[[], object], reps: int, min_s: float) -> float:
    """Seconds of one ``fn()``: the best of ``reps`` timings, each of enough calls to last ``min_s``
    (after one warm-up call), on :func:`clock`."""
    now = clock()
    t0 = now()
    fn()
    inner = max(1, int(min_s / max(now() - t0, 1e-7)))
    best = float("inf")
    for _ in range(reps):
        t0 = now()
        for _ in range(inner):
            fn()
        best = min(best, (now() - t0) / inner)
    return best


def time_matmuls(calls: list[Matmul], reps: int, out: bool = False, min_s: float = 0.002,
                 cache: dict | None = None) -> float:
    """Seconds of the recorded products run alone (each distinct one timed, times its count): plain calls
    with a fresh output each (in-place ones into their operand), or with ``out`` into preallocated outputs.
    ``cache`` keeps each distinct product's time across calls (the same product, the same time)."""
    cache = {} if cache is None else cache
    total = 0.0
    for (op, args), count in Counter((c.op, c.args) for c in calls).items():
        if (op, args, out) in cache:
            total += count * cache[(op, args, out)]
            continue
        ts = [_operand(*a) for a in args]
        if op.endswith("_"):  # into its first operand
            call = partial(getattr(ts[0], op), *ts[1:])
        elif out:
            call = partial(getattr(torch, op), *ts, out=getattr(torch, op)(*ts))
        else:
            call = partial(getattr(torch, op), *ts)
        cache[(op, args, out)] = best_time(call, reps, min_s)
        total += count * cache[(op, args, out)]
    return total


# ------------------------------------------------------------------------------------------- one step
def setup(method: str, preset: str, points: int, batch: int, seed: int = 0):
    """The method's model at its preset (fresh weights, ``seed``), its context and initial state on ``batch``
    synthetic pairs of ``points`` points a cloud: ``(model, ctx, state, hidden)``; the context's static node
    embeddings detached (computed once per sequence, not part of a step)."""
    from bench.config import method_config
    from bench.data.synthetic import DEFAULTS, make_split
    from bench.factory import create
    from bench.methods.naricp.graph import initial_state

    m = create(method, **method_config(method, preset))
    torch.manual_seed(seed)
    model = m.make_model(m.model_args(None))
    pairs = make_split(dict(DEFAULTS, num_points=points), batch, seed, "roofline").batch(slice(0, batch))
    ctx = model._context(pairs)
    ctx = replace(ctx, static=ctx.static.detach())
    return model, ctx, initial_state(pairs, ctx.scale, model.cfg.direction), model._init_hidden(pairs)


def step_loss(hidden: torch.Tensor, dec) -> torch.Tensor:
    """A loss that reaches every output of a step: the mean squares of the new hidden state and of every
    decoded value and logit."""
    return hidden.square().mean() + sum(v.square().mean() for d in (dec.values, dec.logits) for v in d.values())


def compare(model, ctx, state, hidden, steps: dict[str, Callable], train: bool, reps: int) -> dict[str, dict]:
    """FLOPs, times and the fraction of each of ``steps`` (name -> ``step(model, ctx, state, hidden, hard)``
    returning ``(new_hidden, Decoded)``, as :meth:`NARModel._step`) for training or inference. The steps are
    timed in turns, ``reps`` rounds (the best of each), so that a load on the machine that comes and goes
    falls on both."""
    model.train(train)

    def forward(step):
        if train:
            model.zero_grad(set_to_none=True)
            return step_loss(*step(model, ctx, state, hidden, False))
        with torch.no_grad():
            step(model, ctx, state, hidden, True)

    def run(step):
        loss = forward(step)
        if train:
            loss.backward()

    calls = {name: record(model, partial(forward, step), train) for name, step in steps.items()}
    best = dict.fromkeys(steps, float("inf"))
    for _ in range(reps):  # rounds of single calls, about 0.2 s a step and round (at least one call)
        for name, step in steps.items():
            n = 1 if best[name] == float("inf") else max(1, int(0.2 / best[name]))
            best[name] = min(best[name], best_time(partial(run, step), n, 0.0))
    out, cache = {}, {}
    for name, cs in calls.items():
        flops, step_s = sum(c.flops for c in cs), best[name]
        mm_s, mm_alloc_s = time_matmuls(cs, reps, True, cache=cache), time_matmuls(cs, reps, cache=cache)
        parts = Counter()
        for c in cs:
            if c.phase == "forward":
                parts[c.part] += c.flops
        out[name] = {"gflop": flops / 1e9, "forward_gflop_by_part": {k: v / 1e9 for k, v in sorted(parts.items())},
                     "matmuls": len(cs), "step_s": step_s, "matmul_s": mm_s, "matmul_alloc_s": mm_alloc_s,
                     "achieved_gflops": flops / step_s / 1e9, "matmul_gflops": flops / mm_s / 1e9,
                     "matmul_alloc_gflops": flops / mm_alloc_s / 1e9, "fraction": mm_s / step_s,
                     "fraction_alloc": mm_alloc_s / step_s}
    return out


#: synthetic points a cloud at each preset: the paper's set (bench/conf/data/synthetic.yaml, 64) and the quick
#: tables' override (bench/conf/experiment/paper.yaml's table_overrides: 32)
POINTS = {"quick": 32, "paper": 64}


def steps() -> dict[str, Callable]:
    """The steps compared: ``before`` (:func:`bench.perf.reference_step.reference_step`) and ``after``
    (the model's :meth:`NARModel._step`)."""
    from bench.perf.reference_step import reference_step

    return {"before": reference_step, "after": lambda m, ctx, state, hidden, hard: m._step(ctx, state, hidden, hard)}


def keep_freed_memory() -> bool:
    """Have glibc's malloc keep freed memory for reuse (no block of any size through ``mmap``, no trimming)
    instead of handing large blocks back to the OS, whose next use page-faults every page again; True where
    done (a glibc process). The same as ``MALLOC_MMAP_THRESHOLD_=1073741824 MALLOC_TRIM_THRESHOLD_=2147483647``
    in the environment; the process keeps its peak memory."""
    import ctypes
    import ctypes.util

    m_trim_threshold, m_mmap_threshold = -1, -3  # glibc's malloc.h
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        return bool(libc.mallopt(m_mmap_threshold, 1 << 30)) and bool(libc.mallopt(m_trim_threshold, 2**31 - 1))
    except (OSError, AttributeError):
        return False


def report(presets, method: str = "naricp_p2pv2_plus", batch: int = 8, reps: int = 3, threads: int = 1,
           malloc_kept: bool = False) -> dict:
    """The roofline of ``method``'s step at each preset, before and after, for training and inference; flat
    summary keys ``roofline_<preset>_<train|infer>_{fraction_before,fraction_after,speedup}`` beside the rows.
    With ``malloc_kept``, every row once more after :func:`keep_freed_memory` (keys ending ``_malloc_kept``):
    what the allocator, not the step's code, leaves on the table."""
    torch.set_num_threads(threads)
    out: dict = {"roofline_method": method, "roofline_threads": threads,
                 "roofline_clock": "thread_cpu" if threads == 1 else "wall", "roofline": {}}
    rounds = [""]
    if malloc_kept:
        rounds.append("_malloc_kept")
    for suffix in rounds:
        if suffix and not keep_freed_memory():
            out["roofline_malloc_kept"] = False
            break
        for preset in presets:
            model, ctx, state, hidden = setup(method, preset, POINTS[preset], batch)
            row = out["roofline"].setdefault(preset, {"hidden": model.cfg.hidden,
                                                      "points": f"{POINTS[preset]}+{POINTS[preset]}", "batch": batch})
            for mode in ("train", "infer"):
                row[mode + suffix] = r = compare(model, ctx, state, hidden, steps(), mode == "train", reps)
                b, a = r["before"], r["after"]
                key = f"roofline_{preset}_{mode}"
                out[f"{key}_fraction_before{suffix}"], out[f"{key}_fraction_after{suffix}"] = b["fraction"], a["fraction"]
                out[f"{key}_speedup{suffix}"] = b["step_s"] / a["step_s"]
                print(f"roofline {preset:>5} {mode}{suffix}: {a['gflop']:8.3f} GFLOP a step, matmuls "
                      f"{a['matmul_gflops']:6.1f} GFLOP/s; step {b['step_s'] * 1e3:8.1f} -> {a['step_s'] * 1e3:8.1f} ms, "
                      f"fraction {b['fraction']:.1%} -> {a['fraction']:.1%}", flush=True)
    return out
