"""NAR-*ICP as bench methods: one base class, the variants are configs.

``naricp_p2pv1`` (P2P-ICP, hints ``P2``: the phase-2 output per iteration),
``naricp_p2pv2`` (P2P-ICP, ``P12``: both phases), ``naricp_p2l`` (point-to-plane,
``P12``), ``naricp_gicp`` (GICP, ``P12``), each also ``*_plus`` (the ground-truth step
``T+1``), and ``nar_clrs`` (the same model run for as many processor steps as the
teacher's trajectory on that pair is long, without learned termination: "last").

``fit`` computes the teacher's trajectories itself (``bench.icp.trajectories_for``,
cached) and trains with :func:`bench.train.train`. ``register`` rolls the model
out, then recovers ``T_tgt_src`` by SVD (``bench.geometry.procrustes``) between the
input source and the predicted moved source (weighted by the pointer's confidence when
the final positions are decoded as a pointer over the target nodes, ``out_positions``).
"""
from __future__ import annotations

from dataclasses import asdict, fields
from pathlib import Path
from typing import Any, Mapping

import torch

from ...api import PairBatch, Registration, Trainable
from ...cache import config_hash
from ...geometry import procrustes
from .model import NARConfig, NARModel

Tensor = torch.Tensor

TEACHER_METHOD = {"p2p_icp": "p2p_icp", "p2l_icp": "p2l_icp", "g_icp": "g_icp"}
_MODEL_KEYS = {f.name for f in fields(NARConfig)} - {"feat_dim", "plus", "direction", "max_iterations"}


