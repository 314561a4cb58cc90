"""One NAR-*ICP step as the model computed it before issue 28's fast paths (commit 269b281): the
``before`` of the roofline (:mod:`bench.perf.roofline`) and the reference tests/test_step_fast_path.py
holds the model's step to. The same modules and parameters; the code of the parts that changed, as it
was: the encoders' per-probe edge sum, the full graph's message layers (the bias of the second message
layer before the max, autograd through the ReLU and the max), the triplets' cross block, and the decoders
reading one ``[edge_fts, triplet_edges]`` concatenation. Every other part calls the model's own code."""
from __future__ import annotations

import torch
from torch.nn import functional as Fn

from bench.icp.specs import HINTS, OUTPUTS
from bench.methods.naricp.decoders import Decoded, Decoders, _EdgeHead, _PointerHead, adj_probabilities
from bench.methods.naricp.encoders import _enc_input
from bench.methods.naricp.graph import pairwise_dist
from bench.methods.naricp.model import fitted_positions
from bench.methods.naricp.processors import MPNN
from bench.methods.naricp.processors.autograd import _FirstMessageLayer
from bench.methods.naricp.processors.common import NEG, _absent, _masked_mean, _neg_max, full_adjacency

Tensor = torch.Tensor


def _sum(enc, probes, values):
    out = None
    for p in probes:
        if values.get(p.name) is None:
            continue
        e = enc.probes[p.name](_enc_input(p, values[p.name]))
        out = e if out is None else out + e
    return out


def _encode(enc, static, state, tgt_s, edge_mask, static_edges=None, pdist_scale=None):
    values = {p: getattr(state, p) for p in state.__dataclass_fields__}
    values["src_h"] = torch.cat([state.src_h, tgt_s], 1)
    pd = pairwise_dist(state.src_h, tgt_s)
    values["pdist"] = pd if pdist_scale is None else pd * pdist_scale[:, None, None]
    nodes = static + _sum(enc, enc._nodes, values)
    edges = _sum(enc, enc._edges, values) * edge_mask[..., None]
    if static_edges is not None:
        edges = edges + static_edges
    return nodes, edges, _sum(enc, enc._graph, values)


def _messages_full(proc, z, edge_fts, graph_fts, amask):
    N = edge_fts.shape[1]
    lin1, lin2 = proc.msg_mlp[0], proc.msg_mlp[2]
    send = proc.m_send(z) + (proc.m_g(graph_fts) + proc.m_e(_absent(edge_fts)))[:, None]
    cross = Fn.linear(edge_fts, proc.m_e.weight)
    h1 = _FirstMessageLayer.apply(send, proc.m_recv(z), cross, lin1.weight, lin1.bias, N)
    msgs = lin2(torch.relu(h1))
    if proc.reduce is _masked_mean:
        return _masked_mean(msgs, amask[..., None], 1)
    if not bool(amask.all()):
        msgs = msgs.masked_fill_(~amask[..., None], NEG)
    out = msgs.max(1).values
    return torch.where(amask.any(1)[..., None], out, torch.zeros_like(out))


def _triplets_cross(proc, z, edge_fts, graph_fts, src_mask, tgt_mask):
    N = edge_fts.shape[1]
    p = proc.t1(z)
    ps, pt = p[:, :N], p[:, N:]
    absent = _absent(edge_fts)
    b1, b2 = proc.te1(absent), proc.te2(absent)
    c_t = _neg_max(pt, tgt_mask[..., None], 1) + b1 + b2
    e2 = proc.te2(edge_fts)
    st = torch.maximum(_neg_max(ps[:, :, None] + e2, src_mask[:, :, None, None], 1) + b1, c_t[:, None])
    t2, t3, tg = proc.t2(z), proc.t3(z), proc.tg(graph_fts)
    tri = t2[:, :N, None] + t3[:, None, N:] + proc.te3(edge_fts) + tg[:, None, None] + st[:, None]
    return torch.relu(proc.o3(tri))


