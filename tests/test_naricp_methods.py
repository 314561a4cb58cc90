"""NAR-*ICP as methods: conformance of every variant, seeded determinism, checkpoint
round trips, training resume, divergence reporting."""
from __future__ import annotations

import io

import pytest
import torch

from bench.api import BenchError, FitContext, Registration, Trainable
from bench.config import method_config
from bench.data.synthetic import DEFAULTS, make_split
from bench.factory import create
from bench.registry import list_methods
from bench.train import TrainConfig, TrainingDiverged, train

torch.set_num_threads(1)

#: the coordinate models (the contrastive ones read object points: tests/test_naricp_contrastive.py)
VARIANTS = [n for n in list_methods() if (n.startswith("naricp_") and not n.endswith("_contrastive")) or n == "nar_clrs"]
TINY = {"hidden": 8, "steps": 3, "max_iterations": 2, "val_every": 2, "checkpoint_every": 2, "k_normals": 5}


@pytest.fixture(scope="module")
def data():
    cfg = dict(DEFAULTS, num_points=10, rotation_max_deg=30.0, translation_max_m=5.0)
    return make_split(cfg, 8, 0, "train"), make_split(cfg, 4, 1, "val")


def fitted(name, data, tmp_path, **over):
    m = create(name, **method_config(name, "quick", {**TINY, **over}))
    m.fit(data[0], data[1], FitContext(seed=3, progress=False, checkpoint_dir=str(tmp_path / "ck")))
    return m


def test_every_variant_is_registered_with_its_config():
    assert set(VARIANTS) == {"naricp_p2pv1", "naricp_p2pv2", "naricp_p2l", "naricp_gicp", "naricp_p2pv1_plus",
                             "naricp_p2pv2_plus", "naricp_p2l_plus", "naricp_gicp_plus", "nar_clrs"}
    for name in VARIANTS:
        for preset in ("quick", "paper"):
            m = create(name, preset)
            assert isinstance(m, Trainable) and m.name == name
            assert m.teacher in ("p2p_icp", "p2l_icp", "g_icp")
    assert create("naricp_p2l").teacher == "p2l_icp" and create("naricp_gicp_plus").teacher == "g_icp"
    assert method_config("naricp_p2pv2", "paper")["hidden"] == 256


@pytest.mark.parametrize("name", VARIANTS)
def test_conformance(name, data, tmp_path):
    m = fitted(name, data, tmp_path)
    test = data[1]
    b = test.batch(slice(0, len(test)))
    r = m.register(b)
    assert isinstance(r, Registration)
    B, N, M = b.src.shape[0], b.src.shape[1], b.tgt.shape[1]
    assert r.T_tgt_src.shape == (B, 4, 4) and torch.isfinite(r.T_tgt_src).all()
    R = r.T_tgt_src[:, :3, :3]
    torch.testing.assert_close(R @ R.transpose(1, 2), torch.eye(3).expand(B, 3, 3), atol=1e-4, rtol=0)
    assert r.src_final.shape == (B, N, 3) and r.adj.shape == (B, N, M)
    assert r.steps.shape == (B,) and (r.steps >= 1).all()
    assert r.trace.dim() == 4 and r.trace.shape[0] == B and r.trace.shape[2:] == (N, 3)
    assert r.corr_trace.shape == (B, r.trace.shape[1], M) and r.corr_trace.min() >= 0 and r.corr_trace.max() < N
    assert r.ok.all()
    plus = name.endswith("_plus")
    assert torch.equal(r.steps, r.info["hint_steps"] + (1 if plus else 0))
    # the transform is the (weighted) SVD fit of the predicted moved source, and no worse a fit of it than any
    # nearby rigid motion
    from bench.geometry import apply_transform, make_transform, procrustes, random_rotation

    w = r.info["weights"]
    assert (w >= 0).all() and (w[~b.masks()[0]] == 0).all()
    T, _ = procrustes(b.src, r.src_final, w)
    torch.testing.assert_close(r.T_tgt_src, T)

    def cost(T):
        return ((apply_transform(T, b.src) - r.src_final).square().sum(-1) * w).sum()

    g = torch.Generator().manual_seed(0)
    nudge = make_transform(random_rotation(B, 2.0, generator=g), 0.1 * torch.randn(B, 3, generator=g))
    assert cost(r.T_tgt_src) <= cost(nudge @ r.T_tgt_src) + 1e-4
    assert m.num_parameters() > 0


def test_nar_clrs_runs_the_teachers_length(data, tmp_path):
    from bench.icp import run_icp

    m = fitted("nar_clrs", data, tmp_path)
    b = data[1].batch(slice(0, 4))
    r = m.register(b)
    tr = run_icp(b, m.teacher_config())
    assert torch.equal(r.steps, (tr.lengths - 1).clamp_min(1))


