"""NAR-*ICP as bench methods: one base class, the variants are configs.

``naricp_p2pv1`` (P2P-ICP, hints ``P2``: the phase-2 output per iteration),
``naricp_p2pv2`` (P2P-ICP, ``P12``: both phases), ``naricp_p2l`` (point-to-plane,
``P12``), ``naricp_gicp`` (GICP, ``P12``), each also ``*_plus`` (the ground-truth step
``T+1``), and ``nar_clrs`` (the same model run for as many processor steps as the
teacher's trajectory on that pair is long, without learned termination: "last").

One class, :class:`NARICP`, serves every variant: each variant is a config file
(``bench/conf/method/<name>.yaml``) that sets ``algorithm``, ``hints``, ``plus`` and
``termination`` on top of the shared ``bench/conf/base/naricp.yaml``.

``fit`` is :class:`bench.methods.learned.LearnedMethod`'s; the hooks here compute the
teacher's trajectories (``bench.icp.trajectories_for``, cached) before the model is
built, and train the model against them. ``register`` rolls the model
out, then recovers ``T_tgt_src`` by SVD (``bench.geometry.procrustes``) between the
input source and the predicted moved source (weighted by the pointer's confidence when
the final positions are decoded as a pointer over the target nodes, ``out_positions``).
"""
from __future__ import annotations

from dataclasses import asdict, fields
from pathlib import Path
from typing import Any, Mapping

import torch

from ...api import FitContext, PairBatch, Registration
from ...geometry import ROBUST_KERNELS, procrustes, robust_procrustes
from ...icp.hints import steps_per_iteration
from ..learned import TRAIN_KEYS, LearnedMethod
from .compat import upgrade_state_dict
from .model import NARConfig, NARModel

#: read-outs besides the robust kernels (``readout``)
READOUTS = ("procrustes", "correspondences")


def correspondence_fit(batch: PairBatch, adj: torch.Tensor, direction: str) -> tuple[torch.Tensor, torch.Tensor]:
    """The transform read off the final correspondences ``adj (B, N, M)`` alone: each real query (every target for
    ``tgt_to_src``, else every source) paired with its most likely counterpart, then the SVD fit of the sources onto
    the targets (CLRS's read-out of a pointer output, issue 25's shared read-out)."""
    sm, tm = batch.masks()
    src, tgt = torch.nan_to_num(batch.src), torch.nan_to_num(batch.tgt)
    a = torch.nan_to_num(adj.to(src.dtype))
    if direction == "tgt_to_src":  # each target's source
        j = a.masked_fill(~sm[:, :, None], -1.0).argmax(1)  # (B, M)
        picked = torch.gather(src, 1, j[..., None].expand(-1, -1, 3))
        return procrustes(picked, tgt, tm.to(src.dtype))
    j = a.masked_fill(~tm[:, None, :], -1.0).argmax(2)  # (B, N): each source's target
    picked = torch.gather(tgt, 1, j[..., None].expand(-1, -1, 3))
    return procrustes(src, picked, sm.to(src.dtype))

Tensor = torch.Tensor

_MODEL_KEYS = {f.name for f in fields(NARConfig)} - {"feat_dim", "plus", "direction", "max_iterations"}


