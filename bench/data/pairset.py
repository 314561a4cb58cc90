"""``PairSet``: a split of registration pairs held as fixed-size tensors.

Every dataset builder (synthetic, SemanticKITTI objects, street simulator) returns
``PairSet`` objects; the runner batches them into :class:`bench.api.PairBatch`.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any, Iterator

import torch

from ..api import PairBatch

Tensor = torch.Tensor


@dataclass(frozen=True)
class PairSet:
    """``P`` pairs padded to ``N`` source and ``M`` target nodes.

    Attributes:
        src: ``(P, N, 3)``; tgt: ``(P, M, 3)``.
        src_mask: ``(P, N)`` bool; tgt_mask: ``(P, M)`` bool (True = real node).
        T_gt: ``(P, 4, 4)`` ground-truth ``T_tgt_src``.
        adj_gt: ``(P, N, M)`` bool ground-truth correspondences, or None.
        src_feat / tgt_feat: ``(P, N, F)`` / ``(P, M, F)`` node features, or None.
        ids: one id per pair.
        meta: what built it (dataset name, config hash, band, ...), JSON-able.
        src_points / tgt_points: ``(P, N, K, 3)`` / ``(P, M, K, 3)`` each node's object points (``K`` a
            node, relative to its centroid, in the cloud's axes; zeros on padding), or None: a dataset's
            ``object_points`` option.
    """

    src: Tensor
    tgt: Tensor
    src_mask: Tensor
    tgt_mask: Tensor
    T_gt: Tensor
    adj_gt: Tensor | None = None
    src_feat: Tensor | None = None
    tgt_feat: Tensor | None = None
    ids: tuple[str, ...] = ()
    meta: dict[str, Any] = field(default_factory=dict)
    src_points: Tensor | None = None
    tgt_points: Tensor | None = None

    def __len__(self) -> int:
        return int(self.src.shape[0])

    @property
    def num_src(self) -> int:
        return int(self.src.shape[1])

    @property
    def num_tgt(self) -> int:
        return int(self.tgt.shape[1])

    def batch(self, index: slice | Tensor | list[int]) -> PairBatch:
        def take(v):
            return None if v is None else v[index]

        if isinstance(index, slice):
            ids = self.ids[index]
        else:
            ids = tuple(self.ids[i] for i in torch.as_tensor(index).tolist()) if self.ids else ()
        return PairBatch(
            src=self.src[index], tgt=self.tgt[index],
            src_mask=self.src_mask[index], tgt_mask=self.tgt_mask[index],
            src_feat=take(self.src_feat), tgt_feat=take(self.tgt_feat),
            T_gt=self.T_gt[index], adj_gt=take(self.adj_gt), ids=tuple(ids),
            src_points=take(self.src_points), tgt_points=take(self.tgt_points),
        )

    def batches(self, batch_size: int) -> Iterator[PairBatch]:
        for s in range(0, len(self), batch_size):
            yield self.batch(slice(s, min(len(self), s + batch_size)))

    def subset(self, index: slice | list[int] | Tensor) -> "PairSet":
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, Tensor):
                out[f.name] = v[index]
            elif f.name == "ids":
                out[f.name] = tuple(v[index]) if isinstance(index, slice) else tuple(v[i] for i in torch.as_tensor(index).tolist())
            else:
                out[f.name] = v
        return PairSet(**out)

    def shuffle_targets(self, seed: int = 0) -> "PairSet":
        """The same pairs with every target cloud's point order permuted (its mask, features
        and the columns of ``adj_gt`` with it): a model that reads node order would change."""
        g = torch.Generator().manual_seed(int(seed))
        perm = torch.stack([torch.randperm(self.num_tgt, generator=g) for _ in range(len(self))])

        def take(x: Tensor | None) -> Tensor | None:
            if x is None:
                return None
            return torch.gather(x, 1, perm.reshape(*perm.shape, *([1] * (x.dim() - 2))).expand_as(x))

        adj = None if self.adj_gt is None else torch.gather(self.adj_gt, 2, perm[:, None, :].expand_as(self.adj_gt))
        return replace(self, tgt=take(self.tgt), tgt_mask=take(self.tgt_mask), tgt_feat=take(self.tgt_feat),
                       tgt_points=take(self.tgt_points), adj_gt=adj, meta=dict(self.meta, targets_shuffled=True))

    def to_dict(self) -> dict[str, Any]:
        """Plain tensors/lists only: safe for ``torch.save`` / ``torch.load(weights_only=True)``. The object
        points only where there are some (a payload without them is what it was before they existed)."""
        return {f.name: (list(getattr(self, f.name)) if f.name == "ids" else getattr(self, f.name)) for f in fields(self)
                if not (f.name in ("src_points", "tgt_points") and getattr(self, f.name) is None)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "PairSet":
        d = dict(d)
        d["ids"] = tuple(d.get("ids", ()))
        return cls(**d)


@dataclass(frozen=True)
class Splits:
    """The three splits of one dataset variant (``test`` is what the table reports)."""

    train: PairSet
    val: PairSet
    test: PairSet

    def items(self):
        return (("train", self.train), ("val", self.val), ("test", self.test))