def test_a_bad_pair_does_not_raise(data, tmp_path):
    m = fitted("naricp_p2pv2", data, tmp_path)
    b = data[1].batch(slice(0, 4))
    src = b.src.clone()
    src[1, 2] = float("nan")
    r = m.register(b.replace(src=src))
    assert not r.ok[1] and r.ok[[0, 2, 3]].all()
    assert torch.isfinite(r.T_tgt_src).all()


def test_same_seed_same_model_and_metrics(data, tmp_path):
    a = fitted("naricp_p2pv2_plus", data, tmp_path / "a")
    b = fitted("naricp_p2pv2_plus", data, tmp_path / "b")
    for (k, v), (k2, v2) in zip(a.state_dict()["model"].items(), b.state_dict()["model"].items()):
        assert k == k2 and torch.equal(v, v2), k
    batch = data[1].batch(slice(0, 4))
    assert torch.equal(a.register(batch).T_tgt_src, b.register(batch).T_tgt_src)
    c = create("naricp_p2pv2_plus", **method_config("naricp_p2pv2_plus", "quick", TINY))
    c.fit(data[0], data[1], FitContext(seed=4, progress=False, checkpoint_dir=str(tmp_path / "c" / "ck")))
    assert not torch.equal(a.register(batch).T_tgt_src, c.register(batch).T_tgt_src)


def test_checkpoint_round_trip_gives_identical_predictions(data, tmp_path):
    a = fitted("naricp_gicp_plus", data, tmp_path)
    buf = io.BytesIO()
    torch.save(a.state_dict(), buf)
    buf.seek(0)
    state = torch.load(buf, weights_only=True)
    b = create("naricp_gicp_plus", **method_config("naricp_gicp_plus", "quick", TINY))
    b.load_state_dict(state)
    batch = data[1].batch(slice(0, 4))
    ra, rb = a.register(batch), b.register(batch)
    assert torch.equal(ra.T_tgt_src, rb.T_tgt_src) and torch.equal(ra.steps, rb.steps)
    assert torch.equal(ra.src_final, rb.src_final)


def _toy(seed=0):
    torch.manual_seed(seed)
    return torch.nn.Linear(3, 1)


def _toy_loss(module, batch, gen):
    x = torch.randn(16, 3, generator=gen)
    y = x.sum(-1, keepdim=True)
    loss = (module(x) - y).square().mean()
    return loss, {"loss": float(loss.detach())}


def test_resume_continues_exactly(tmp_path):
    full = _toy()
    train(full, _toy_loss, lambda s: None, None, TrainConfig(steps=10, checkpoint_every=5, progress=False, key="k"),
          None, tmp_path / "full")
    part = _toy()
    train(part, _toy_loss, lambda s: None, None, TrainConfig(steps=5, checkpoint_every=5, progress=False, key="k"),
          None, tmp_path / "part")
    resumed = _toy(seed=99)  # different init: everything must come from the checkpoint
    train(resumed, _toy_loss, lambda s: None, None, TrainConfig(steps=10, checkpoint_every=5, progress=False, key="k"),
          None, tmp_path / "part")
    for p, q in zip(full.parameters(), resumed.parameters()):
        assert torch.equal(p, q)
    # a checkpoint of another config is not resumed from
    other = _toy(seed=99)
    w0 = other.weight.detach().clone()
    train(other, _toy_loss, lambda s: None, None, TrainConfig(steps=1, progress=False, key="other"), None,
          tmp_path / "part")
    assert not torch.equal(other.weight, full.weight) and not torch.equal(w0, full.weight)


def test_divergence_names_the_step_and_the_last_checkpoint(tmp_path):
    def loss_fn(module, batch, gen):
        loss, m = _toy_loss(module, batch, gen)
        return (loss * float("nan") if batch >= 3 else loss), m

    with pytest.raises(TrainingDiverged, match=r"step 3.*step-000002\.pt"):
        train(_toy(), loss_fn, lambda s: s, None, TrainConfig(steps=6, checkpoint_every=2, progress=False),
              None, tmp_path)


def test_log_gets_losses_per_step(tmp_path):
    seen = []
    train(_toy(), _toy_loss, lambda s: None, lambda m: {"score": 1.0},
          TrainConfig(steps=4, log_every=1, val_every=2, progress=False), lambda d, s: seen.append((s, dict(d))), None)
    assert [s for s, d in seen if "loss" in d] == [1, 2, 3, 4]
    assert [s for s, d in seen if "val/score" in d] == [2, 4]


