"""The contrastive object encoder (bench/methods/contrastive/): NT-Xent against its definition, the views'
promises, seeded determinism, the retrieval measures' known answers, and a trained encoder that retrieves an
object's other view better than an untrained one."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from bench.data.shapes import make_shape, prior_footprint
from bench.data.stats import mutual_matches
from bench.methods.contrastive import views as V
from bench.methods.contrastive.encoder import nt_xent
from bench.methods.contrastive.retrieval import class_top1, match_top1, top1, view_top1
from bench.methods.contrastive.training import ContrastiveConfig, distinct_objects, fit_encoder, make_simclr

torch.set_num_threads(1)


def test_nt_xent_of_hand_made_embeddings():
    e = torch.eye(2)
    # each view's partner at cosine 1, the two others at 0: -log(e / (e + 2)) for all four views
    assert float(nt_xent(e, e, 1.0)) == pytest.approx(math.log((math.e + 2) / math.e))
    # partners orthogonal, the other object's views identical to it: -log(1 / (1 + e + 1))
    assert float(nt_xent(e, e.flip(0), 1.0)) == pytest.approx(math.log(2 + math.e))
    # a low temperature separates the perfect pairs: the loss goes to 0
    assert float(nt_xent(e, e, 0.01)) < 1e-30 + 1e-6


def test_nt_xent_is_simclrs_loss():
    """Against the loss as the SimCLR paper writes it (Chen et al. 2020, Algorithm 1): l(i, j) = -log exp(s_ij / t)
    / sum_{k != i} exp(s_ik / t) over the 2N augmented examples, L = 1/2N sum_k [l(2k-1, 2k) + l(2k, 2k-1)]."""
    g = torch.Generator().manual_seed(0)
    z1, z2 = torch.randn(5, 7, generator=g, dtype=torch.float64), torch.randn(5, 7, generator=g, dtype=torch.float64)
    t = 0.3
    z = [None] * 10
    for k in range(5):  # the paper's interleaved order: 2k-1 and 2k are one example's two views
        z[2 * k], z[2 * k + 1] = z1[k] / z1[k].norm(), z2[k] / z2[k].norm()

    def ell(i, j):
        den = sum(math.exp(float(z[i] @ z[k]) / t) for k in range(10) if k != i)
        return -math.log(math.exp(float(z[i] @ z[j]) / t) / den)

    ref = sum(ell(2 * k, 2 * k + 1) + ell(2 * k + 1, 2 * k) for k in range(5)) / 10
    assert float(nt_xent(z1, z2, t)) == pytest.approx(ref, rel=1e-9)


def _objects(n=48, P=24, seed=0):
    """``n`` objects of random classes: their surface shapes, ``P`` points each, centred on their mean."""
    from bench.data.street_world import CLASSES

    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        cls = CLASSES[k % len(CLASSES)]
        s = make_shape(cls, prior_footprint(cls, rng), rng)
        p = s.points[rng.choice(len(s.points), P, replace=len(s.points) < P)]
        out.append(p - p.mean(0))
    return torch.as_tensor(np.stack(out), dtype=torch.float32)


def test_views_keep_shapes_and_centroids():
    x = _objects(6, 20)
    g = torch.Generator().manual_seed(0)
    y = V.yaw(x, g)
    assert y.shape == x.shape
    torch.testing.assert_close(y[..., 2], x[..., 2])  # about the vertical axis: heights kept
    torch.testing.assert_close(y[..., :2].norm(dim=-1), x[..., :2].norm(dim=-1), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(y.mean(1), torch.zeros(6, 3), atol=1e-5, rtol=0)  # a centred object stays centred
    x = torch.randn(6, 20, 3, generator=g)  # full-rank clouds: the turn is their least-squares map
    t = V.tilt(x, 5.0, g)
    torch.testing.assert_close(t.norm(dim=-1), x.norm(dim=-1), rtol=1e-5, atol=1e-5)
    up = torch.tensor([0.0, 0, 1])
    # a tilt of at most 5 deg: the vertical axis of the object moves by at most 5 deg
    R = torch.linalg.lstsq(x, t).solution.transpose(-1, -2)  # t = x R^T
    cos = (R @ up)[..., 2]
    assert (cos >= math.cos(math.radians(5.0)) - 1e-4).all()
    d = V.drop_points(x, 0.5, g)
    assert d.shape == x.shape
    for k in range(6):  # every point one of the object's own
        assert (torch.cdist(d[k], x[k]).min(1).values < 1e-6).all()
    aug = V.ViewAugmentation(yaw=False, tilt_deg=0.0, jitter_m=0.0, drop=0.0, scale_lo=0.5, scale_hi=2.0)
    s = V.view(x, aug, g)
    ratio = s.norm(dim=-1) / x.norm(dim=-1)
    assert ((ratio - ratio[:, :1]).abs() < 1e-5).all() and (ratio >= 0.5 - 1e-6).all() and (ratio <= 2 + 1e-6).all()
    j = V.view(x, V.ViewAugmentation(yaw=False, tilt_deg=0.0, jitter_m=0.01, drop=0.0, scale_lo=1.0, scale_hi=1.0), g)
    assert ((j - x).abs().max() <= 0.03 + 1e-6) and ((j - x).abs().max() > 0)


def test_views_are_seeded():
    x, aug = _objects(4, 16), V.ViewAugmentation()
    a = V.two_views(x, aug, torch.Generator().manual_seed(3))
    b = V.two_views(x, aug, torch.Generator().manual_seed(3))
    c = V.two_views(x, aug, torch.Generator().manual_seed(4))
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1]) and not torch.equal(a[0], c[0])
    assert not torch.equal(a[0], a[1])


def test_retrieval_measures_known_answers():
    e = torch.eye(4)
    assert top1(e, e) == 1.0 and top1(e, e.roll(1, 0)) == 0.0
    pairs = np.array([[0, 1], [1, 0], [2, 2]])
    src = torch.eye(3)
    tgt = torch.eye(3)[[1, 0, 2]]  # target 0 is source 1's object, target 1 source 0's
    assert match_top1(src, tgt, pairs) == 1.0
    assert match_top1(src, torch.eye(3), pairs) == pytest.approx(1 / 3)
    # classes: source 0 and 1 are cars among two target cars (1/2 each), source 2 the only pole (1)
    assert class_top1(np.array([10, 10, 80]), np.array([10, 10, 80]), pairs) == pytest.approx((0.5 + 0.5 + 1) / 3)


def test_mutual_matches_of_a_known_motion():
    src = np.array([[0.0, 0, 0], [5, 0, 0], [10, 0, 0], [20, 0, 0]])
    T = np.eye(4)
    T[:3, 3] = [1.0, 0, 0]
    tgt = (src + [1.0, 0, 0])[[2, 0, 1]] + [[0.1, 0, 0], [0, 0.2, 0], [3.0, 0, 0]]  # the last one moved 3 m away
    cls = np.array([10, 10, 10, 80])
    m = mutual_matches(src, cls, tgt, cls[[2, 0, 1]], T, gate_m=1.0)
    assert m.tolist() == [[2, 0], [0, 1]]


def test_distinct_objects_drop_the_copies_of_padding():
    pts = torch.arange(2 * 3 * 2 * 3, dtype=torch.float32).reshape(2, 3, 2, 3)
    pts[0, 2] = pts[0, 0]  # a repeated node
    mask = torch.tensor([[True, True, True], [True, False, True]])
    assert distinct_objects(pts, mask).shape == (4, 2, 3)


TINY = ContrastiveConfig(dim=16, channels=(16, 16, 32), k=6, proj_dim=16, steps=100, batch_size=32, lr=3e-3)


def test_training_is_seeded():
    objs = _objects(32, 16)
    cfg = ContrastiveConfig(dim=8, channels=(8, 8), k=4, proj_dim=8, steps=3, batch_size=8)
    a, _ = fit_encoder(objs, None, cfg, seed=1)
    b, _ = fit_encoder(objs, None, cfg, seed=1)
    c, _ = fit_encoder(objs, None, cfg, seed=2)
    sa, sb, sc = a.state_dict(), b.state_dict(), c.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert any(not torch.equal(sa[k], sc[k]) for k in sa)
    init = make_simclr(cfg, 1).state_dict()
    assert any(not torch.equal(sa[k], init[k]) for k in sa)  # trained: the weights moved from their start


def test_a_trained_encoder_retrieves_the_other_view_better_than_an_untrained_one(tmp_path):
    train, held = _objects(96, 24, seed=0), _objects(40, 24, seed=1)
    logged = []
    model, fig = fit_encoder(train, held, TINY, seed=0, log=lambda m, s: logged.append(dict(m)),
                             checkpoint_dir=tmp_path / "enc")
    untrained = view_top1(make_simclr(TINY, 0).encoder, held, TINY.views(), seed=5)
    trained = view_top1(model.encoder, held, TINY.views(), seed=5)
    assert fig["val/top1_untrained"] == pytest.approx(view_top1(make_simclr(TINY, 0).encoder, held, TINY.views(), 0))
    assert trained > untrained + 0.1, (trained, untrained)
    assert any("val/top1" in m for m in logged) and list((tmp_path / "enc").glob("step-*.pt"))


class _Shape(torch.nn.Module):
    """A stand-in encoder whose embedding is the object's sorted spread (a perfect one for objects of distinct
    sizes), for the study's plumbing."""

    dim = 3

    def embed(self, x):
        return torch.nn.functional.normalize(x.std(1).sort(-1).values + torch.tensor([0.0, 1.0, 2.0]), dim=-1)


