"""NARModel: encode-process-decode over the hint sequence of an ICP teacher.

Step ``s`` reads the hint state ``s`` (step 0 is built from the inputs alone, the
same in training and inference: see :func:`graph.initial_state`) and decodes hint
``s + 1``, the stop flag included. For a teacher trajectory of ``L`` hint steps:

* steps ``0 .. L-2`` are trained against hints ``1 .. L-1``;
* the output decoders at the terminal step ``L-2`` are trained against the
  teacher's final outputs (moved source, correspondences);
* ``plus`` models run one more step ``L-1`` (the ground-truth step ``T+1``) whose
  output decoders are trained against the source moved by ``T_gt`` and ``adj_gt``.

Training feeds the model's own decoded hints back (detached, or with their gradients:
``hint_repred_mode``), except that with
probability ``P_T`` per pair and step the teacher's hint is fed instead (teacher
forcing). At inference every pair stops at its own first step whose stop
probability exceeds 0.5 (or after ``max_steps``), or after a given number of steps
(``NAR-CLRS``, "last"). The settings, the paper's, CLRS's and those beyond both, are
:class:`NARConfig`'s (``config.py``; issue 25's ablation of them: ``reports/learner.md``).

Here: the network (encoders, processor, decoders), one step and the rollout; the training
loss over a teacher's sequence is :class:`.training.TrainingLoss` (mixed in); models saved
before the probe spec table load through :func:`.compat.upgrade_state_dict`.
"""
from __future__ import annotations

import torch
from torch import nn

from ...api import PairBatch
from ...geometry import apply_transform, correspondences, procrustes
from .config import NARConfig
from .decoders import Decoders
from .encoders import Encoders
from .graph import HintState, Scale, _Ctx, initial_state, shape_descriptor
from .processors import make_processor
from .training import TrainingLoss

Tensor = torch.Tensor


def fitted_positions(prob: Tensor, src_s: Tensor, tgt_s: Tensor, src_mask: Tensor, tgt_mask: Tensor,
                     direction: str) -> Tensor:
    """The source moved by the rigid fit through soft correspondences ``prob (B, N, M)`` (each query's
    distribution over the reference nodes): every real query is paired with its expected partner and the
    weighted SVD fits ``src -> tgt`` on those pairs (one-hot ``prob`` is the P2P teacher's step)."""
    p = prob * (src_mask[:, :, None] & tgt_mask[:, None, :]).to(prob.dtype)
    if direction == "tgt_to_src":  # target j with the source point its pointer expects
        a, b, w = p.transpose(1, 2) @ src_s, tgt_s, p.sum(1)
    else:
        a, b, w = src_s, p @ tgt_s, p.sum(2)
    T, _ = procrustes(a, b, w)
    return apply_transform(T, src_s)