@pytest.mark.slow
def test_plus_model_with_descriptor_options_beats_its_teacher_at_large_rotations(tmp_path):
    """The synthetic claim (experiment=naricp_claim_synthetic) in miniature: at rotations up to
    90 deg, p2p_icp from the identity often stops in a wrong minimum; a + model with the
    shape-descriptor probes and the pointer-decoded final positions learns to register them."""
    from bench import metrics as M
    from bench.icp import run_icp

    cfg = dict(DEFAULTS, num_points=12, rotation_max_deg=90.0, translation_max_m=5.0)
    train_set, test = make_split(cfg, 64, 0, "train"), make_split(cfg, 32, 1, "test")
    m = create("naricp_p2pv2_plus", **method_config("naricp_p2pv2_plus", "quick", {
        "hidden": 16, "steps": 150, "max_iterations": 5, "val_every": 1000, "checkpoint_every": 1000,
        "descriptor_k": 4, "descriptor_edges": True, "out_positions": "pointer"}))
    m.fit(train_set, None, FitContext(seed=0, progress=False, checkpoint_dir=str(tmp_path / "ck")))
    b = test.batch(slice(0, len(test)))
    teacher = run_icp(b, m.teacher_config()).T_final
    model = m.register(b).T_tgt_src
    assert float(M.rre_deg(teacher, b.T_gt).mean()) > 10  # the regime: ICP fails on many pairs
    assert float(M.rre_deg(model, b.T_gt).mean()) < 0.5 * float(M.rre_deg(teacher, b.T_gt).mean())
    assert float(M.rte_m(model, b.T_gt).mean()) < float(M.rte_m(teacher, b.T_gt).mean())


@pytest.mark.slow
def test_plus_model_with_the_papers_inputs_beats_the_identity():
    """Issue 11, item 5 in miniature (synthetic 45 deg / 10 m, 16 points, 200 steps): with the paper's
    inputs, a + model whose final positions are read off its final correspondences ends nearer the
    ground truth than not moving, on RTE and RRE; the regressed output (the paper's) measured 10.5 m /
    27.5 deg here against the identity's 7.5 / 25.7, the pointer 3.5 / 12.1."""
    from bench import metrics as M

    cfg = dict(DEFAULTS, num_points=16, rotation_max_deg=45.0, translation_max_m=10.0)
    train_set, test = make_split(cfg, 128, 0, "train"), make_split(cfg, 32, 1, "test")
    b = test.batch(slice(0, len(test)))
    eye = torch.eye(4).expand(len(test), 4, 4)
    errs = {}
    for out in ("pointer", "offset"):
        m = create("naricp_p2pv2_plus", **method_config("naricp_p2pv2_plus", "quick", {
            "hidden": 16, "steps": 200, "max_iterations": 5, "val_every": 1000, "checkpoint_every": 1000,
            "out_positions": out}))
        m.fit(train_set, None, FitContext(seed=0, progress=False))
        T = m.register(b).T_tgt_src
        errs[out] = (float(M.rte_m(T, b.T_gt).mean()), float(M.rre_deg(T, b.T_gt).mean()))
    rte0, rre0 = float(M.rte_m(eye, b.T_gt).mean()), float(M.rre_deg(eye, b.T_gt).mean())
    assert errs["pointer"][0] < 0.7 * rte0 and errs["pointer"][1] < 0.7 * rre0, (errs, rte0, rre0)
    assert errs["pointer"][0] < errs["offset"][0] and errs["pointer"][1] < errs["offset"][1], errs


def test_the_teachers_cut_off_and_gicp_epsilon_reach_the_hints_and_the_teacher_row():
    """The paper regime's teacher settings (reports/calibration.md): set on a NAR model they go
    into its TeacherConfig (so its hints are the cut-off teacher's) and into ``teacher_cfg``,
    which the runner hands to the teacher row; unset, the teacher config is the one before."""
    import inspect

    from bench.registry import resolve

    plain = create("naricp_p2pv2_plus", "quick")
    assert "max_correspondence_distance" not in plain.teacher_cfg and "gicp_epsilon" not in plain.teacher_cfg
    assert plain.teacher_config().max_correspondence_distance is None
    cut = create("naricp_gicp_plus", "quick", max_correspondence_distance=6.0, gicp_epsilon=0.1)
    tc = cut.teacher_config()
    assert (tc.algorithm, tc.max_correspondence_distance, tc.gicp_epsilon) == ("g_icp", 6.0, 0.1)
    params = inspect.signature(resolve("g_icp")).parameters
    assert {"max_correspondence_distance", "gicp_epsilon"} <= set(params)  # the runner passes both on