def _process(proc, nodes, edges, graph, hidden, src_mask, tgt_mask, adj):
    if not (isinstance(proc, MPNN) and proc.graph == "full"):
        return proc(nodes, edges, graph, hidden, src_mask, tgt_mask, adj)
    z = torch.cat([nodes, hidden], -1)
    amask = full_adjacency(src_mask, tgt_mask, adj if proc.restrict_to_adj else None)
    out = proc._finish(z, _messages_full(proc, z, edges, graph, amask))
    tri = _triplets_cross(proc, z, edges, graph, src_mask, tgt_mask) if proc.use_triplets else None
    return out, tri


def _head(f, hs, ht, e_t):
    if isinstance(f, _PointerHead):
        if f.query == "tgt":
            m = torch.maximum(f.p1(ht)[:, None], f.p2(hs)[:, :, None] + f.p3(e_t))
        else:
            m = torch.maximum(f.p1(hs)[:, :, None], f.p2(ht)[:, None] + f.p3(e_t))
        return f.p4(m)[..., 0]
    assert isinstance(f, _EdgeHead)
    return f.l1(hs) + f.l2(ht).transpose(1, 2) + f.l3(e_t)[..., 0]


def _decode(dec: Decoders, h_t, e_t, graph_fts, cur_src, src_mask, tgt_mask, tgt_s=None, hard=False) -> Decoded:
    N = e_t.shape[1]
    hs, ht = h_t[:, :N], h_t[:, N:]
    mask = torch.cat([src_mask, tgt_mask], 1)
    pooled = h_t.masked_fill(~mask[..., None], NEG).amax(1)
    base = cur_src if dec.residual else torch.zeros_like(cur_src)
    weights = src_mask.to(base.dtype)
    values, logits = {}, {}
    for stage in (HINTS, OUTPUTS):
        for p in stage:
            if p.type in ("pointer", "mask"):
                logits[p.name] = _head(dec.heads[p.name], hs, ht, e_t)
        for p in stage:
            f = dec.heads[p.name]
            if p.type in ("pointer", "mask"):
                values[p.name] = adj_probabilities(logits[p.name], src_mask, tgt_mask, dec.adj_decoder)
            elif p.location == "node":
                if p.stage == "output" and dec.out_positions == "pointer":
                    values[p.name], weights = dec._pointer_positions(logits["corr_final"], cur_src, src_mask,
                                                                     tgt_mask, tgt_s, hard)
                else:
                    values[p.name] = base + f(hs)
            elif p.location == "edge":
                values[p.name] = _head(f, hs, ht, e_t)
            elif p.type == "categorical":
                logits[p.name] = f(pooled, graph_fts)
            else:
                values[p.name] = f(pooled, graph_fts)[:, 0]
    return Decoded(values, logits, weights)


def reference_step(model, ctx, state, hidden: Tensor, hard: bool = False):
    """``model._step(ctx, state, hidden, hard)`` as it was computed before issue 28: ``(new_hidden, Decoded)``."""
    nodes, edges, graph = _encode(model.encoders, ctx.static, state, ctx.tgt_s, ctx.emask, ctx.static_edges,
                                  ctx.pdist_scale)
    new_hidden = hidden
    for _ in range(model.cfg.msg_passing_steps):
        new_hidden, tri = _process(model.processor, nodes, edges, graph, new_hidden, ctx.src_mask, ctx.tgt_mask,
                                   state.corr)
    h_t = torch.cat([nodes, hidden, new_hidden], -1)
    e_t = edges if tri is None else torch.cat([edges, tri], -1)
    dec = _decode(model.decoders, h_t, e_t, graph, state.src_h, ctx.src_mask, ctx.tgt_mask, ctx.tgt_s, hard)
    if model.cfg.hint_positions == "procrustes":
        moved = fitted_positions(dec.values["corr"], ctx.src_s, ctx.tgt_s, ctx.src_mask, ctx.tgt_mask,
                                 model.cfg.direction)
        p_move = dec.prob("phase")[:, 1, None, None]
        dec.values["src_h"] = p_move * moved + (1 - p_move) * state.src_h
    return new_hidden, dec
