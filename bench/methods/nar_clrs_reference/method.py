"""``nar_clrs_reference``: CLRS's own learner (dm-clrs's ``BaselineModel``) trained on the project's
teacher trajectories: the reference learner NAR-*ICP is checked against, as Open3D is the reference ICP.

CLRS settings, and why:

* processor ``triplet_mpnn`` with layer norm and 8 triplet features: the paper's processor, and
  NAR-*ICP's (``tests/test_clrs_parity.py`` proves the two equal);
* ``hidden_dim`` the NAR-*ICP preset's (32 at quick, 256 at paper), ``learning_rate`` 1e-3, batch 8,
  gradient clipping at 1.0: the paper's training settings, equal to NAR-*ICP's;
* ``hint_teacher_forcing`` = the paper's P_T (0.1), ``hint_repred_mode='soft'`` (CLRS's default: the
  decoded hints fed back as probabilities, with gradients), ``encoder_init='xavier_on_scalars'`` (the
  paper's "Xavier initialisation on the scalar hints"), ``nb_msg_passing_steps=1``, no LSTM, no dropout:
  CLRS's defaults otherwise.

CLRS has no learned termination: a pair runs as many steps as its teacher's trajectory, the "last"
protocol of NAR-CLRS (so the teacher runs at inference to count them). The transform is the rigid fit
of each target to the source its output pointer names (the read-out of NAR-*ICP's pointer
correspondences). Needs the ``clrs`` extra (``pip install -e '.[clrs]'``: dm-clrs, jax, haiku and,
through dm-clrs, tensorflow); without it the method is listed as unavailable with that command.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np
import torch

from ...api import BenchError, FitContext, PairBatch, Registration, Trainable
from .spec import SPEC, check_unpadded, features

Tensor = torch.Tensor
INSTALL = "pip install -e '.[clrs]'"


def clrs_available() -> str:
    """'' where dm-clrs, jax and haiku import, else the reason."""
    try:
        import haiku  # noqa: F401
        import jax  # noqa: F401
        from clrs._src import baselines  # noqa: F401
    except Exception as e:  # ImportError, or a jax/haiku that cannot load
        return f"{type(e).__name__}: {e}"
    return ""


def missing() -> str:
    """What ``bench list`` says where the extra is not installed ('' where it is); looks the packages up
    without importing them (importing CLRS imports tensorflow)."""
    import importlib.util

    gone = [m for m in ("clrs", "jax", "haiku") if importlib.util.find_spec(m) is None]
    return f"unavailable: {', '.join(gone)} not installed ({INSTALL})" if gone else ""


class NARCLRSReference(Trainable):
    kind = "learned"
    name = "nar_clrs_reference"
    prepares = "fixed node count with every node real (no padding: CLRS has no masks); min-max scaled per pair"
    #: '' where it can run, else why not (bench list shows it)
    unavailable = staticmethod(missing)

    def __init__(self, hidden: int = 32, steps: int = 200, batch_size: int = 8, lr: float = 1e-3,
                 grad_clip: float = 1.0, teacher_forcing: float = 0.1, hint_repred_mode: str = "soft",
                 encoder_init: str = "xavier_on_scalars", nb_msg_passing_steps: int = 1, max_iterations: int = 10,
                 tolerance: float = 1e-10, k_normals: int = 20, algorithm: str = "p2p_icp", hints: str = "P2",
                 log_every: int = 20):
        if hints != "P2" or algorithm != "p2p_icp":
            raise ValueError("nar_clrs_reference: the spec is P2P-ICP's phase-2 trajectory (algorithm p2p_icp, hints P2)")
        self.hparams = dict(hidden=int(hidden), teacher_forcing=float(teacher_forcing),
                            hint_repred_mode=str(hint_repred_mode), encoder_init=str(encoder_init),
                            nb_msg_passing_steps=int(nb_msg_passing_steps), lr=float(lr), grad_clip=float(grad_clip))
        self.steps, self.batch_size, self.log_every = int(steps), int(batch_size), int(log_every)
        self.teacher_cfg = dict(algorithm=algorithm, hints=hints, max_iterations=int(max_iterations),
                                tolerance=float(tolerance), k_normals=int(k_normals))
        self.teacher = algorithm  # the runner scores it against this teacher (^T metrics, MSE^t), as NAR-*ICP
        self.model = None
        self.H = 0
        self.device = torch.device("cpu")

    def teacher_config(self, gt: bool = False):
        from ...icp import TeacherConfig

        return TeacherConfig(**self.teacher_cfg, gt_optimisation=gt)

    # ------------------------------------------------------------------ CLRS
    def _model(self, dummy: Any):
        why = clrs_available()
        if why:
            raise BenchError(f"{self.name} needs CLRS's code ({INSTALL}): {why}")
        from clrs._src import baselines, processors, samplers

        hp = self.hparams
        factory = processors.get_processor_factory("triplet_mpnn", use_ln=True, nb_triplet_fts=8, nb_heads=1)
        return baselines.BaselineModel(
            spec=[SPEC], dummy_trajectory=[samplers.Feedback(*dummy)], processor_factory=factory,
            hidden_dim=hp["hidden"], encode_hints=True, decode_hints=True, encoder_init=hp["encoder_init"],
            use_lstm=False, learning_rate=hp["lr"], grad_clip_max_norm=hp["grad_clip"], freeze_processor=False,
            dropout_prob=0.0, hint_teacher_forcing=hp["teacher_forcing"], hint_repred_mode=hp["hint_repred_mode"],
            nb_msg_passing_steps=hp["nb_msg_passing_steps"], checkpoint_path="/nonexistent")

    def fit(self, train, val, ctx: FitContext) -> Mapping[str, float]:
        import jax
        from clrs._src import samplers
        from tqdm.auto import tqdm

        from ...icp import trajectories_for
        from ...train import sample_indices

        check_unpadded(train.batch(slice(0, len(train))), self.name)
        traj = trajectories_for(train, self.teacher_config(), ctx.cache_dir, 256, ctx.progress)
        self.H = int(traj.lengths.max())  # one padded length: CLRS compiles once per shape
        mi = self.teacher_cfg["max_iterations"]

        def item(step: int):
            idx = sample_indices(len(train), self.batch_size, int(ctx.seed), step)  # NAR-*ICP's batch order
            return features(train.batch(idx), traj.subset(idx), self.H, mi)

        self.model = self._model(item(0))
        self.model.init([item(0)[0]], int(ctx.seed))
        rng = jax.random.PRNGKey(int(ctx.seed))
        losses = []
        for step in tqdm(range(self.steps), desc=f"{self.name} training", disable=not ctx.progress, leave=False):
            rng, key = jax.random.split(rng)
            loss = float(self.model.feedback(key, samplers.Feedback(*item(step))))
            if not np.isfinite(loss):
                raise BenchError(f"{self.name}: the loss is {loss} at step {step}")
            losses.append(loss)
            if ctx.log is not None and (step + 1) % self.log_every == 0:
                ctx.log({"loss": loss}, step + 1)
        return {"loss": float(np.mean(losses[-5:]))}

    def register(self, batch: PairBatch) -> Registration:
        import jax

        from ...geometry import procrustes
        from ...icp import run_icp

        if self.model is None:
            raise RuntimeError(f"{self.name}: no model yet (fit or load_state_dict first)")
        check_unpadded(batch, self.name)
        b = batch.replace(T_gt=None, adj_gt=None)
        tr = run_icp(b, self.teacher_config())  # CLRS runs each pair for its teacher's length ("last")
        H = max(self.H, int(tr.lengths.max()))  # a test trajectory longer than any trained on compiles once more
        feats, _ = features(b, tr, H, self.teacher_cfg["max_iterations"])
        out, hint_preds = self.model.predict(jax.random.PRNGKey(0), feats, return_hints=True)
        N = batch.src.shape[1]
        ptr = torch.from_numpy(np.array(out["corr_out"].data)).long()[:, N:].clamp(0, N - 1)  # (B, M) -> source
        B = batch.batch_size
        src_pts = torch.gather(batch.src, 1, ptr[..., None].expand(B, N, 3))
        T, ok = procrustes(src_pts, batch.tgt)
        adj = torch.zeros(B, N, N, dtype=batch.src.dtype)
        adj.scatter_(1, ptr[:, None], 1.0)
        steps = tr.lengths.long() - 1
        trace, corr_trace = hint_trace(hint_preds, batch, N)
        return Registration(T_tgt_src=T, ok=ok, adj=adj, steps=steps, trace=trace, corr_trace=corr_trace)

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        if self.model is None:
            raise RuntimeError(f"{self.name}: no model yet")
        params = {f"{mod}/{name}": torch.from_numpy(np.array(v)) for mod, d in self.model.params.items()
                  for name, v in d.items()}
        return {"params": params, "model_args": {"hparams": self.hparams, "H": self.H,
                                                 "teacher": self.teacher_cfg}}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        from ...data.synthetic import DEFAULTS, make_split

        self.H = int(state["model_args"]["H"])
        b = make_split(dict(DEFAULTS, num_points=4), 2, 0, "dummy").batch(slice(0, 2))  # shapes only
        dummy = features(b, None, self.H, 1)
        self.model = self._model(dummy)
        self.model.init([dummy[0]], 0)
        params: dict[str, dict[str, Any]] = {}
        for key, v in state["params"].items():
            mod, _, name = key.rpartition("/")
            params.setdefault(mod, {})[name] = v.numpy()
        self.model.params = params

    def num_parameters(self) -> int:
        return 0 if self.model is None else int(sum(np.asarray(v).size for d in self.model.params.values()
                                                   for v in d.values()))

    def to(self, device) -> "NARCLRSReference":
        self.device = torch.device(device)
        return self


def hint_trace(hint_preds: list[dict[str, Any]] | None, batch: PairBatch, N: int
               ) -> tuple[torch.Tensor | None, torch.Tensor | None]:
    """CLRS's predicted hints of each step (``predict(..., return_hints=True)``: a list over steps, entry ``t``
    the prediction of the hints at step ``t + 1``, fed back with ``repred``) as the harness's traces: the moved
    source ``(B, T, N, 3)`` in metres and each target's source ``(B, T, M)``, as the teacher's step ``t + 1``
    records them (:class:`bench.api.Registration`)."""
    from ..naricp.graph import Scale

    if not hint_preds:
        return None, None
    xyz = torch.stack([torch.stack([torch.from_numpy(np.array(h[k], dtype=np.float64))[:, :N]
                                    for k in ("hx", "hy", "hz")], -1) for h in hint_preds], 1)  # (B, T, N, 3)
    B, T = xyz.shape[:2]
    sc = Scale.of(batch)
    moved = sc.inv(xyz.reshape(B, T * N, 3).to(batch.src.dtype)).reshape(B, T, N, 3)
    corr = torch.stack([torch.from_numpy(np.array(h["corr_h"])).argmax(-1)[:, N:] for h in hint_preds], 1)
    corr = corr.long()
    return moved, torch.where(corr < N, corr, torch.full_like(corr, -1))  # a target pointing at a target: none
