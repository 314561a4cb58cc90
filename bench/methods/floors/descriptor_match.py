"""A registration that learns nothing and uses exactly the information the NAR-*ICP
options ``descriptor_k``/``descriptor_edges`` hand a model: every real source point takes
the real target point nearest in shape-descriptor space (distance to the cloud's centroid
and the ``k`` nearest-neighbour distances, :func:`bench.methods.naricp.graph.shape_descriptor`),
then one weighted Procrustes over all matches. Beside a NAR model trained with those
options it says what the descriptors give with no learning at all."""
from __future__ import annotations


import torch

from ...api import Method, PairBatch, Registration
from ...geometry import procrustes


class DescriptorMatch(Method):
    name = "descriptor_match"
    kind = "floor"
    prepares = "as given: descriptors of the real points (padding masked)"

    def __init__(self, k: int = 8):
        if int(k) < 1:
            raise ValueError(f"k={k}: need at least one neighbour distance")
        self.k = int(k)

    @torch.no_grad()
    def register(self, batch: PairBatch) -> Registration:
        from ..naricp.graph import shape_descriptor

        sm, tm = batch.masks()
        src, tgt = torch.nan_to_num(batch.src), torch.nan_to_num(batch.tgt)
        one = torch.ones(batch.batch_size, dtype=src.dtype, device=src.device)
        d_s, d_t = shape_descriptor(src, sm, self.k, one), shape_descriptor(tgt, tm, self.k, one)
        cost = torch.cdist(d_s, d_t).masked_fill(~tm[:, None, :], float("inf"))
        j = cost.argmin(2)
        matched = torch.gather(tgt, 1, j[..., None].expand(-1, -1, 3))
        T, ok = procrustes(src, matched, sm.to(src.dtype))
        finite = torch.isfinite(batch.src).flatten(1).all(1) & torch.isfinite(batch.tgt).flatten(1).all(1)
        return Registration(T_tgt_src=T, ok=ok & finite, steps=torch.zeros(batch.batch_size, dtype=torch.long))
