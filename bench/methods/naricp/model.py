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
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from ...api import PairBatch
from ...geometry import apply_transform, correspondences, procrustes
from ...icp.specs import HINTS, OUTPUTS
from .decoders import Decoded, Decoders
from .encoders import Encoders
from .graph import HintState, Scale, initial_state, shape_descriptor, teacher_state
from .losses import categorical_loss, mask_loss, pointer_loss, scalar_loss
from .config import NARConfig
from .processors import make_processor

Tensor = torch.Tensor


@dataclass
class _Ctx:
    scale: Scale
    src_s: Tensor
    tgt_s: Tensor
    static: Tensor
    static_edges: Tensor | None
    src_mask: Tensor
    tgt_mask: Tensor
    emask: Tensor
    pdist_scale: Tensor  # (B,): multiplies pdist in scaled units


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


#: parameter prefixes of models written before the probe spec table (one module per probe, each its own name)
_OLD_PREFIXES = {
    **{f"encoders.{old}.": f"encoders.probes.{new}." for old, new in (
        ("descriptor", "descriptor"), ("desc_edge", "descriptor_edges"), ("coords_in", "x"), ("node_type", "kind"),
        ("pos", "pos"), ("feat", "feat"), ("coords_h", "src_h"), ("adj", "corr"), ("dist", "dist"), ("pdist", "pdist"),
        ("error", "error"), ("iter", "iter"), ("phase", "phase"), ("stop", "stop"))},
    **{f"decoders.{old}.": f"decoders.heads.{new}." for old, new in (
        ("src", "src_h"), ("adj", "corr"), ("dist", "dist"), ("error", "error"), ("iter", "iter"), ("phase", "phase"),
        ("stop", "stop"), ("out_src", "src_final"), ("out_adj", "corr_final"))},
}


def upgrade_state_dict(state: dict[str, Tensor]) -> dict[str, Tensor]:
    """A model state dict written before the probe spec table, with today's parameter names (others as they are)."""
    out = {}
    for k, v in state.items():
        for old, new in _OLD_PREFIXES.items():
            if k.startswith(old):
                k = new + k[len(old):]
                break
        out[k] = v
    return out


