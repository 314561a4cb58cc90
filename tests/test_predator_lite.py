"""PredatorLite (bench/methods/predator_lite): KPConv against its formula, masking, losses,
sampling, overfitting, padding invariance, checkpoints, seeds and the paper preset's size."""
from __future__ import annotations

import io
import math

import pytest
import torch

from bench import geometry as G
from bench.api import FitContext
from bench.config import method_config
from bench.data.synthetic import make_split
from bench.methods.predator_lite import PredatorLite
from bench.methods.predator_lite.layers import KPConv, distinct_points, kernel_points, radius_neighbours
from bench.methods.predator_lite.losses import circle_loss, closest_match_labels
from bench.methods.predator_lite.method import sample_keep
from bench.methods.predator_lite.model import PredatorNet

torch.set_num_threads(1)

SMALL = {"num_points": 16, "extent_m": 40.0, "rotation_max_deg": 30.0, "translation_max_m": 5.0, "noise_std_m": 0.0,
         "outlier_fraction": 0.0, "overlap": 1.0, "fixed_nodes": {"mode": "repeat"}, "direction": "tgt_to_src"}
TINY = dict(hidden=8, gnn_dim=16, steps=3, batch_size=4, val_every=1000, checkpoint_every=1000)


def _fit(pairs, seed=0, **kw):
    m = PredatorLite(**{**TINY, **kw})
    m.fit(pairs, None, FitContext(seed=seed, progress=False))
    return m


def _errors(T, T_gt):
    T, T_gt = T.double(), T_gt.double()
    rte = (T[:, :3, 3] - T_gt[:, :3, 3]).norm(dim=-1)
    rre = G.rotation_angle_deg(T[:, :3, :3].transpose(1, 2) @ T_gt[:, :3, :3])
    return rte, rre


# ----------------------------------------------------------------------------- KPConv


def test_kpconv_matches_a_loop_over_points_neighbours_and_kernel_points():
    g = torch.Generator().manual_seed(0)
    B, N, Cin, Cout = 2, 7, 3, 4
    x = torch.rand(B, N, 3, generator=g, dtype=torch.float64)
    mask = torch.ones(B, N, dtype=torch.bool)
    mask[0, 5:] = False
    mask[1, 2] = False
    x[0, 5] = x[0, 0]  # a padded point exactly on a real one: still never a neighbour
    x[1, 2] = 1e3
    f = torch.randn(B, N, Cin, generator=g, dtype=torch.float64)
    radius = torch.tensor([0.6, 0.8], dtype=torch.float64)
    conv = KPConv(Cin, Cout, num_kernel=15, kp_ratio=0.6, sigma_ratio=0.5).double()
    out = conv(x, f, mask, radius)

    kp_unit = kernel_points(15).double()
    W = conv.weight.detach()
    ref = torch.zeros(B, N, Cout, dtype=torch.float64)
    for b in range(B):
        kp = kp_unit * 0.6 * float(radius[b])
        sigma = 0.5 * float(radius[b])
        for i in range(N):
            if not mask[b, i]:
                continue
            for j in range(N):
                if not mask[b, j] or float((x[b, j] - x[b, i]).norm()) > float(radius[b]):
                    continue
                for k in range(kp.shape[0]):
                    h = max(0.0, 1.0 - float((x[b, j] - x[b, i] - kp[k]).norm()) / sigma)
                    ref[b, i] += h * (f[b, j] @ W[k])
    assert torch.allclose(out.detach(), ref, atol=1e-5)
    assert torch.equal(out[~mask].detach(), torch.zeros_like(out[~mask]))  # padded points have no neighbours
    nb = radius_neighbours(x, mask, radius)
    assert not nb[~mask[:, None, :].expand_as(nb)].any() and not nb[~mask[:, :, None].expand_as(nb)].any()


