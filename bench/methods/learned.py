"""The learned-method base: ``fit`` written once, over hooks (as lightning's
``LightningModule`` asks only for ``training_step``/``validation_step``).

A learned method is a model, a loss and a YAML::

    @dataclass(frozen=True)
    class MyNetConfig:                         # one typed group of the method's settings
        hidden: int = 32

    class MyMethod(LearnedMethod):
        name = "mymethod"

        def __init__(self, **cfg):             # the YAML's keys, flat
            self.net = take(MyNetConfig, cfg)  # its fields' keys (augment_*: take(Augmentation, cfg, PREFIX))
            super().__init__(**cfg)            # the rest: use_features and TrainConfig's keys (steps, lr, ...)
            self.hparams = asdict(self.net)    # what the model is made of (part of the checkpoint key)

        def model_args(self, train):           # JSON-able; stored with the weights
            return {"hidden": self.net.hidden, "feat_dim": self.feature_dim(train)}

        def make_model(self, args):
            return MyNet(**args)

        def loss(self, model, batch, gen):     # batch: a PairBatch (training_item's default)
            ...
            return loss, {"loss": float(loss.detach())}

        def infer(self, model, batch):         # the model in eval mode, the batch prepared, no grad
            ...
            return Registration(T_tgt_src=T, ok=ok)

``register`` is the base's: the trained model (an error before ``fit``/``load_state_dict``) in
eval mode, under ``torch.no_grad``, the batch on the method's device with its node features
dropped unless used (:meth:`prepare_batch`), then :meth:`infer`. :meth:`registrable` is the
input check the methods share (finite real points and features, at least 3 points a cloud),
:meth:`in_model_dtype` the conversion to the network's precision. Timing is the runner's.

Optional hooks: :meth:`prepare` (derived data before the model is built, e.g. the
teacher's trajectories), :meth:`training_item` (what :meth:`loss` receives),
:meth:`validate` (default: the mean loss over the validation split) and
:meth:`key_parts` (default: ``hparams``).

The YAML stays flat, so that every key keeps its override path (``+method_overrides.dcp.hidden=32``,
``...dcp.steps=300``); :func:`take` deals the keys out to the method's typed groups (the
learned baselines' ``config.py``: network, loss, inference; :class:`bench.methods.augment.Augmentation`).
The constructor's training keys are those of :class:`bench.train.TrainConfig`
(``steps`` or ``epochs``, ``batch_size``, ``lr``, ``optimizer``, ``weight_decay``,
``schedule``, ``grad_clip``, ...) plus ``use_features``: encode the dataset's node
features (``PairBatch.src_feat``/``tgt_feat``, the semantic one-hot) or drop them.
"""
from __future__ import annotations

import types
import typing
from dataclasses import fields, replace
from typing import Any, Mapping, TypeVar

import torch

from ..api import FitContext, PairBatch, Registration, Trainable
from ..cache import config_hash
from ..train import TrainConfig

Tensor = torch.Tensor

#: the TrainConfig fields a method's YAML may set (the rest come from the FitContext)
TRAIN_KEYS = tuple(f.name for f in fields(TrainConfig) if f.name not in ("seed", "progress", "key", "num_pairs"))
#: training keys that do not change what is learned (left out of the checkpoint key)
_NOT_IN_KEY = ("log_every", "keep_checkpoints", "debug")

C = TypeVar("C")


def take(cls: type[C], cfg: dict[str, Any], prefix: str = "") -> C:
    """The typed config ``cls`` (a dataclass) out of a method's flat config ``cfg``: each key
    ``prefix + field`` is popped from ``cfg`` (what is left belongs to another group) and cast to its
    field's declared type where that is ``bool``, ``int``, ``float``, ``str`` (YAML writes ``20`` for
    ``20.0``), optional or a tuple (YAML writes lists). The YAML stays flat, so every key keeps its
    override path (``+method_overrides.dcp.hidden=32``)."""
    hints = typing.get_type_hints(cls)
    return cls(**{f.name: _cast(hints[f.name], cfg.pop(prefix + f.name))
                  for f in fields(cls) if prefix + f.name in cfg})


