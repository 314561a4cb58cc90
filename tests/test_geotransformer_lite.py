"""GeoTransformerLite (bench/methods/geotransformer_lite): its components and its training."""
from __future__ import annotations

import math

import pytest
import torch

from bench import geometry as G
from bench import metrics as M
from bench import registry
from bench.api import FitContext
from bench.config import method_config
from bench.data.synthetic import DEFAULTS, make_split
from bench.methods.geotransformer_lite.embedding import GeometricStructureEmbedding
from bench.methods.geotransformer_lite.matching import log_sinkhorn

torch.set_num_threads(1)

#: a small model that overfits 4 pairs of 12 points in a few seconds
SMALL = {"backbone_hidden": 32, "backbone_out": 32, "hidden": 32, "out_dim": 32, "num_heads": 4, "blocks": 2,
         "dropout": 0.0, "sinkhorn_iterations": 100, "lr": 1e-2, "schedule": "constant", "grad_clip": 1.0,
         "batch_size": 4, "val_every": 10_000, "checkpoint_every": 10_000, "log_every": 1}


def _method(**over):
    return registry.build("geotransformer_lite", {**method_config("geotransformer_lite", "quick"), **SMALL, **over})


def _pairs(n=4, seed=0, **cfg):
    base = dict(DEFAULTS, num_points=12, rotation_max_deg=30.0, translation_max_m=5.0,
                fixed_nodes={"mode": "mask"}, **cfg)
    return make_split(base, n, seed, "train")


@pytest.fixture(scope="module")
def overfit():
    """The method fitted on 4 pairs, its loss curve and the pairs."""
    pairs = _pairs()
    m = _method(steps=150)
    curve = []
    m.fit(pairs, None, FitContext(seed=0, progress=False, log=lambda f, s: "loss" in f and curve.append(f["loss"])))
    return m, curve, pairs


# ----------------------------------------------------------------------------- components


def test_geometric_embedding_is_invariant_to_rigid_motion_only():
    g = torch.Generator().manual_seed(0)
    emb = GeometricStructureEmbedding(32, sigma_d=0.5, sigma_a=8.0, angle_k=5).double()
    x = torch.rand(2, 20, 3, generator=g, dtype=torch.float64) * 2 - 1
    mask = torch.ones(2, 20, dtype=torch.bool)
    mask[1, 15:] = False
    x[1, 15:] = 1e3  # padding far away: never a neighbour
    real = mask[:, :, None] & mask[:, None, :]
    R = G.random_rotation(2, None, generator=g, dtype=torch.float64)
    T = G.make_transform(R, torch.randn(2, 3, generator=g, dtype=torch.float64) * 5)
    with torch.no_grad():
        r0 = emb(x, mask)
        r1 = emb(G.apply_transform(T, x), mask)
        stretched = x * torch.tensor([1.6, 1.0, 1.0], dtype=torch.float64)
        r2 = emb(stretched, mask)
    assert r0.shape == (2, 20, 20, 32) and torch.isfinite(r0).all()
    assert (r0 - r1)[real].abs().max() < 1e-5
    assert (r0 - r2)[real].abs().max() > 1e-2


def test_sinkhorn_with_dustbin_meets_its_marginals_and_padding_carries_no_mass():
    g = torch.Generator().manual_seed(1)
    B, N, M_ = 3, 7, 9
    scores = torch.randn(B, N, M_, generator=g, dtype=torch.float64) * 3
    sm = torch.ones(B, N, dtype=torch.bool)
    tm = torch.ones(B, M_, dtype=torch.bool)
    sm[1, 5:] = False
    tm[2, 4:] = False
    sm[2, 0] = False
    plan = log_sinkhorn(scores, torch.tensor(0.5, dtype=torch.float64), sm, tm, 500).exp()
    n_r, n_c = sm.sum(1).double(), tm.sum(1).double()
    rows, cols = plan.sum(2), plan.sum(1)  # (B, N + 1), (B, M + 1)
    assert (rows[:, :N] - sm.double()).abs().max() < 1e-4
    assert (cols[:, :M_] - tm.double()).abs().max() < 1e-4
    assert (rows[:, N] - n_c).abs().max() < 1e-4 and (cols[:, M_] - n_r).abs().max() < 1e-4
    assert plan[:, :N][~sm].abs().max() == 0 and plan.transpose(1, 2)[:, :M_][~tm].abs().max() == 0


