"""NARModel: encode-process-decode over the hint sequence of an ICP teacher.

Step ``s`` reads the hint state ``s`` (step 0 is built from the inputs alone, the
same in training and inference: see :func:`graph.initial_state`) and decodes hint
``s + 1``, the stop flag included. For a teacher trajectory of ``L`` hint steps:

* steps ``0 .. L-2`` are trained against hints ``1 .. L-1``;
* the output decoders at the terminal step ``L-2`` are trained against the
  teacher's final outputs (moved source, correspondences);
* ``plus`` models run one more step ``L-1`` (the ground-truth step ``T+1``) whose
  output decoders are trained against the source moved by ``T_gt`` and ``adj_gt``.

Training feeds the model's own (detached) decoded hints back, except that with
probability ``P_T`` per pair and step the teacher's hint is fed instead (teacher
forcing). At inference every pair stops at its own first step whose stop
probability exceeds 0.5 (or after ``max_steps``), or after a given number of steps
(``NAR-CLRS``, "last").
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

from ...api import PairBatch
from ...geometry import apply_transform, correspondences
from .decoders import Decoders
from .encoders import Encoders
from .graph import HintState, Scale, initial_state, shape_descriptor, teacher_state
from .losses import categorical_loss, mask_loss, scalar_loss
from .processors import make_processor

Tensor = torch.Tensor


@dataclass(frozen=True)
class NARConfig:
    hidden: int = 64
    processor: str = "triplet_mpnn"
    triplet_fts: int = 8
    #: node-message reduction of the MPNN processors: "max" (CLRS, the paper) or "mean" (ablation)
    aggregation: str = "max"
    #: the processor's graph: "full" (CLRS's: every node receives from every node, itself included;
    #: triplets over all nodes) or "bipartite" (messages only across the clouds: a departure, the
    #: behaviour before this option). See processors.py
    graph: str = "full"
    use_ln: bool = True
    heads: int = 1
    feat_dim: int = 0
    use_pos: bool = True
    adj_decoder: str = "pointer"
    residual_positions: bool = True
    alpha: float = 1.0
    direction: str = "tgt_to_src"
    max_iterations: int = 15
    plus: bool = False
    #: > 0: add rotation-invariant shape descriptors (centroid + k-NN distances) as input node probes
    descriptor_k: int = 0
    #: with ``descriptor_k > 0``: add the per-dimension differences ``|d_i - d_j|`` of the two
    #: end nodes' shape descriptors as a static edge input probe (not in the paper)
    descriptor_edges: bool = False
    #: how the output decoders place the final moved source: "offset" (a regressed offset to the
    #: current moved source, like every hint step) or "pointer" (each source node's softmax over the
    #: target nodes with the final correspondences' logits, times the target positions: the moved
    #: source is read off the predicted final correspondences; not in the paper)
    out_positions: str = "offset"
    #: recompute each step's activations in backward (torch.utils.checkpoint): peak memory of one
    #: step instead of all of them, for large graphs; same numbers
    grad_checkpoint: bool = False
    #: stop-flag loss: "mask" (weighted BCE with the sequence's w_pos: the paper's termination
    #: paragraph, "a separate mask probe") or "categorical" (plain CE, the probe table)
    stop_loss: str = "mask"
    #: weight of the output (and ground-truth step) losses relative to the hint losses
    output_weight: float = 1.0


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


class NARModel(nn.Module):
    def __init__(self, cfg: NARConfig):
        super().__init__()
        self.cfg = cfg
        H = cfg.hidden
        if cfg.descriptor_edges and cfg.descriptor_k <= 0:
            raise ValueError("descriptor_edges needs descriptor_k > 0")
        self.encoders = Encoders(H, cfg.feat_dim, cfg.use_pos, cfg.descriptor_k, cfg.descriptor_edges)
        self.processor = make_processor(cfg.processor, H, use_ln=cfg.use_ln, triplet_fts=cfg.triplet_fts,
                                        heads=cfg.heads, aggregation=cfg.aggregation, graph=cfg.graph)
        edge_dim = 2 * H if getattr(self.processor, "use_triplets", False) else H
        self.decoders = Decoders(H, edge_dim, cfg.adj_decoder, cfg.residual_positions, cfg.out_positions)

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
        return _Ctx(scale, src_s, tgt_s, static, static_edges, sm, tm, emask)

    def _step(self, ctx: _Ctx, state: HintState, hidden: Tensor, hard: bool = False):
        nodes, edges, graph = self.encoders.step(ctx.static, state, ctx.tgt_s, ctx.emask, ctx.static_edges)
        new_hidden, tri = self.processor(nodes, edges, graph, hidden, ctx.src_mask, ctx.tgt_mask, state.adj)
        h_t = torch.cat([nodes, hidden, new_hidden], -1)
        e_t = edges if tri is None else torch.cat([edges, tri], -1)
        dec, out_src, _, out_prob, out_w = self.decoders(h_t, e_t, graph, state.src_h, ctx.src_mask, ctx.tgt_mask,
                                                         ctx.tgt_s, hard)
        return new_hidden, dec, out_src, out_prob, out_w

    def _init_hidden(self, batch: PairBatch) -> Tensor:
        B, N, M = batch.batch_size, batch.src.shape[1], batch.tgt.shape[1]
        return batch.src.new_zeros(B, N + M, self.cfg.hidden)

    # ----------------------------------------------------------------- training
    def training_loss(self, batch: PairBatch, traj, tf_prob: float = 0.0,
                      generator: torch.Generator | None = None) -> tuple[Tensor, dict[str, float]]:
        """Loss over the whole hint sequence of ``traj`` (the teacher's trajectory of
        exactly these pairs) plus the outputs, and the ground-truth step for ``plus``."""
        cfg = self.cfg
        ctx = self._context(batch)
        lengths = traj.lengths.to(batch.device).long().clamp_min(1)
        Hn = traj.num_steps
        S = max(1, int(lengths.max()) - 1) + (1 if cfg.plus else 0)
        state = initial_state(batch, ctx.scale, cfg.direction)
        hidden = self._init_hidden(batch)
        terms = {k: [] for k in ("src", "adj", "dist", "error", "iter", "phase", "stop")}
        counts = []
        out_losses = []
        gt_losses = []
        t_src = ctx.scale.fwd(traj.src_final)
        t_adj = traj.adj_from_corr(traj.corr_final)
        gt_src = gt_adj = None
        if cfg.plus:
            if batch.T_gt is None:
                raise ValueError("a plus model needs T_gt in its training pairs")
            moved = apply_transform(batch.T_gt, batch.src)
            gt_src = ctx.scale.fwd(moved)
            if batch.adj_gt is not None:
                gt_adj = batch.adj_gt
            else:
                gt_adj = correspondences(moved, batch.tgt, ctx.src_mask, ctx.tgt_mask, cfg.direction)[2]
        node_mask = ctx.src_mask[..., None]
        prev = None
        stop_p: list[Tensor] = []
        stop_y: list[Tensor] = []
        for s in range(S):
            if s > 0:
                teacher = teacher_state(traj, min(s, Hn - 1), ctx.scale, cfg.max_iterations)
                force = torch.rand(batch.batch_size, generator=generator) < tf_prob
                state = prev.detach().where(force.to(batch.device), teacher)
            if cfg.grad_checkpoint and torch.is_grad_enabled():
                from torch.utils.checkpoint import checkpoint

                hidden, dec, out_src, out_prob, _ = checkpoint(
                    lambda h, *st: self._step(ctx, HintState(*st), h), hidden,
                    *(getattr(state, f) for f in HintState.__dataclass_fields__), use_reentrant=False)
            else:
                hidden, dec, out_src, out_prob, _ = self._step(ctx, state, hidden)
            prev = dec.as_state()
            valid = (s + 1) < lengths
            if valid.any() and s + 1 < Hn:
                y = teacher_state(traj, s + 1, ctx.scale, cfg.max_iterations)
                v = valid.to(hidden.dtype)
                terms["src"].append(scalar_loss(dec.src, y.src_h, node_mask, cfg.alpha) * v)
                terms["adj"].append(mask_loss(dec.adj_prob, y.adj, ctx.emask, valid) * v)
                terms["dist"].append(scalar_loss(dec.dist, y.dist, ctx.emask, cfg.alpha) * v)
                terms["error"].append(cfg.alpha * (dec.error - y.error).square() * v)
                terms["iter"].append(cfg.alpha * (dec.iter - y.iter).square() * v)
                terms["phase"].append(categorical_loss(dec.phase_logits, y.phase) * v)
                if cfg.stop_loss == "categorical":
                    terms["stop"].append(categorical_loss(dec.stop_logits, y.stop) * v)
                else:
                    stop_p.append(torch.softmax(dec.stop_logits, -1)[:, 1])
                    stop_y.append(y.stop[:, 1])
                counts.append(v)
            term = s == (lengths - 2).clamp_min(0)
            if term.any():
                lo = (scalar_loss(out_src, t_src, node_mask, cfg.alpha)
                      + mask_loss(out_prob, t_adj, ctx.emask, term))
                out_losses.append(lo * term.to(lo.dtype))
            if cfg.plus:
                gstep = s == (lengths - 1)
                if gstep.any():
                    lg = (scalar_loss(out_src, gt_src, node_mask, cfg.alpha)
                          + mask_loss(out_prob, gt_adj, ctx.emask, gstep))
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
            hidden, dec, out_src, out_prob, out_w = self._step(ctx, state, hidden, hard=True)
            if cfg.plus and pending.any():
                src_out[pending] = out_src[pending]
                adj_out[pending] = out_prob[pending]
                w_out[pending] = out_w[pending]
                steps[pending] = s + 1
                pending = torch.zeros_like(pending)
            if not active.any():
                break
            trace.append(dec.src)
            phase.append(dec.phase_logits.argmax(-1))
            p = torch.softmax(dec.stop_logits, -1)[:, 1]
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
            state = dec.as_state()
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

    def config_dict(self) -> dict:
        return asdict(self.cfg)