class NARModel(TrainingLoss, nn.Module):
    def __init__(self, cfg: NARConfig):
        super().__init__()
        self.cfg = cfg
        H = cfg.hidden
        if cfg.descriptor_edges and cfg.descriptor_k <= 0:
            raise ValueError("descriptor_edges needs descriptor_k > 0")
        if cfg.hint_repred_mode not in ("soft", "detach"):
            raise ValueError(f"hint_repred_mode must be 'soft' or 'detach', got {cfg.hint_repred_mode!r}")
        if cfg.adj_loss not in ("weighted_bce", "ce"):
            raise ValueError(f"adj_loss must be 'weighted_bce' or 'ce', got {cfg.adj_loss!r}")
        if int(cfg.msg_passing_steps) < 1:
            raise ValueError(f"msg_passing_steps must be >= 1, got {cfg.msg_passing_steps!r}")
        if cfg.hint_positions not in ("regressed", "procrustes"):
            raise ValueError(f"hint_positions must be 'regressed' or 'procrustes', got {cfg.hint_positions!r}")
        if cfg.hint_positions == "procrustes" and cfg.adj_decoder != "pointer":
            raise ValueError("hint_positions='procrustes' needs adj_decoder='pointer' (a distribution per query)")
        if cfg.pdist_unit not in ("span", "nn"):
            raise ValueError(f"pdist_unit must be 'span' or 'nn', got {cfg.pdist_unit!r}")
        if cfg.adj_loss == "ce" and cfg.adj_decoder != "pointer":
            raise ValueError("adj_loss='ce' needs adj_decoder='pointer' (a softmax over the sources per target)")
        if not cfg.use_coords and cfg.feat_dim <= 0:
            raise ValueError("use_coords=False needs node features (feat_dim > 0) to be the input nodes")
        self.encoders = Encoders(H, cfg.feat_dim, cfg.use_pos, cfg.descriptor_k, cfg.descriptor_edges, cfg.use_coords)
        self.processor = make_processor(cfg.processor, H, use_ln=cfg.use_ln, triplet_fts=cfg.triplet_fts,
                                        heads=cfg.heads, aggregation=cfg.aggregation, graph=cfg.graph)
        edge_dim = 2 * H if getattr(self.processor, "use_triplets", False) else H
        self.decoders = Decoders(H, edge_dim, cfg.adj_decoder, cfg.residual_positions, cfg.out_positions,
                                 cfg.pointer_head, cfg.direction)
        if cfg.zero_init_offsets and cfg.residual_positions:
            for lin in (self.decoders.heads["src_h"], self.decoders.heads["src_final"]):
                nn.init.zeros_(lin.weight)
                nn.init.zeros_(lin.bias)

    # ----------------------------------------------------------------- one step
    def _context(self, batch: PairBatch) -> _Ctx:
        scale = Scale.of(batch)
        sm, tm = batch.masks()
        src_s, tgt_s = scale.fwd(batch.src), scale.fwd(batch.tgt)
        desc = static_edges = None
        emask = sm[:, :, None] & tm[:, None, :]
        if self.cfg.descriptor_k > 0:
            d_src = shape_descriptor(batch.src, sm, self.cfg.descriptor_k, scale.span)
            d_tgt = shape_descriptor(batch.tgt, tm, self.cfg.descriptor_k, scale.span)
            desc = torch.cat([d_src, d_tgt], 1)
            if self.cfg.descriptor_edges:
                static_edges = self.encoders.descriptor_edges(d_src, d_tgt, emask)
        static = self.encoders.static_nodes(src_s, tgt_s, batch.src_feat, batch.tgt_feat, desc)
        pdist_scale = torch.ones_like(scale.span)
        if self.cfg.pdist_unit == "nn":
            _, d, _ = correspondences(batch.src, batch.tgt, sm, tm, self.cfg.direction)
            q = (tm if self.cfg.direction == "tgt_to_src" else sm).to(d.dtype)
            nn_mean = (d * q).sum(1) / q.sum(1).clamp_min(1)
            pdist_scale = scale.span / nn_mean.clamp_min(1e-6 * scale.span)
        return _Ctx(scale, src_s, tgt_s, static, static_edges, sm, tm, emask, pdist_scale)

    def _step(self, ctx: _Ctx, state: HintState, hidden: Tensor, hard: bool = False):
        nodes, edges, graph = self.encoders.step(ctx.static, state, ctx.tgt_s, ctx.emask, ctx.static_edges,
                                                 ctx.pdist_scale)
        new_hidden = hidden
        for _ in range(self.cfg.msg_passing_steps):  # CLRS's nb_msg_passing_steps: same inputs, hidden refined
            new_hidden, tri = self.processor(nodes, edges, graph, new_hidden, ctx.src_mask, ctx.tgt_mask, state.corr)
        h_t = torch.cat([nodes, hidden, new_hidden], -1)
        edge_blocks = (edges,) if tri is None else (edges, tri)  # e_t = [edges, tri], never concatenated
        dec = self.decoders(h_t, edge_blocks, graph, state.src_h, ctx.src_mask, ctx.tgt_mask, ctx.tgt_s, hard)
        if self.cfg.hint_positions == "procrustes":
            moved = fitted_positions(dec.values["corr"], ctx.src_s, ctx.tgt_s, ctx.src_mask, ctx.tgt_mask,
                                     self.cfg.direction)
            p_move = dec.prob("phase")[:, 1, None, None]
            dec.values["src_h"] = p_move * moved + (1 - p_move) * state.src_h
        return new_hidden, dec

    def _init_hidden(self, batch: PairBatch) -> Tensor:
        B, N, M = batch.batch_size, batch.src.shape[1], batch.tgt.shape[1]
        return batch.src.new_zeros(B, N + M, self.cfg.hidden)

    # ----------------------------------------------------------------- inference
    @torch.no_grad()
    def rollout(self, batch: PairBatch, max_steps: int = 30, n_steps: Tensor | None = None) -> dict[str, Tensor]:
        """Run the processor until each pair's stop flag fires (or ``max_steps``), or
        for exactly ``n_steps (B,)`` hint steps when given (no termination). A ``plus``
        model then runs one ground-truth step more.

        Returns (metres): ``src_final (B, N, 3)``, ``adj (B, N, M)`` probabilities,
        ``weights (B, N)`` of the final positions in the transform recovery (the pointer
        position decoder's confidence; 1 for the offset decoder, 0 on padding),
        ``steps (B,)`` processor steps taken, ``trace (B, S, N, 3)`` the predicted moved
        source after every step, ``corr_trace (B, S, M)`` each target's most likely source at every step, ``phase (B, S)`` its predicted phase, ``stop_prob (B, S)``,
        ``hint_steps (B,)`` the number of hint steps before the ground-truth step."""
        cfg = self.cfg
        ctx = self._context(batch)
        B, N, M = batch.batch_size, batch.src.shape[1], batch.tgt.shape[1]
        dev = batch.device
        state = initial_state(batch, ctx.scale, cfg.direction)
        hidden = self._init_hidden(batch)
        if n_steps is not None:
            n_steps = n_steps.to(dev).long().clamp_min(1)
            cap = int(n_steps.max())
        else:
            cap = max(1, int(max_steps))
        active = torch.ones(B, dtype=torch.bool, device=dev)
        pending = torch.zeros(B, dtype=torch.bool, device=dev)
        steps = torch.zeros(B, dtype=torch.long, device=dev)
        hint_steps = torch.zeros(B, dtype=torch.long, device=dev)
        src_out = batch.src.new_zeros(B, N, 3)
        adj_out = batch.src.new_zeros(B, N, M)
        w_out = batch.src.new_zeros(B, N)
        trace, corr_trace, phase, stop_p = [], [], [], []
        for s in range(cap + 1):
            hidden, dec = self._step(ctx, state, hidden, hard=True)
            out_src, out_prob, out_w = dec.values["src_final"], dec.values["corr_final"], dec.weights
            if cfg.plus and pending.any():
                src_out[pending] = out_src[pending]
                adj_out[pending] = out_prob[pending]
                w_out[pending] = out_w[pending]
                steps[pending] = s + 1
                pending = torch.zeros_like(pending)
            if not active.any():
                break
            trace.append(dec.values["src_h"])
            corr_trace.append(dec.values["corr"].argmax(1))  # each target's most likely source
            phase.append(dec.logits["phase"].argmax(-1))
            p = dec.prob("stop")[:, 1]
            stop_p.append(p)
            if n_steps is not None:
                fire = active & (n_steps == s + 1)
            else:
                fire = active & ((p > 0.5) | (s + 1 >= cap))
            hint_steps[fire] = s + 1
            if cfg.plus:
                pending = fire
            else:
                src_out[fire] = out_src[fire]
                adj_out[fire] = out_prob[fire]
                w_out[fire] = out_w[fire]
                steps[fire] = s + 1
            active = active & ~fire
            if not active.any() and not pending.any():
                break
            state = dec.state()
        tr = torch.stack(trace, 1)
        return {
            "src_final": ctx.scale.inv(src_out),
            "adj": adj_out,
            "weights": w_out,
            "steps": steps,
            "hint_steps": hint_steps,
            "trace": ctx.scale.inv(tr.reshape(B, -1, 3)).reshape(tr.shape),
            "corr_trace": torch.stack(corr_trace, 1),
            "phase": torch.stack(phase, 1),
            "stop_prob": torch.stack(stop_p, 1),
        }