class NARICP(LearnedMethod):
    """A NAR-*ICP model. Constructor keys (``bench/conf/base/naricp.yaml`` and the variant files):

    teacher: ``algorithm``, ``hints``, ``max_iterations``, ``tolerance``, ``direction``,
    ``k_normals``, ``p2l_stability`` (point-to-plane's point-to-point fallback on unstable
    clouds), ``max_correspondence_distance`` (the teacher's cut-off), ``gicp_epsilon``
    (:class:`bench.icp.TeacherConfig`; the last three enter the teacher's config only when
    set, so the hints and their cache keys stay as they were without them); model: ``hidden``, ``processor``, ``triplet_fts``, ``heads``,
    ``use_ln``, ``aggregation``, ``graph``, ``use_pos``, ``adj_decoder``, ``residual_positions``, ``alpha``,
    ``stop_loss``, ``descriptor_k``, ``descriptor_edges``, ``out_positions``, ``grad_checkpoint``,
    ``output_weight``; ``use_features`` (encode ``PairBatch.src_feat``/``tgt_feat``);
    ``plus`` (ground-truth step), ``termination`` (learned stop; False = NAR-CLRS),
    ``max_steps`` (inference cap), ``teacher_forcing`` (P_T); ``readout`` (how the transform is read off the
    final positions: ``procrustes``, the paper's weighted SVD, or a robust kernel of
    :data:`bench.geometry.ROBUST_KERNELS` with scale ``readout_sigma_m`` metres, so that source nodes the
    model moved onto no counterpart do not pull the fit; or ``correspondences``: the SVD fit of each query's most
    likely counterpart under the final correspondences, CLRS's read-out and issue 25's shared one;
    inference only, :attr:`inference_keys`, as ``termination`` is); training: the keys of
    :class:`bench.train.TrainConfig` (``steps``, ``batch_size``, ``lr``, ``grad_clip``,
    ``val_every``, ``checkpoint_every``, ``log_every``, ...)."""

    name = "naricp"
    #: keys that change only inference: a model trained with any value serves them all (bench.runner.models);
    #: ``termination`` is read by :meth:`register` only (the stop head trains either way)
    inference_keys = ("readout", "readout_sigma_m", "termination")
    prepares = "fixed node count (the dataset's padding/masking); coordinates min-max scaled per pair"
    teacher = "p2p_icp"

    def __init__(self, algorithm: str = "p2p_icp", hints: str = "P12", max_iterations: int = 15,
                 tolerance: float = 1e-10, direction: str = "tgt_to_src", k_normals: int = 20,
                 plus: bool = False, termination: bool = True, p2l_stability: float | None = None,
                 max_correspondence_distance: float | None = None, gicp_epsilon: float | None = None,
                 max_steps: int | None = None, readout: str = "procrustes", readout_sigma_m: float = 1.0,
                 use_features: bool = False, teacher_forcing: float = 0.1, traj_batch_size: int = 256, **kw: Any):
        train = {k: kw.pop(k) for k in list(kw) if k in TRAIN_KEYS}
        unknown = set(kw) - _MODEL_KEYS
        if unknown:
            raise TypeError(f"unknown config key(s) {sorted(unknown)}")
        super().__init__(use_features=use_features, **train)
        self.teacher = algorithm  # the teacher's registered method has the algorithm's name
        self.teacher_cfg = dict(algorithm=algorithm, hints=hints, max_iterations=int(max_iterations),
                                tolerance=float(tolerance), direction=direction, k_normals=int(k_normals))
        if p2l_stability is not None:  # only then: the teacher's config (and trajectory cache key) as before
            self.teacher_cfg["p2l_stability"] = float(p2l_stability)
        if max_correspondence_distance is not None:
            self.teacher_cfg["max_correspondence_distance"] = float(max_correspondence_distance)
        if gicp_epsilon is not None:
            self.teacher_cfg["gicp_epsilon"] = float(gicp_epsilon)
        if readout not in READOUTS and readout not in ROBUST_KERNELS:
            raise ValueError(f"{self.name}: readout must be one of {', '.join((*READOUTS, *ROBUST_KERNELS))}, "
                             f"got {readout!r}")
        if not (0 < float(readout_sigma_m) < float("inf")):
            raise ValueError(f"{self.name}: readout_sigma_m must be a positive number of metres, got {readout_sigma_m!r}")
        self.readout, self.readout_sigma_m = str(readout), float(readout_sigma_m)
        self.plus, self.termination = bool(plus), bool(termination)
        # the inference cap: the longest trajectory the teacher can record (bench.icp.hints; P1I's sub-steps are
        # the teacher's p1i_chunks, so P1I is 4 steps an iteration at the default, not 5 as this cap once read)
        per_iteration = steps_per_iteration(hints, self.teacher_config().p1i_chunks)
        self.max_steps = int(max_steps) if max_steps else per_iteration * int(max_iterations) + 1
        self.teacher_forcing = float(teacher_forcing)
        self.traj_batch_size = int(traj_batch_size)
        self.model_kw = dict(kw)
        self.hparams = {"teacher": self.teacher_cfg, "model": self.model_kw, "plus": self.plus,
                        "teacher_forcing": self.teacher_forcing}
        self._traj = self._val_traj = None

    def teacher_config(self, gt: bool = False):
        from ...icp import TeacherConfig

        return TeacherConfig(**self.teacher_cfg, gt_optimisation=gt)

    # ----------------------------------------------------------------- the base's hooks
    def model_args(self, train) -> dict[str, Any]:
        return asdict(NARConfig(**self.model_kw, feat_dim=self.feature_dim(train), plus=self.plus,
                                direction=self.teacher_cfg["direction"],
                                max_iterations=self.teacher_cfg["max_iterations"]))

    def make_model(self, args: Mapping[str, Any]) -> NARModel:
        return NARModel(NARConfig(**args))

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if "nar_config" in state:  # model.pt files written before the learned-method base
            state = {"model": state["model"], "model_args": state["nar_config"]}
        if "graph" not in state["model_args"]:  # written before the graph option: the bipartite graph
            state = {**state, "model_args": {**state["model_args"], "graph": "bipartite"}}
        state = {**state, "model": upgrade_state_dict(state["model"])}  # names before the probe spec table
        super().load_state_dict(state)

    def prepare(self, train, val, ctx: FitContext) -> None:
        """The teacher's trajectories on both splits (cached beside the checkpoints)."""
        from ...icp import trajectories_for

        cache_dir = ctx.cache_dir or (str(Path(ctx.checkpoint_dir).parent) if ctx.checkpoint_dir else None)
        tcfg = self.teacher_config(gt=False)
        self._traj = trajectories_for(train, tcfg, cache_dir, self.traj_batch_size, ctx.progress)
        self._val_traj = (trajectories_for(val, tcfg, cache_dir, self.traj_batch_size, ctx.progress)
                          if val is not None else None)

    def training_item(self, train, index: Tensor):
        from ...icp.trajectory import trim_steps

        return self.batch_of(train, index), trim_steps(self._traj.subset(index)).to_dict()

    def loss(self, module, item, gen):
        from ...icp import Trajectory

        batch, tr = item
        tr = Trajectory.from_dict({k: (v.to(self.device) if isinstance(v, Tensor) else v) for k, v in tr.items()})
        return module.training_loss(batch, tr, self.teacher_forcing, gen)

    @torch.no_grad()
    def validate(self, model, val) -> dict[str, float]:
        """Validation loss (no teacher forcing) and MSE of the final moved source
        against the teacher's (``mse_t``, scaled units) and the ground truth (``mse_gt``, m^2)."""
        from ...geometry import apply_transform
        from ...icp import Trajectory
        from ...icp.trajectory import trim_steps

        val_traj = self._val_traj
        if val is None or val_traj is None:
            return {}
        losses, mse_t, mse_gt = [], [], []
        for s in range(0, len(val), 32):
            idx = torch.arange(s, min(len(val), s + 32))
            b = self.batch_of(val, idx)
            tr = trim_steps(val_traj.subset(idx))
            tr = Trajectory.from_dict({k: (v.to(self.device) if isinstance(v, Tensor) else v)
                                       for k, v in tr.to_dict().items()})
            loss, _ = model.training_loss(b, tr, 0.0, None)
            losses.append(float(loss))
            r = model.rollout(b, self.max_steps)
            m = b.masks()[0][..., None]
            mse_t.append(float(((r["src_final"] - tr.src_final).square() * m).sum() / (3 * m.sum())))
            gt = apply_transform(b.T_gt, b.src)
            mse_gt.append(float(((r["src_final"] - gt).square() * m).sum() / (3 * m.sum())))
        return {"loss": sum(losses) / len(losses), "mse_teacher_m2": sum(mse_t) / len(mse_t),
                "mse_gt_m2": sum(mse_gt) / len(mse_gt)}

    # ----------------------------------------------------------------- inference
    def _teacher_steps(self, batch: PairBatch) -> tuple[Tensor, Tensor]:
        """NAR-CLRS: hint-predicting steps per pair (teacher trajectory length - 1) and
        which pairs the teacher could run at all."""
        from ...icp import batch_problems, run_icp

        B = batch.batch_size
        bad = {i for i, _ in batch_problems(batch)}
        good = [i for i in range(B) if i not in bad]
        n = torch.full((B,), self.max_steps, dtype=torch.long)
        if good:
            tr = run_icp(batch.select(good), self.teacher_config(False))
            n[torch.tensor(good)] = (tr.lengths.cpu() - 1).clamp_min(1)
        ok = torch.ones(B, dtype=torch.bool)
        ok[list(bad)] = False
        return n, ok

    @torch.no_grad()
    def register(self, batch: PairBatch) -> Registration:
        
        model = self.require_model()
        model.eval()
        batch = self.prepare_batch(batch)
        teacher_ok = torch.ones(batch.batch_size, dtype=torch.bool)
        n_steps = None
        if not self.termination:
            n_steps, teacher_ok = self._teacher_steps(batch)
        r = model.rollout(batch, self.max_steps, n_steps)
        sm, _ = batch.masks()
        src_final = r["src_final"]
        finite = torch.isfinite(src_final).all(-1).all(-1)
        finite &= torch.isfinite(batch.src).all(-1).all(-1) & torch.isfinite(batch.tgt).all(-1).all(-1)
        w = r["weights"] * sm.to(src_final.dtype)
        src0, src1, w = torch.nan_to_num(batch.src), torch.nan_to_num(src_final), torch.nan_to_num(w)
        if self.readout == "procrustes":
            T, ok = procrustes(src0, src1, w)
        elif self.readout == "correspondences":
            T, ok = correspondence_fit(batch, r["adj"], self.teacher_cfg["direction"])
        else:
            T, ok = robust_procrustes(src0, src1, w, sigma=self.readout_sigma_m, kernel=self.readout)
        T = torch.where(finite[:, None, None], T, torch.eye(4, dtype=T.dtype, device=T.device).expand_as(T))
        (trace, corr_trace), trace_steps = self._trace(r, ("trace", "corr_trace"))
        ok = ok & finite & teacher_ok.to(ok.device)
        return Registration(
            T_tgt_src=T, ok=ok, src_final=src_final, adj=r["adj"], steps=r["steps"], trace=trace,
            trace_steps=trace_steps, corr_trace=corr_trace,
            info={"trace_steps": trace_steps, "hint_steps": r["hint_steps"], "stop_prob": r["stop_prob"],
                  "weights": w},
        )

    def _trace(self, r: dict[str, Tensor], names: tuple[str, ...]) -> tuple[tuple[Tensor, ...], Tensor]:
        """The rollout's per-step ``names`` (``trace``: the predicted moved source ``(B, S, N, 3)``;
        ``corr_trace``: the correspondences ``(B, S, M)``) at each transform-phase step (every step for
        ``P2``), up to the terminal step, padded by repeating the last entry, and the valid counts ``(B,)``."""
        ph, hs = r["phase"], r["hint_steps"]
        B, S = ph.shape
        within = torch.arange(S, device=ph.device)[None] < hs[:, None]
        keep = within if self.teacher_cfg["hints"] in ("P2", "P1I") else within & (ph == 1)
        counts = keep.sum(1)
        T = max(1, int(counts.max()))
        outs = []
        for name in names:
            tr = r[name]
            out = tr.new_zeros(B, T, *tr.shape[2:])
            for b in range(B):
                sel = tr[b, keep[b]]
                if sel.shape[0] == 0:
                    sel = tr[b, :1]
                out[b, : sel.shape[0]] = sel
                out[b, sel.shape[0]:] = sel[-1]
            outs.append(out)
        return tuple(outs), counts