class NARModel(nn.Module):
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
        self.encoders = Encoders(H, cfg.feat_dim, cfg.use_pos, cfg.descriptor_k, cfg.descriptor_edges)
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
        e_t = edges if tri is None else torch.cat([edges, tri], -1)
        dec = self.decoders(h_t, e_t, graph, state.src_h, ctx.src_mask, ctx.tgt_mask, ctx.tgt_s, hard)
        if self.cfg.hint_positions == "procrustes":
            moved = fitted_positions(dec.values["corr"], ctx.src_s, ctx.tgt_s, ctx.src_mask, ctx.tgt_mask,
                                     self.cfg.direction)
            p_move = dec.prob("phase")[:, 1, None, None]
            dec.values["src_h"] = p_move * moved + (1 - p_move) * state.src_h
        return new_hidden, dec

    def _init_hidden(self, batch: PairBatch) -> Tensor:
        B, N, M = batch.batch_size, batch.src.shape[1], batch.tgt.shape[1]
        return batch.src.new_zeros(B, N + M, self.cfg.hidden)

    # ----------------------------------------------------------------- training
    def training_loss(self, batch: PairBatch, traj, tf_prob: float = 0.0,
                      generator: torch.Generator | None = None) -> tuple[Tensor, dict[str, float]]:
        """Loss over the whole hint sequence of ``traj`` (the teacher's trajectory of
        exactly these pairs) plus the outputs, and the ground-truth step for ``plus``. Each probe's
        loss is dispatched on its spec's type (:meth:`_probe_loss`); metrics ``loss_<probe>``."""
        cfg = self.cfg
        ctx = self._context(batch)
        lengths = traj.lengths.to(batch.device).long().clamp_min(1)
        Hn = traj.num_steps
        S = max(1, int(lengths.max()) - 1) + (1 if cfg.plus else 0)
        state = initial_state(batch, ctx.scale, cfg.direction)
        hidden = self._init_hidden(batch)
        terms: dict[str, list[Tensor]] = {p.name: [] for p in HINTS}
        counts = []
        out_losses = []
        gt_losses = []
        targets = {"src_final": ctx.scale.fwd(traj.src_final), "corr_final": traj.adj_from_corr(traj.corr_final)}
        gt_targets = None
        if cfg.plus:
            if batch.T_gt is None:
                raise ValueError("a plus model needs T_gt in its training pairs")
            moved = apply_transform(batch.T_gt, batch.src)
            gt_adj = batch.adj_gt if batch.adj_gt is not None else correspondences(
                moved, batch.tgt, ctx.src_mask, ctx.tgt_mask, cfg.direction)[2]
            gt_targets = {"src_final": ctx.scale.fwd(moved), "corr_final": gt_adj}
        prev = None
        stop_p: list[Tensor] = []
        stop_y: list[Tensor] = []
        for s in range(S):
            if s > 0:
                teacher = teacher_state(traj, min(s, Hn - 1), ctx.scale, cfg.max_iterations)
                force = torch.rand(batch.batch_size, generator=generator) < tf_prob
                fed = prev if cfg.hint_repred_mode == "soft" else prev.detach()
                state = fed.where(force.to(batch.device), teacher)
            if cfg.grad_checkpoint and torch.is_grad_enabled():
                from torch.utils.checkpoint import checkpoint

                hidden, dec = checkpoint(lambda h, *st: self._step(ctx, HintState(*st), h), hidden,
                                         *(getattr(state, f) for f in HintState.__dataclass_fields__),
                                         use_reentrant=False)
            else:
                hidden, dec = self._step(ctx, state, hidden)
            prev = dec.state()
            valid = (s + 1) < lengths
            if valid.any() and s + 1 < Hn:
                y = teacher_state(traj, s + 1, ctx.scale, cfg.max_iterations)
                v = valid.to(hidden.dtype)
                for p in HINTS:
                    if p.name == "stop" and cfg.stop_loss == "mask":  # one mask loss over the sequence, below
                        stop_p.append(dec.prob("stop")[:, 1])
                        stop_y.append(y.stop[:, 1])
                        continue
                    terms[p.name].append(self._probe_loss(p, dec, getattr(y, p.name), ctx, valid) * v)
                counts.append(v)
            term = s == (lengths - 2).clamp_min(0)
            if term.any():
                lo = self._outputs_loss(dec, targets, ctx, term)
                out_losses.append(lo * term.to(lo.dtype))
            if cfg.plus:
                gstep = s == (lengths - 1)
                if gstep.any():
                    lg = self._outputs_loss(dec, gt_targets, ctx, gstep)
                    gt_losses.append(lg * gstep.to(lg.dtype))
        B = batch.batch_size
        n_valid = torch.stack(counts).sum() if counts else hidden.new_zeros(())
        metrics: dict[str, float] = {}
        hint_loss = hidden.new_zeros(())
        for k, v in terms.items():
            if k == "stop" and stop_p:  # the mask loss over every valid (step, pair) of the sequence at once
                valid = torch.stack(counts) > 0
                lk = mask_loss(torch.stack(stop_p)[None], torch.stack(stop_y)[None], valid[None])[0]
            elif v:
                lk = torch.stack(v).sum() / n_valid.clamp_min(1)
            else:
                continue
            hint_loss = hint_loss + lk
            metrics[f"loss_{k}"] = float(lk.detach())
        out_loss = torch.stack(out_losses).sum() / B if out_losses else hidden.new_zeros(())
        gt_loss = torch.stack(gt_losses).sum() / B if gt_losses else hidden.new_zeros(())
        loss = hint_loss + cfg.output_weight * (out_loss + gt_loss)
        metrics.update(loss=float(loss.detach()), loss_hints=float(hint_loss.detach()), loss_output=float(out_loss.detach()))
        if cfg.plus:
            metrics["loss_gt"] = float(gt_loss.detach())
        return loss, metrics

    def _probe_loss(self, p, dec: Decoded, target: Tensor, ctx: _Ctx, valid: Tensor) -> Tensor:
        """The loss of probe ``p`` per pair ``(B,)``, by its type and location: scalar ``alpha``-MSE over
        the real nodes or edges (``graph_alpha`` for graph scalars), the correspondence pointer's
        ``adj_loss``, cross entropy for categoricals."""
        cfg = self.cfg
        if p.type == "categorical":
            return categorical_loss(dec.logits[p.name], target)
        pred = dec.values[p.name]
        if p.type == "pointer":
            if cfg.adj_loss == "ce":
                return pointer_loss(dec.logits[p.name], target, ctx.src_mask, ctx.tgt_mask, cfg.direction)
            return mask_loss(pred, target, ctx.emask, valid)
        if p.location == "node":
            return scalar_loss(pred, target, ctx.src_mask[..., None], cfg.alpha)
        if p.location == "edge":
            return scalar_loss(pred, target, ctx.emask, cfg.alpha)
        g_alpha = cfg.alpha if cfg.graph_alpha is None else cfg.graph_alpha
        return g_alpha * (pred - target).square()

    def _outputs_loss(self, dec: Decoded, targets: dict[str, Tensor], ctx: _Ctx, valid: Tensor) -> Tensor:
        """The output probes' losses summed, per pair ``(B,)``."""
        out = None
        for p in OUTPUTS:
            lp = self._probe_loss(p, dec, targets[p.name], ctx, valid)
            out = lp if out is None else out + lp
        return out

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
        source after every step, ``phase (B, S)`` its predicted phase, ``stop_prob (B, S)``,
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
        trace, phase, stop_p = [], [], []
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
            "phase": torch.stack(phase, 1),
            "stop_prob": torch.stack(stop_p, 1),
        }