class NARICP(Trainable):
    """A NAR-*ICP model. Constructor keys (``bench/conf/method/<name>.yaml``):

    teacher: ``algorithm``, ``hints``, ``max_iterations``, ``tolerance``, ``direction``,
    ``k_normals``; model: ``hidden``, ``processor``, ``triplet_fts``, ``heads``,
    ``use_ln``, ``aggregation``, ``use_pos``, ``adj_decoder``, ``residual_positions``, ``alpha``,
    ``stop_loss``, ``descriptor_k``, ``descriptor_edges``, ``out_positions``, ``grad_checkpoint``, ``output_weight``, ``use_features`` (encode ``PairBatch.src_feat``/``tgt_feat``);
    ``plus`` (ground-truth step), ``termination`` (learned stop; False = NAR-CLRS),
    ``max_steps`` (inference cap); training: ``steps``, ``batch_size``, ``lr``,
    ``teacher_forcing`` (P_T), ``grad_clip``, ``val_every``, ``checkpoint_every``, ``log_every``
    (training losses go to ``log`` every that many steps)."""

    name = "naricp"
    kind = "learned"
    prepares = "fixed node count (the dataset's padding/masking); coordinates min-max scaled per pair"
    teacher = "p2p_icp"

    def __init__(self, algorithm: str = "p2p_icp", hints: str = "P12", max_iterations: int = 15,
                 tolerance: float = 1e-10, direction: str = "tgt_to_src", k_normals: int = 20,
                 plus: bool = False, termination: bool = True, max_steps: int | None = None,
                 use_features: bool = False, steps: int = 1000, batch_size: int = 8, lr: float = 1e-3,
                 teacher_forcing: float = 0.1, grad_clip: float = 1.0, val_every: int = 100,
                 checkpoint_every: int = 100, log_every: int = 10, traj_batch_size: int = 256, **model: Any):
        unknown = set(model) - _MODEL_KEYS
        if unknown:
            raise TypeError(f"unknown config key(s) {sorted(unknown)}")
        self.teacher = TEACHER_METHOD.get(algorithm, algorithm)
        self.teacher_cfg = dict(algorithm=algorithm, hints=hints, max_iterations=int(max_iterations),
                                tolerance=float(tolerance), direction=direction, k_normals=int(k_normals))
        self.plus, self.termination = bool(plus), bool(termination)
        steps_per_iter = {"P2": 1, "P12": 2, "P1I": 5, "P1I2": 6}.get(hints, 2)
        self.max_steps = int(max_steps) if max_steps else steps_per_iter * int(max_iterations) + 1
        self.use_features = bool(use_features)
        self.train_cfg = dict(steps=int(steps), batch_size=int(batch_size), lr=float(lr),
                              teacher_forcing=float(teacher_forcing), grad_clip=float(grad_clip),
                              val_every=int(val_every), checkpoint_every=int(checkpoint_every),
                              log_every=int(log_every))
        self.traj_batch_size = int(traj_batch_size)
        self.model_kw = dict(model)
        self.model: NARModel | None = None
        self.device = torch.device("cpu")

    # ----------------------------------------------------------------- plumbing
    def _build(self, feat_dim: int) -> NARModel:
        cfg = NARConfig(**self.model_kw, feat_dim=feat_dim, plus=self.plus,
                        direction=self.teacher_cfg["direction"], max_iterations=self.teacher_cfg["max_iterations"])
        self.model = NARModel(cfg).to(self.device)
        return self.model

    def teacher_config(self, gt: bool = False):
        from ...icp import TeacherConfig

        return TeacherConfig(**self.teacher_cfg, gt_optimisation=gt)

    def config_key(self) -> str:
        return config_hash({"teacher": self.teacher_cfg, "model": self.model_kw, "plus": self.plus,
                            "train": {k: v for k, v in self.train_cfg.items() if k != "log_every"},
                            "features": self.use_features})

    def num_parameters(self) -> int:
        return 0 if self.model is None else sum(p.numel() for p in self.model.parameters())

    def to(self, device) -> "NARICP":
        self.device = torch.device(device)
        if self.model is not None:
            self.model.to(self.device)
        return self

    def state_dict(self) -> dict[str, Any]:
        if self.model is None:
            raise RuntimeError(f"{self.name}: no model yet (fit or load_state_dict first)")
        return {"model": self.model.state_dict(), "nar_config": asdict(self.model.cfg)}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        cfg = dict(state["nar_config"])
        self.model = NARModel(NARConfig(**cfg)).to(self.device)
        self.model.load_state_dict(state["model"])
        self.model.eval()

    def _batch(self, pairs, index: Tensor | slice) -> PairBatch:
        b = pairs.batch(index)
        if not self.use_features:
            b = b.replace(src_feat=None, tgt_feat=None)
        return b.to(self.device)

    # ----------------------------------------------------------------- training
    def fit(self, train, val, cfg: Mapping[str, Any], log=None, checkpoint_dir: str | None = None) -> dict[str, float]:
        from ...icp import trajectories_for
        from ...train import TrainConfig, sample_indices, train as run_train

        seed = int(cfg.get("seed", 0))
        progress = bool(cfg.get("progress", True))
        if "device" in cfg:
            self.to(cfg["device"])
        cache_dir = cfg.get("cache_dir") or (str(Path(checkpoint_dir).parent) if checkpoint_dir else None)
        tcfg = self.teacher_config(gt=False)
        traj = trajectories_for(train, tcfg, cache_dir, self.traj_batch_size, progress)
        val_traj = trajectories_for(val, tcfg, cache_dir, self.traj_batch_size, progress) if val is not None else None
        feat_dim = int(train.src_feat.shape[-1]) if (self.use_features and train.src_feat is not None) else 0
        torch.manual_seed(seed)
        model = self._build(feat_dim)
        tc = self.train_cfg
        bs = tc["batch_size"]
        from ...icp.store import trim_steps

        def batch_for_step(step: int):
            idx = sample_indices(len(train), bs, seed, step)
            return self._batch(train, idx), trim_steps(traj.subset(idx)).to_dict()

        pt = tc["teacher_forcing"]

        def loss_fn(module, item, gen):
            from ...icp import Trajectory

            batch, tr = item
            tr = Trajectory.from_dict({k: (v.to(self.device) if isinstance(v, Tensor) else v) for k, v in tr.items()})
            return module.training_loss(batch, tr, pt, gen)

        def val_fn(module):
            if val_traj is None:
                return {}
            return self.validate(val, val_traj)

        key = self.config_key() + f"-s{seed}"
        out = run_train(model, loss_fn, batch_for_step, val_fn,
                        TrainConfig(steps=tc["steps"], lr=tc["lr"], grad_clip=tc["grad_clip"],
                                    val_every=tc["val_every"], checkpoint_every=tc["checkpoint_every"],
                                    log_every=tc["log_every"], seed=seed, progress=progress, key=key),
                        log, checkpoint_dir)
        model.eval()
        return out

    @torch.no_grad()
    def validate(self, val, val_traj) -> dict[str, float]:
        """Validation loss (no teacher forcing) and MSE of the final moved source
        against the teacher's (``mse_t``, scaled units) and the ground truth (``mse_gt``, m^2)."""
        from ...geometry import apply_transform
        from ...icp import Trajectory
        from ...icp.store import trim_steps

        assert self.model is not None
        losses, mse_t, mse_gt = [], [], []
        for s in range(0, len(val), 32):
            idx = torch.arange(s, min(len(val), s + 32))
            b = self._batch(val, idx)
            tr = trim_steps(val_traj.subset(idx))
            tr = Trajectory.from_dict({k: (v.to(self.device) if isinstance(v, Tensor) else v)
                                       for k, v in tr.to_dict().items()})
            loss, _ = self.model.training_loss(b, tr, 0.0, None)
            losses.append(float(loss))
            r = self.model.rollout(b, self.max_steps)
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
        if self.model is None:
            raise RuntimeError(f"{self.name}: register before fit/load_state_dict")
        import time

        t0 = time.perf_counter()
        self.model.eval()
        if not self.use_features:
            batch = batch.replace(src_feat=None, tgt_feat=None)
        batch = batch.to(self.device)
        teacher_ok = torch.ones(batch.batch_size, dtype=torch.bool)
        n_steps = None
        if not self.termination:
            n_steps, teacher_ok = self._teacher_steps(batch)
        r = self.model.rollout(batch, self.max_steps, n_steps)
        sm, _ = batch.masks()
        src_final = r["src_final"]
        finite = torch.isfinite(src_final).all(-1).all(-1)
        finite &= torch.isfinite(batch.src).all(-1).all(-1) & torch.isfinite(batch.tgt).all(-1).all(-1)
        w = r["weights"] * sm.to(src_final.dtype)
        T, ok = procrustes(torch.nan_to_num(batch.src), torch.nan_to_num(src_final), torch.nan_to_num(w))
        T = torch.where(finite[:, None, None], T, torch.eye(4, dtype=T.dtype, device=T.device).expand_as(T))
        trace, trace_steps = self._trace(r, sm)
        ok = ok & finite & teacher_ok.to(ok.device)
        return Registration(
            T_tgt_src=T, ok=ok, src_final=src_final, adj=r["adj"], steps=r["steps"], trace=trace,
            trace_steps=trace_steps, seconds=time.perf_counter() - t0,
            info={"trace_steps": trace_steps, "hint_steps": r["hint_steps"], "stop_prob": r["stop_prob"]},
        )

    def _trace(self, r: dict[str, Tensor], sm: Tensor) -> tuple[Tensor, Tensor]:
        """The predicted moved source after each transform-phase step (every step for
        ``P2``), up to the terminal step: ``(B, T, N, 3)``, padded by repeating the last
        entry, and the valid counts ``(B,)``."""
        tr, ph, hs = r["trace"], r["phase"], r["hint_steps"]
        B, S = ph.shape
        within = torch.arange(S, device=ph.device)[None] < hs[:, None]
        keep = within if self.teacher_cfg["hints"] in ("P2", "P1I") else within & (ph == 1)
        counts = keep.sum(1)
        T = max(1, int(counts.max()))
        out = tr.new_zeros(B, T, *tr.shape[2:])
        for b in range(B):
            sel = tr[b, keep[b]]
            if sel.shape[0] == 0:
                sel = tr[b, :1]
            out[b, : sel.shape[0]] = sel
            out[b, sel.shape[0]:] = sel[-1]
        return out, counts