def _cast(tp: Any, value: Any) -> Any:
    if value is None:
        return value
    if tp in (bool, int, float, str):
        return tp(value)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        rest = [a for a in args if a is not type(None)]
        return _cast(rest[0], value) if len(rest) == 1 else value
    if origin is tuple:
        item = args[0] if len(args) == 2 and args[1] is Ellipsis else None
        return tuple(value) if item is None else tuple(_cast(item, v) for v in value)
    return value


class LearnedMethod(Trainable):
    """Base of every learned method: ``fit``, checkpoints, ``state_dict`` and
    device handling once; the method supplies the model, the loss and ``register``."""

    kind = "learned"
    prepares = "fixed node count (the dataset's padding/masking)"

    def __init__(self, use_features: bool = False, **train: Any):
        unknown = sorted(set(train) - set(TRAIN_KEYS))
        if unknown:
            raise TypeError(f"unknown config key(s) {unknown}")
        # the training pairs are known at fit, which sets num_pairs; a placeholder lets `epochs:` configs construct
        self.train_settings = TrainConfig(**train, **({"num_pairs": 1} if train.get("epochs") is not None else {}))
        self.use_features = bool(use_features)
        #: the model's settings (subclasses fill it); part of the checkpoint key
        self.hparams: dict[str, Any] = {}
        self.model: torch.nn.Module | None = None
        self.model_args_: dict[str, Any] | None = None
        self.device = torch.device("cpu")
        #: the training step whose item and loss are being computed (for hooks that depend on it)
        self.step = 0

    # ------------------------------------------------------------------ hooks
    def model_args(self, train) -> dict[str, Any]:
        """JSON-able arguments of :meth:`make_model`, from the training data."""
        return {**self.hparams, "feat_dim": self.feature_dim(train)}

    def make_model(self, args: Mapping[str, Any]) -> torch.nn.Module:
        raise NotImplementedError(f"{type(self).__name__} must implement make_model(args)")

    def loss(self, model: torch.nn.Module, item: Any, gen: torch.Generator | None) -> tuple[Tensor, Mapping[str, float]]:
        """The loss of one training item and the figures to log."""
        raise NotImplementedError(f"{type(self).__name__} must implement loss(model, item, gen)")

    def prepare(self, train, val, ctx: FitContext) -> None:
        """Derived data the training needs, computed before the model is built."""

    def training_item(self, train, index: Tensor) -> Any:
        """What :meth:`loss` receives for the pairs ``index`` of ``train``."""
        return self.batch_of(train, index)

    @torch.no_grad()
    def validate(self, model: torch.nn.Module, val) -> dict[str, float]:
        """Mean loss over the validation split (no randomness)."""
        if val is None or len(val) == 0:
            return {}
        total, n = 0.0, 0
        step = max(1, self.train_settings.batch_size * 4)
        for s in range(0, len(val), step):
            idx = torch.arange(s, min(len(val), s + step))
            loss, _ = self.loss(model, self.training_item(val, idx), None)
            total += float(loss) * len(idx)
            n += len(idx)
        return {"loss": total / n}

    def key_parts(self) -> Mapping[str, Any]:
        """What distinguishes this method's checkpoints from another config's."""
        return self.hparams

    def infer(self, model: torch.nn.Module, batch: PairBatch) -> Registration:
        """Register ``batch`` (prepared, see :meth:`register`) with ``model`` (in eval mode)."""
        raise NotImplementedError(f"{type(self).__name__} must implement infer(model, batch) or register(batch)")

    # ------------------------------------------------------------------ register, once
    @torch.no_grad()
    def register(self, batch: PairBatch) -> Registration:
        model = self.require_model()
        model.eval()
        return self.infer(model, self.prepare_batch(batch))

    @staticmethod
    def registrable(batch: PairBatch) -> Tensor:
        """``(B,)`` True for the pairs that can be registered: every real point finite, and every real
        point's node features where the batch has them; at least 3 real points in each cloud."""
        sm, tm = batch.masks()

        def finite(x: Tensor, m: Tensor) -> Tensor:
            return torch.isfinite(x).all(-1).logical_or(~m).all(1)

        good = finite(batch.src, sm) & finite(batch.tgt, tm) & (sm.sum(1) >= 3) & (tm.sum(1) >= 3)
        for f, m in ((batch.src_feat, sm), (batch.tgt_feat, tm)):
            if f is not None:
                good &= finite(f, m)
        return good

    @staticmethod
    def in_model_dtype(batch: PairBatch, model: torch.nn.Module) -> PairBatch:
        """``batch`` with its coordinates and node features in the precision of ``model``'s parameters."""
        dtype = next(model.parameters()).dtype
        cast = {k: (None if v is None else v.to(dtype))
                for k, v in (("src", batch.src), ("tgt", batch.tgt), ("src_feat", batch.src_feat),
                             ("tgt_feat", batch.tgt_feat))}
        return batch.replace(**cast)

    # ------------------------------------------------------------------ helpers
    def feature_dim(self, pairs) -> int:
        """Width of the node features the model encodes (0 when off or absent)."""
        feat = getattr(pairs, "src_feat", None)
        return int(feat.shape[-1]) if (self.use_features and feat is not None) else 0

    def prepare_batch(self, batch: PairBatch) -> PairBatch:
        """``batch`` on this method's device, its node features dropped unless used."""
        if not self.use_features:
            batch = batch.replace(src_feat=None, tgt_feat=None)
        return batch.to(self.device)

    def batch_of(self, pairs, index: Tensor | slice) -> PairBatch:
        return self.prepare_batch(pairs.batch(index))

    def config_key(self) -> str:
        train = {k: v for k, v in vars(self.train_settings).items() if k in TRAIN_KEYS and k not in _NOT_IN_KEY}
        return config_hash({"method": type(self).__name__, "parts": self.key_parts(), "train": train,
                            "features": self.use_features})

    def require_model(self) -> torch.nn.Module:
        if self.model is None:
            raise RuntimeError(f"{self.name}: no model yet (fit or load_state_dict first)")
        return self.model

    # ------------------------------------------------------------------ fit, once
    def fit(self, train, val, ctx: FitContext) -> dict[str, float]:
        from ..train import sample_indices
        from ..train import train as run_train

        self.to(ctx.device)
        self.prepare(train, val, ctx)
        torch.manual_seed(ctx.seed)
        self.model_args_ = dict(self.model_args(train))
        self.model = self.make_model(self.model_args_).to(self.device)
        tc = replace(self.train_settings, seed=int(ctx.seed), progress=bool(ctx.progress), num_pairs=len(train),
                     key=f"{self.config_key()}-s{int(ctx.seed)}")

        def batch_for_step(step: int) -> Any:
            self.step = step
            return self.training_item(train, sample_indices(len(train), tc.batch_size, tc.seed, step))

        out = run_train(self.model, self.loss, batch_for_step, lambda m: self.validate(m, val), tc, ctx.log,
                        ctx.checkpoint_dir)
        self.model.eval()
        return out

    # ------------------------------------------------------------------ state
    def num_parameters(self) -> int:
        return 0 if self.model is None else sum(p.numel() for p in self.model.parameters())

    def to(self, device) -> "LearnedMethod":
        self.device = torch.device(device)
        if self.model is not None:
            self.model.to(self.device)
        return self

    def state_dict(self) -> dict[str, Any]:
        model = self.require_model()
        return {"model": model.state_dict(), "model_args": dict(self.model_args_ or {})}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.model_args_ = dict(state["model_args"])
        self.model = self.make_model(self.model_args_).to(self.device)
        self.model.load_state_dict(state["model"])
        self.model.eval()
