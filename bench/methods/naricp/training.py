"""The training loss of a NAR-*ICP model over its teacher's hint sequence (the schedule: the
docstring of :mod:`bench.methods.naricp.model`): teacher forcing, one loss per probe dispatched on
its spec's type, the output and ground-truth steps."""
from __future__ import annotations

import torch

from ...api import PairBatch
from ...geometry import apply_transform, correspondences
from ...icp.specs import HINTS, OUTPUTS
from .decoders import Decoded
from .graph import HintState, _Ctx, initial_state, teacher_state
from .losses import categorical_loss, mask_loss, pointer_loss, scalar_loss

Tensor = torch.Tensor


class TrainingLoss:
    """The training half of :class:`bench.methods.naricp.model.NARModel`, mixed into it: uses the
    model's ``cfg``, ``_context``, ``_step`` and ``_init_hidden``."""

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
