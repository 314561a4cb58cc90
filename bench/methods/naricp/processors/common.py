"""Pieces every processor shares (the conventions: :mod:`bench.methods.naricp.processors`):
masked reductions that keep padding out, the full graph's adjacency and edge layout, and the
base class (``z = [node_fts, hidden]``, output, LayerNorm)."""
from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as Fn

Tensor = torch.Tensor
NEG = -1e9
#: the graphs a processor runs on (:mod:`bench.methods.naricp.processors`)
GRAPHS = ("full", "bipartite")


def _masked_mean(x: Tensor, mask: Tensor, dim: int) -> Tensor:
    """Mean of ``x`` over ``dim`` where ``mask`` is True; 0 where none is."""
    m = mask.to(x.dtype)
    return (x * m).sum(dim) / m.sum(dim).clamp_min(1)


def _masked_max(x: Tensor, mask: Tensor, dim: int) -> Tensor:
    """Max of ``x`` over ``dim`` where ``mask`` (broadcastable, bool) is True; 0 where none is."""
    out = x.masked_fill(~mask, NEG).amax(dim)
    any_ = mask.any(dim)
    return torch.where(any_, out, torch.zeros_like(out))


def _neg_max(x: Tensor, mask: Tensor, dim: int) -> Tensor:
    """Max of ``x`` over ``dim`` where ``mask`` is True; ``~NEG`` where none is (a term a
    later maximum with a real one drops)."""
    return x.masked_fill(~mask, NEG).amax(dim)


def _absent(edge_fts: Tensor) -> Tensor:
    """The zero edge features of a pair no edge probe covers, ``(H,)``: ``lin(_absent(e))``
    is exactly ``lin.bias``, and ``lin.weight`` gets its (zero) gradient instead of none."""
    return edge_fts.new_zeros(edge_fts.shape[-1])


def _check_graph(graph: str) -> str:
    if graph not in GRAPHS:
        raise ValueError(f"graph must be one of {GRAPHS}, got {graph!r}")
    return graph


def cross_to_full(x: Tensor, N: int, M: int) -> Tensor:
    """``(B, N, M, C)`` -> ``(B, L, L, C)``: ``x`` on the source->target block, zero elsewhere."""
    return Fn.pad(x, (0, 0, N, 0, 0, M))


def full_adjacency(src_mask: Tensor, tgt_mask: Tensor, adj: Tensor | None = None) -> Tensor:
    """``(B, L, L)`` bool, sender x receiver, over the real nodes: every pair (CLRS's MPNN),
    or with ``adj (B, N, M)`` CLRS's adjacency of a mask probe: self-loops plus the
    symmetrised ``adj > 0.5``."""
    mask = torch.cat([src_mask, tgt_mask], 1)
    m = mask[:, :, None] & mask[:, None, :]
    if adj is not None:
        B, N, M = adj.shape
        a = cross_to_full((adj > 0.5)[..., None], N, M)[..., 0]
        eye = torch.eye(N + M, dtype=torch.bool, device=adj.device)
        m = m & (a | a.transpose(1, 2) | eye)
    return m


class _Base(nn.Module):
    """Shared pieces: ``z = [node_fts, hidden]``, output ``o1(z) + o2(agg)``, ReLU, LayerNorm."""

    def __init__(self, hidden: int, use_ln: bool = True, graph: str = "full"):
        super().__init__()
        self.hidden = hidden
        self.graph = _check_graph(graph)
        self.o1 = nn.Linear(2 * hidden, hidden)
        self.o2 = nn.Linear(hidden, hidden)
        self.ln = nn.LayerNorm(hidden) if use_ln else nn.Identity()

    def _finish(self, z: Tensor, agg: Tensor) -> Tensor:
        return self.ln(torch.relu(self.o1(z) + self.o2(agg)))

    def _check_edge_out(self, edge_out: str) -> None:
        if edge_out not in ("cross", "all"):
            raise ValueError(f"edge_out must be 'cross' or 'all', got {edge_out!r}")
        if edge_out == "all" and self.graph != "full":
            raise ValueError("edge_out='all' needs graph='full' (the bipartite graph has source-target edges only)")

    def extra_repr(self) -> str:
        return f"graph={self.graph!r}"
