"""The contract every method, dataset and metric in bench speaks.

Frames and conventions
----------------------
* ``T_tgt_src`` (4x4) maps points of the *source* frame into the *target* frame:
  ``x_tgt = R @ x_src + t``.
* Correspondences are always stored as a dense source-by-target adjacency
  ``(B, N, M)`` (``adj[b, i, j]`` is True when source point ``i`` and target point
  ``j`` correspond), whatever direction the nearest-neighbour search ran in.
* Masks are boolean, ``True`` for a real point, ``False`` for padding.

Nothing here imports open3d, mlflow or any model: ``import bench`` stays light. Nor torch, until a batch or
a registration is made: a method that works on numpy arrays (the Open3D peers through
:meth:`Method.register_pair`, what ``bench register`` calls) runs without it.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

from .errors import BenchError, InputError

if TYPE_CHECKING:
    import numpy as np
    import torch

    Tensor = torch.Tensor


def __getattr__(name: str):
    if name == "Tensor":  # ``bench.api.Tensor``, as before torch was imported lazily
        import torch

        return torch.Tensor
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True)
class PairBatch:
    """A batch of registration problems, padded to fixed sizes.

    Attributes:
        src: ``(B, N, 3)`` source points.
        tgt: ``(B, M, 3)`` target points.
        src_mask: ``(B, N)`` bool, True for real source points (None: all real).
        tgt_mask: ``(B, M)`` bool, True for real target points (None: all real).
        src_feat: ``(B, N, F)`` optional node features (semantic one-hot, embeddings).
        tgt_feat: ``(B, M, F)`` optional node features.
        T_gt: ``(B, 4, 4)`` optional ground-truth ``T_tgt_src``.
        adj_gt: ``(B, N, M)`` optional ground-truth correspondences (bool).
        ids: one string id per pair.
        src_points: ``(B, N, P, 3)`` optional object points: each node's object, sub-sampled to ``P``
            points, relative to the node (its centroid) in the cloud's axes (zeros on padding).
        tgt_points: ``(B, M, P, 3)`` optional object points of the target nodes.
    """

    src: Tensor
    tgt: Tensor
    src_mask: Tensor | None = None
    tgt_mask: Tensor | None = None
    src_feat: Tensor | None = None
    tgt_feat: Tensor | None = None
    T_gt: Tensor | None = None
    adj_gt: Tensor | None = None
    ids: tuple[str, ...] = ()
    src_points: Tensor | None = None
    tgt_points: Tensor | None = None

    def __post_init__(self) -> None:
        if self.src.dim() != 3 or self.src.shape[-1] != 3:
            raise InputError(f"PairBatch.src must be (B, N, 3), got {tuple(self.src.shape)}")
        if self.tgt.dim() != 3 or self.tgt.shape[-1] != 3:
            raise InputError(f"PairBatch.tgt must be (B, M, 3), got {tuple(self.tgt.shape)}")
        if self.src.shape[0] != self.tgt.shape[0]:
            raise InputError(
                f"PairBatch: src has {self.src.shape[0]} pairs but tgt has {self.tgt.shape[0]}"
            )
        B, N, M = self.src.shape[0], self.src.shape[1], self.tgt.shape[1]
        for name, value, shape in (
            ("src_mask", self.src_mask, (B, N)),
            ("tgt_mask", self.tgt_mask, (B, M)),
            ("T_gt", self.T_gt, (B, 4, 4)),
            ("adj_gt", self.adj_gt, (B, N, M)),
        ):
            if value is not None and tuple(value.shape) != shape:
                raise InputError(f"PairBatch.{name} must be {shape}, got {tuple(value.shape)}")
        for name, value, n in (("src_points", self.src_points, N), ("tgt_points", self.tgt_points, M)):
            if value is not None and (value.dim() != 4 or tuple(value.shape[:2]) != (B, n) or value.shape[-1] != 3):
                raise InputError(f"PairBatch.{name} must be ({B}, {n}, P, 3), got {tuple(value.shape)}")

    @property
    def batch_size(self) -> int:
        return int(self.src.shape[0])

    @property
    def device(self) -> torch.device:
        return self.src.device

    def masks(self) -> tuple[Tensor, Tensor]:
        """Both masks, filled with True where none was given: ``(B, N)``, ``(B, M)``."""
        import torch

        B, N, M = self.src.shape[0], self.src.shape[1], self.tgt.shape[1]
        sm = self.src_mask if self.src_mask is not None else torch.ones(B, N, dtype=torch.bool, device=self.device)
        tm = self.tgt_mask if self.tgt_mask is not None else torch.ones(B, M, dtype=torch.bool, device=self.device)
        return sm, tm

    def to(self, device: torch.device | str) -> "PairBatch":
        import torch

        moved = {
            k: (v.to(device) if isinstance(v, torch.Tensor) else v)
            for k, v in self.__dict__.items()
        }
        return PairBatch(**moved)

    def select(self, index: Sequence[int] | Tensor) -> "PairBatch":
        """The pairs at ``index``, as a new batch."""
        import torch

        idx = torch.as_tensor(index, dtype=torch.long)
        out = {}
        for k, v in self.__dict__.items():
            if isinstance(v, torch.Tensor):
                out[k] = v[idx.to(v.device)]
            elif k == "ids" and v:
                out[k] = tuple(v[i] for i in idx.tolist())
            else:
                out[k] = v
        return PairBatch(**out)

    def replace(self, **changes: Any) -> "PairBatch":
        return replace(self, **changes)


@dataclass(frozen=True)
class Registration:
    """What a method returns for a batch.

    Attributes:
        T_tgt_src: ``(B, 4, 4)`` estimated transforms (source into target).
        ok: ``(B,)`` bool, False for pairs the method could not register
            (the runner counts them as not registered, never as a crash).
        src_final: ``(B, N, 3)`` optional predicted moved source (NAR models).
        adj: ``(B, N, M)`` optional final correspondences (bool or probability).
        steps: ``(B,)`` optional iterations / processor steps taken per pair.
        trace: optional per-step moved source, ``(B, T, N, 3)``: after each ICP
            iteration (teachers) or each transform-phase processor step (NAR models).
        trace_steps: ``(B,)`` valid length of ``trace`` per pair (None: ``steps``).
        corr_trace: optional per-step correspondences beside ``trace``, ``(B, T, M)`` long: at each
            traced step, each target's source (-1: none), as the teacher's ``corr`` records them.
        seconds: wall-clock seconds of the whole batch, measured by the runner around
            ``register`` (:func:`bench.runner.evaluate.evaluate`), one clock for every
            method; a method leaves it None.
        pair_seconds: ``(B,)`` optional seconds per pair, where a method times pairs one
            by one (the runner otherwise divides the batch's time by its size).
        info: free-form diagnostics (never used by metrics).
    """

    T_tgt_src: Tensor
    ok: Tensor | None = None
    src_final: Tensor | None = None
    adj: Tensor | None = None
    steps: Tensor | None = None
    trace: Tensor | None = None
    trace_steps: Tensor | None = None
    corr_trace: Tensor | None = None
    seconds: float | None = None
    pair_seconds: Tensor | None = None
    info: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.T_tgt_src.dim() != 3 or tuple(self.T_tgt_src.shape[1:]) != (4, 4):
            raise ValueError(f"Registration.T_tgt_src must be (B, 4, 4), got {tuple(self.T_tgt_src.shape)}")

    @property
    def batch_size(self) -> int:
        return int(self.T_tgt_src.shape[0])

    @property
    def ok_mask(self) -> Tensor:
        import torch

        if self.ok is not None:
            return self.ok
        return torch.ones(self.T_tgt_src.shape[0], dtype=torch.bool, device=self.T_tgt_src.device)

    def trace_lengths(self) -> Tensor:
        """Valid steps of ``trace`` per pair: ``trace_steps``, else ``steps``, else all."""
        import torch

        for t in (self.trace_steps, self.steps):
            if t is not None:
                return t
        return torch.full((self.batch_size,), self.trace.shape[1] if self.trace is not None else 0)

    def detached(self, device: torch.device | str = "cpu") -> "Registration":
        """The tensors detached and moved to ``device`` (``info`` kept as is)."""
        import torch

        moved = {k: (v.detach().to(device) if isinstance(v, torch.Tensor) else v) for k, v in self.__dict__.items()}
        return Registration(**moved)

    @staticmethod
    def concat(parts: Sequence["Registration"]) -> "Registration":
        """Batches one after another: optional fields kept where every part has them,
        traces padded to the longest (with zeros past each pair's valid length, -1 in ``corr_trace``),
        ``seconds`` summed, ``info`` lists joined key by key."""
        import torch

        def cat(name: str) -> Tensor | None:
            values = [getattr(r, name) for r in parts]
            return None if any(v is None for v in values) else torch.cat(values)

        def padded(name: str, fill: float) -> Tensor | None:
            values = [getattr(r, name) for r in parts]
            if not values or any(t is None for t in values):
                return None
            width = max(t.shape[1] for t in values)
            return torch.cat([t if t.shape[1] == width else
                              torch.cat([t, t.new_full((t.shape[0], width - t.shape[1], *t.shape[2:]), fill)], 1)
                              for t in values])

        trace, corr_trace = padded("trace", 0.0), padded("corr_trace", -1)
        info: dict[str, Any] = {}
        for r in parts:
            for k, v in r.info.items():
                if isinstance(v, list):
                    info.setdefault(k, []).extend(v)
        return Registration(
            T_tgt_src=torch.cat([r.T_tgt_src for r in parts]), ok=torch.cat([r.ok_mask for r in parts]),
            src_final=cat("src_final"), adj=cat("adj"), steps=cat("steps"), trace=trace,
            trace_steps=cat("trace_steps"), corr_trace=corr_trace, seconds=sum(r.seconds or 0.0 for r in parts),
            pair_seconds=cat("pair_seconds"), info=info,
        )


class Method(ABC):
    """A registration method. Subclasses set ``name`` and ``kind`` and implement
    :meth:`register`. Constructor keyword arguments are the method's config
    (the hydra group ``method/<name>.yaml``)."""

    name: str = "method"
    #: one of "floor", "classical", "teacher", "learned"
    kind: str = "classical"
    #: how the method prepares large clouds, shown by ``bench list`` and in the report
    prepares: str = "as given"
    #: registry name of the algorithm a learned method was trained on (None: none); the
    #: runner then also scores it against that algorithm's output on the same pairs (``teacher/``)
    teacher: str | None = None
    #: the teacher's settings that generated the hints (e.g. ``max_iterations``); the runner
    #: runs the teacher with them for the ``teacher/`` metrics
    teacher_cfg: Mapping[str, Any] | None = None
    #: the accuracy the method claims on the conformance test's known pair (64 noise-free
    #: points, 10 deg, 1 m): every point within this many metres; None claims none
    tolerance_m: float | None = None

    @abstractmethod
    def register(self, batch: PairBatch) -> Registration:
        """Register every pair of ``batch``; never raise for one bad pair (set ``ok``)."""

    def register_pair(self, src: np.ndarray, tgt: np.ndarray, name: str = "") -> tuple[np.ndarray, bool]:
        """One pair as numpy arrays, ``(N, 3)`` and ``(M, 3)`` float64, as ``bench register`` gives it: its
        ``T_tgt_src`` (4x4 float64 numpy) and whether it registered. By default one float64 batch of the pair
        through :meth:`register`; a method that works on numpy arrays answers directly (no torch)."""
        import torch

        batch = PairBatch(src=torch.as_tensor(src, dtype=torch.float64)[None],
                          tgt=torch.as_tensor(tgt, dtype=torch.float64)[None], ids=(name,) if name else ())
        reg = self.register(batch)
        return reg.T_tgt_src[0].double().cpu().numpy(), bool(reg.ok_mask[0])

    def num_parameters(self) -> int:
        return 0

    def to(self, device: torch.device | str) -> "Method":
        return self


LogFn = Callable[[Mapping[str, float], int], None]


@dataclass(frozen=True)
class FitContext:
    """What the runner hands a learned method's :meth:`Trainable.fit`.

    Attributes:
        seed: the cell's seed (weights, batch order, teacher forcing all follow from it).
        device: torch device the method trains on.
        progress: show progress bars.
        cache_dir: where derived data (e.g. teacher trajectories) may be cached, or None.
        checkpoint_dir: where resumable checkpoints go, or None (no checkpoints).
        log: ``log(metrics, step)`` records training curves (the runner's MLflow logger), or None.
    """

    seed: int = 0
    device: str = "cpu"
    progress: bool = True
    cache_dir: str | None = None
    checkpoint_dir: str | None = None
    log: LogFn | None = None


class Trainable(Method):
    """A method with parameters that must be fitted before it registers.
    Most learned methods subclass :class:`bench.methods.learned.LearnedMethod`, which
    writes ``fit`` once over three hooks (build the model, the loss of a batch, validate)."""

    kind = "learned"

    @abstractmethod
    def fit(self, train: Any, val: Any, ctx: FitContext) -> Mapping[str, float]:
        """Train on ``train`` (a :class:`bench.data.PairSet`), validate on ``val`` (or None).
        Returns final training figures (logged as ``fit/<name>``)."""

    @abstractmethod
    def state_dict(self) -> dict[str, Any]: ...

    @abstractmethod
    def load_state_dict(self, state: Mapping[str, Any]) -> None: ...