def _variant(cls_name: str, name: str, algorithm: str, hints: str, plus: bool, termination: bool = True):
    def __init__(self, **kw):
        kw.setdefault("algorithm", algorithm)
        kw.setdefault("hints", hints)
        kw.setdefault("plus", plus)
        kw.setdefault("termination", termination)
        NARICP.__init__(self, **kw)

    return type(cls_name, (NARICP,), {"name": name, "teacher": TEACHER_METHOD[algorithm], "__init__": __init__,
                                      "__doc__": f"NAR-*ICP variant {name} (teacher {algorithm}, hints {hints}"
                                                 f"{', ground-truth step' if plus else ''}"
                                                 f"{'' if termination else ', no learned termination'})."})


NARP2Pv1 = _variant("NARP2Pv1", "naricp_p2pv1", "p2p_icp", "P2", False)
NARP2Pv2 = _variant("NARP2Pv2", "naricp_p2pv2", "p2p_icp", "P12", False)
NARP2L = _variant("NARP2L", "naricp_p2l", "p2l_icp", "P12", False)
NARGICP = _variant("NARGICP", "naricp_gicp", "g_icp", "P12", False)
NARP2Pv1Plus = _variant("NARP2Pv1Plus", "naricp_p2pv1_plus", "p2p_icp", "P2", True)
NARP2Pv2Plus = _variant("NARP2Pv2Plus", "naricp_p2pv2_plus", "p2p_icp", "P12", True)
NARP2LPlus = _variant("NARP2LPlus", "naricp_p2l_plus", "p2l_icp", "P12", True)
NARGICPPlus = _variant("NARGICPPlus", "naricp_gicp_plus", "g_icp", "P12", True)
NARCLRS = _variant("NARCLRS", "nar_clrs", "p2p_icp", "P12", False, termination=False)