def test_kernel_is_symmetric_and_repeated_points_count_once():
    k = kernel_points(15)
    assert k.shape == (15, 3) and torch.allclose(k[0], torch.zeros(3))
    assert torch.allclose(k[1:].norm(dim=-1), torch.ones(14)) and torch.allclose(k.sum(0), torch.zeros(3), atol=1e-6)
    x = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [0, 0, 0], [1, 0, 0], [5, 5, 5]]])
    mask = torch.tensor([[True, True, True, True, False]])
    assert distinct_points(x, mask).tolist() == [[True, True, False, False, False]]


# ----------------------------------------------------------------------------- losses, sampling


def test_circle_loss_is_zero_at_the_optimum_and_positive_otherwise():
    src = torch.tensor([[[0.0, 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 10]]])
    T = G.make_transform(torch.eye(3)[None], torch.tensor([[1.0, 2.0, 3.0]]))
    tgt = G.apply_transform(T, src)[:, [2, 0, 3, 1]]
    m = torch.ones(1, 4, dtype=torch.bool)
    lab = closest_match_labels(src, tgt, m, m, T, torch.tensor([1.0]))
    assert lab["pos"].sum() == 4 and lab["over_s"].all() and lab["over_t"].all()
    perfect = lab["pos"].to(torch.float32) * 0.0 + math.sqrt(2.0)  # negatives orthogonal
    perfect = torch.where(lab["pos"], torch.zeros_like(perfect), perfect)
    assert float(circle_loss(perfect, lab)) == pytest.approx(0.0, abs=1e-6)
    wrong = torch.where(lab["pos"], torch.full_like(perfect, 1.0), torch.full_like(perfect, 0.5))
    assert float(circle_loss(wrong, lab)) > 0.1


def test_sampler_keeps_every_point_of_small_clouds_and_samples_large_ones():
    score = torch.rand(2, 10, generator=torch.Generator().manual_seed(0))
    mask = torch.ones(2, 10, dtype=torch.bool)
    mask[1, 6:] = False
    assert torch.equal(sample_keep(score, mask, 16), mask)
    keep = sample_keep(score, mask, 5)
    assert keep[0].sum() == 5 and torch.equal(keep[1], mask[1] & keep[1]) and keep[1].sum() == 5
    assert not keep[~mask].any()
    assert torch.equal(sample_keep(score, mask, 5), keep)  # deterministic


# ----------------------------------------------------------------------------- training and registration


@pytest.mark.slow  # make test-slow (CI); the default run stays under 5 minutes
def test_overfits_four_pairs_and_recovers_their_transforms():
    pairs = make_split(SMALL, 4, 3, "train")
    m = PredatorLite(hidden=16, gnn_dim=32, steps=200, batch_size=4, optimizer="adam", lr=0.01, schedule="cosine",
                     augment_rotation_deg=0.0, val_every=1000, checkpoint_every=1000, log_every=1)
    losses = []

    def log(figures, step):
        if "loss" in figures:
            losses.append(figures["loss"])

    m.fit(pairs, None, FitContext(seed=0, progress=False, log=log))
    assert losses[-1] < 0.01 * losses[0], (losses[0], losses[-1])
    reg = m.register(pairs.batch(slice(0, 4)))
    rte, rre = _errors(reg.T_tgt_src, pairs.T_gt)
    assert bool(reg.ok.all()) and float(rte.max()) < 0.01 and float(rre.max()) < 0.1, (rte, rre)


@pytest.fixture(scope="module")
def masked_pairs():
    cfg = {**SMALL, "num_points": 20, "overlap": 0.7, "fixed_nodes": {"mode": "mask"}}
    return make_split(cfg, 8, 5, "train")


@pytest.fixture(scope="module")
def tiny_model(masked_pairs):
    return _fit(masked_pairs, steps=6)