def test_paper_preset_has_about_a_million_parameters():
    m = registry.build("geotransformer_lite", method_config("geotransformer_lite", "paper"))
    n = sum(p.numel() for p in m.make_model(m.model_args(None)).parameters())
    assert 0.8e6 < n < 1.5e6, n  # the paper: 1M
    assert m.train_settings.epochs == 300 and m.train_settings.lr == 1e-6 and m.train_settings.grad_clip == 0.5


# ----------------------------------------------------------------------------- training


def test_overfits_four_pairs_and_recovers_their_transforms(overfit):
    m, curve, pairs = overfit
    assert curve[-1] < 0.01 * curve[0], (curve[0], curve[-1])
    b = pairs.batch(slice(0, len(pairs)))
    reg = m.register(b)
    assert reg.ok.all()
    assert float(M.rte_m(reg.T_tgt_src, b.T_gt).max()) < 0.01
    assert float(M.rre_deg(reg.T_tgt_src, b.T_gt).max()) < 0.1


def test_padded_nodes_do_not_change_the_result(overfit):
    m = overfit[0]
    pairs = _pairs(4, seed=5, overlap=0.7)  # plane crops: masked slots in both clouds
    b = pairs.batch(slice(0, 4))
    assert (~b.src_mask).any() and (~b.tgt_mask).any()
    g = torch.Generator().manual_seed(3)
    junk_s = torch.where(b.src_mask[..., None], b.src, torch.randn(b.src.shape, generator=g) * 1e4)
    junk_t = torch.where(b.tgt_mask[..., None], b.tgt, torch.full_like(b.tgt, 7e5))
    r0 = m.register(b)
    r1 = m.register(b.replace(src=junk_s, tgt=junk_t))
    assert torch.allclose(r0.T_tgt_src, r1.T_tgt_src, atol=1e-5) and torch.equal(r0.ok, r1.ok)


def test_checkpoint_round_trip_predicts_the_same(overfit, tmp_path):
    m, _, pairs = overfit
    path = tmp_path / "gt.pt"
    torch.save(m.state_dict(), path)
    fresh = _method(steps=150)
    fresh.load_state_dict(torch.load(path, weights_only=True))
    b = pairs.batch(slice(0, len(pairs)))
    r0, r1 = m.register(b), fresh.register(b)
    assert torch.equal(r0.T_tgt_src, r1.T_tgt_src) and torch.equal(r0.adj, r1.adj)


def test_same_seed_same_weights_other_seed_other_weights():
    pairs = _pairs(8, seed=4)

    def fit(seed):
        m = _method(steps=3, batch_size=4, dropout=0.1)
        out = m.fit(pairs, None, FitContext(seed=seed, progress=False))
        return m.state_dict()["model"], {k: v for k, v in out.items() if not k.startswith("seconds_")}  # the loop's times

    (w0, f0), (w1, f1), (w2, f2) = fit(0), fit(0), fit(1)
    assert all(torch.equal(w0[k], w1[k]) for k in w0) and f0 == f1
    assert any(not torch.equal(w0[k], w2[k]) for k in w0) and f0 != f2


def test_a_bad_pair_gets_the_identity_and_the_others_are_registered(overfit):
    m, _, pairs = overfit
    b = pairs.batch(slice(0, 4))
    src = b.src.clone()
    src[1, 2] = float("nan")
    src[2] = 5.0  # degenerate: one point repeated
    reg = m.register(b.replace(src=src))
    T = reg.T_tgt_src
    assert torch.isfinite(T).all()
    assert not reg.ok[1] and torch.equal(T[1], torch.eye(4))
    assert reg.ok[0] and reg.ok[3] and float(M.rte_m(T[[0, 3]], b.T_gt[[0, 3]]).max()) < 0.01
    assert torch.allclose(torch.det(T[:, :3, :3]), torch.ones(4), atol=1e-5)
