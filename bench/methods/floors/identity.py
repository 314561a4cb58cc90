"""The floor row: every method must beat the identity transform."""
from __future__ import annotations

from ... import geometry as G
from ...api import Method, PairBatch, Registration


class Identity(Method):
    name = "identity"
    kind = "floor"
    prepares = "nothing to prepare: returns the identity"

    def register(self, batch: PairBatch) -> Registration:
        T = G.identity(batch.batch_size, batch.src.dtype, batch.device)
        return Registration(T_tgt_src=T, steps=batch.src.new_zeros(batch.batch_size).long())