def test_padded_nodes_do_not_change_the_output(masked_pairs, tiny_model):
    b = masked_pairs.batch(slice(0, 8))
    sm, tm = b.masks()
    assert (~sm).any() and (~tm).any()
    g = torch.Generator().manual_seed(1)
    far = b.replace(src=torch.where(sm[..., None], b.src, torch.full_like(b.src, 1e4)),
                    tgt=torch.where(tm[..., None], b.tgt, torch.randn(b.tgt.shape, generator=g) * 500))
    junk = b.replace(src=torch.where(sm[..., None], b.src, b.src[:, :1].expand_as(b.src)),
                     tgt=torch.where(tm[..., None], b.tgt, torch.full_like(b.tgt, float("nan"))))
    T = tiny_model.register(b).T_tgt_src
    for other in (far, junk):
        assert torch.allclose(tiny_model.register(other).T_tgt_src, T, atol=1e-5)
    tiny_model.model.eval()
    with torch.no_grad():
        l0, _ = tiny_model.loss(tiny_model.model, b, None)
        l1, _ = tiny_model.loss(tiny_model.model, far, None)
    assert float(l0) == pytest.approx(float(l1), abs=1e-5)


def test_checkpoint_round_trip_predicts_the_same(masked_pairs, tiny_model):
    buf = io.BytesIO()
    torch.save(tiny_model.state_dict(), buf)
    buf.seek(0)
    fresh = PredatorLite(**TINY)
    fresh.load_state_dict(torch.load(buf, weights_only=True))
    b = masked_pairs.batch(slice(0, 8))
    assert torch.equal(fresh.register(b).T_tgt_src, tiny_model.register(b).T_tgt_src)


def test_same_seed_same_weights_other_seed_different(masked_pairs, tiny_model):
    again = _fit(masked_pairs, steps=6, seed=0)
    other = _fit(masked_pairs, steps=6, seed=1)
    a, b, c = (m.model.state_dict() for m in (tiny_model, again, other))
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert any(not torch.equal(a[k], c[k]) for k in a if a[k].is_floating_point())


def test_a_bad_pair_gets_the_identity_and_the_others_are_registered(masked_pairs, tiny_model):
    b = masked_pairs.batch(slice(0, 4))
    src = b.src.clone()
    src[1, 0] = float("nan")  # a real point with NaN
    src[2] = 3.0  # a degenerate cloud: every point identical
    bad = b.replace(src=src)
    reg = tiny_model.register(bad)
    eye = torch.eye(4).expand(4, 4, 4)
    assert reg.ok.tolist()[1:3] == [False, False] and torch.equal(reg.T_tgt_src[1:3], eye[1:3])
    assert torch.isfinite(reg.T_tgt_src).all()
    good = tiny_model.register(b.select([0, 3])).T_tgt_src
    assert torch.allclose(reg.T_tgt_src[[0, 3]], good, atol=1e-5)  # pair by pair, batch-independent


def test_features_are_used_when_asked(masked_pairs):
    b = masked_pairs.batch(slice(0, 2))
    feat = torch.nn.functional.one_hot(torch.arange(b.src.shape[1]) % 3, 3).float().expand(2, -1, -1)
    fb = b.replace(src_feat=feat, tgt_feat=feat)
    from bench.data.pairset import PairSet

    ps = PairSet(src=fb.src, tgt=fb.tgt, src_mask=fb.src_mask, tgt_mask=fb.tgt_mask, src_feat=feat, tgt_feat=feat,
                 T_gt=fb.T_gt, adj_gt=fb.adj_gt, ids=("a", "b"))
    m = _fit(ps, steps=1, batch_size=2, use_features=True)
    assert m.model.feat_dim == 3
    assert _fit(ps, steps=1, batch_size=2).model.feat_dim == 0


def test_paper_preset_has_about_the_papers_parameter_count():
    cfg = method_config("predator_lite", "paper")
    net = PredatorNet(**{k: cfg[k] for k in ("hidden", "stages", "blocks", "gnn_dim", "out_dim")})
    n = sum(p.numel() for p in net.parameters())
    assert abs(n - 22.8e6) < 0.1 * 22.8e6, n