def test_the_study_counts_matched_objects_and_its_baselines():
    from bench.data.pairset import PairSet
    from bench.methods.contrastive.study import pair_rows, view_rows

    g = torch.Generator().manual_seed(0)
    N = 5
    src = torch.tensor([[0.0, 0, 0], [4, 0, 0], [8, 0, 0], [12, 0, 0], [0, 0, 0]])
    cls = torch.tensor([0, 0, 0, 1, 0])
    mask = torch.tensor([True, True, True, True, False])
    pts = torch.randn(N, 16, 3, generator=g) * torch.arange(1, N + 1).float()[:, None, None]  # distinct sizes
    order = torch.tensor([2, 0, 1, 3, 4])  # the target lists them in another order
    feat = torch.nn.functional.one_hot(cls, 2).float()
    ps = PairSet(src=src[None], tgt=src[order][None], src_mask=mask[None], tgt_mask=mask[order][None],
                 T_gt=torch.eye(4)[None], src_feat=feat[None], tgt_feat=feat[order][None], src_points=pts[None],
                 tgt_points=pts[order][None])
    (row,) = pair_rows({"s": ps}, {"shape": _Shape()})
    assert row["matched"] == 4 and row["targets"] == 4
    assert row["shape"] == 1.0 and row["shape+class"] == 1.0
    assert row["random features"] == pytest.approx(0.25)
    assert row["one-hot class"] == pytest.approx((3 * (1 / 3) + 1) / 4)  # three of one class, one alone
    (v,) = view_rows({"s": pts[:4]}, {"shape": _Shape(), "none": lambda name: None}, V.ViewAugmentation(drop=0.0))
    assert v["objects"] == 4 and v["chance"] == 0.25 and v["none"] is None and 0.0 <= v["shape"] <= 1.0