def test_the_robust_readout_uses_the_same_model_and_resists_unmatched_nodes(data, tmp_path, monkeypatch):
    """``readout`` changes inference only: the same trained weights, read off by a robust kernel. Known
    answer: when the rollout puts a third of the source nodes on wrong places, the robust read-out still
    recovers the transform the other nodes carry, the paper's Procrustes does not. Bad values name the key."""
    from bench import geometry as G
    from bench.metrics import rte_m
    from bench.runner.models import training_config

    a = fitted("naricp_p2pv2_plus", data, tmp_path)
    b = create("naricp_p2pv2_plus", **method_config("naricp_p2pv2_plus", "quick",
                                                      {**TINY, "readout": "geman_mcclure"}))
    b.load_state_dict(a.state_dict())
    batch = data[1].batch(slice(0, 4))
    T = batch.T_gt.double()
    good = G.apply_transform(batch.T_gt, batch.src)
    bad = good.clone()
    bad[:, :3] += torch.tensor([4.0, -3.0, 2.0])  # 3 of 10 nodes moved onto no counterpart

    for m in (a, b):
        monkeypatch.setattr(m.model, "rollout", lambda *args, **kw: _fake_rollout(bad))
    plain, robust = a.register(batch).T_tgt_src.double(), b.register(batch).T_tgt_src.double()
    assert (rte_m(plain, T) > 0.5).all() and (rte_m(robust, T) < 0.05).all()
    # the readout keys do not enter the shared model's key: one trained model serves both variants
    assert training_config(b, {"hidden": 8, "readout": "geman_mcclure", "readout_sigma_m": 2.0}) == {"hidden": 8}
    with pytest.raises(BenchError, match="readout must be one of"):
        create("naricp_p2pv2_plus", "quick", readout="ransac")
    with pytest.raises(BenchError, match="readout_sigma_m must be a positive"):
        create("naricp_p2pv2_plus", "quick", readout="cauchy", readout_sigma_m=0)


def _fake_rollout(src_final):
    B, N, _ = src_final.shape
    return {"src_final": src_final, "adj": torch.zeros(B, N, N), "weights": torch.ones(B, N),
            "steps": torch.ones(B, dtype=torch.long), "hint_steps": torch.ones(B, dtype=torch.long),
            "trace": src_final[:, None], "corr_trace": torch.zeros(B, 1, N, dtype=torch.long),
            "phase": torch.ones(B, 1, dtype=torch.long), "stop_prob": torch.ones(B, 1)}


def test_the_correspondence_readout_fits_the_final_correspondences_alone(data, tmp_path, monkeypatch):
    """``readout: correspondences`` (CLRS's read-out, issue 25's shared one): the transform is the fit of each
    target's most likely source, whatever the final positions say. Known answer: a permuted, transformed source
    with the permutation as the final correspondences and nonsense positions."""
    from bench import geometry as G
    from bench.api import PairBatch
    from bench.metrics import rre_deg, rte_m

    a = fitted("naricp_p2pv1", data, tmp_path)
    b = create("naricp_p2pv1", **method_config("naricp_p2pv1", "quick", {**TINY, "readout": "correspondences"}))
    b.load_state_dict(a.state_dict())
    g = torch.Generator().manual_seed(3)
    src = torch.rand(2, 10, 3, generator=g, dtype=torch.float64) * 20
    T = G.make_transform(G.random_rotation(2, 30.0, generator=g, dtype=torch.float64),
                         torch.tensor([[1.0, -2.0, 0.5], [3.0, 0.0, -1.0]], dtype=torch.float64))
    perm = torch.stack([torch.randperm(10, generator=g) for _ in range(2)])  # target m is source perm[m]
    tgt = G.apply_transform(T, torch.gather(src, 1, perm[..., None].expand(-1, -1, 3)))
    batch = PairBatch(src=src, tgt=tgt)
    adj = torch.zeros(2, 10, 10, dtype=torch.float64).scatter_(1, perm[:, None], 0.9) + 0.01
    nonsense = src + 5.0

    def fake(*args, **kw):
        return {**_fake_rollout(nonsense), "adj": adj}
    for m in (a, b):
        monkeypatch.setattr(m.model, "rollout", fake)
    own, shared = a.register(batch).T_tgt_src.double(), b.register(batch).T_tgt_src.double()
    assert (rte_m(shared, T) < 1e-6).all() and (rre_deg(shared, T) < 1e-4).all()
    assert (rte_m(own, T) > 1.0).all()  # the positions' read-out follows the positions


def test_never_stop_makes_a_model_run_its_full_max_steps(data, tmp_path):
    """bench.perf's timing of an untrained NAR model (``never_stop``): its stop head never fires."""
    from bench.perf.learned import never_stop

    m = fitted("naricp_p2pv1", data, tmp_path)
    assert never_stop(m) is m.model.decoders.heads["stop"]
    r = m.register(data[1].batch(slice(0, 2)))
    assert (r.info["hint_steps"] == m.max_steps).all()
