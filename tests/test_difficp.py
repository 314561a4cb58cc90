"""DiffICP (bench/methods/difficp): it overfits four pairs, padding and repeated nodes change
nothing, checkpoints round-trip, seeds decide the weights, and its components (the BCE
target, the masked soft match, the invariant channels, the bad-pair fallback) do what they say."""
from __future__ import annotations

import io
import math

import pytest
import torch

from bench import geometry as G
from bench import metrics as M
from bench.api import FitContext
from bench.config import method_config
from bench.data.synthetic import DEFAULTS, make_split
from bench.methods.difficp import DiffICP
from bench.methods.difficp import inputs as I
from bench.methods.difficp.method import correspondence_bce, correspondence_target, fold

torch.set_num_threads(1)

FAST = {"hidden": 16, "steps": 20, "batch_size": 4, "val_every": 10**6, "checkpoint_every": 10**6}


def _pairs(n=8, points=16, seed=0, **over):
    cfg = dict(DEFAULTS, num_points=points, rotation_max_deg=30.0, translation_max_m=3.0, **over)
    return make_split(cfg, n, seed, "train")


def _method(**over) -> DiffICP:
    return DiffICP(**{**method_config("difficp", "quick"), **over})


def _fitted(seed=0, **over) -> DiffICP:
    m = _method(**{**FAST, **over})
    m.fit(_pairs(), None, FitContext(seed=seed, progress=False))
    return m


def _built(train=None, **over) -> DiffICP:
    """A model with fresh (untrained) weights: enough for properties that hold for any weights."""
    m = _method(**{**FAST, **over})
    torch.manual_seed(0)
    m.model_args_ = dict(m.model_args(train if train is not None else _pairs(2)))
    m.model = m.make_model(m.model_args_)
    m.model.eval()
    return m


@pytest.mark.slow  # make test-slow (CI); the default run stays under 5 minutes
def test_overfits_four_pairs_and_recovers_their_transforms():
    pairs = _pairs(n=4)
    m = _method(hidden=32, steps=700, lr=1e-2, batch_size=4, augment_rotation_deg=0.0, augment_drop=0.0,
                val_every=10**6, checkpoint_every=10**6, log_every=1)
    curve = []
    m.fit(pairs, None, FitContext(seed=0, progress=False, log=lambda d, s: curve.append(d["loss"]) if "loss" in d else None))
    assert len(curve) == 700
    assert curve[-1] < 0.01 * curve[0], (curve[0], curve[-1])
    b = pairs.batch(slice(0, 4))
    reg = m.register(b)
    assert bool(reg.ok.all())
    assert float(M.rte_m(reg.T_tgt_src, b.T_gt).max()) < 0.01
    assert float(M.rre_deg(reg.T_tgt_src, b.T_gt).max()) < 0.1


def test_padded_nodes_change_nothing():
    pairs = _pairs(n=3, points=24, overlap=0.6, fixed_nodes={"mode": "mask"})
    b = pairs.batch(slice(0, 3))
    sm, tm = b.masks()
    assert not bool(sm.all()) and not bool(tm.all())  # the crop left padded slots
    m = _built(pairs)
    T = m.register(b).T_tgt_src
    g = torch.Generator().manual_seed(3)
    far = b.replace(src=torch.where(sm[..., None], b.src, torch.full_like(b.src, 1e4)),
                    tgt=torch.where(tm[..., None], b.tgt, -1e4 * torch.ones_like(b.tgt)))
    noise = b.replace(src=torch.where(sm[..., None], b.src, 100 * torch.randn(b.src.shape, generator=g)),
                      tgt=torch.where(tm[..., None], b.tgt, torch.full_like(b.tgt, float("nan"))))
    for other in (far, noise):
        assert torch.allclose(m.register(other).T_tgt_src, T, atol=1e-5)


def test_repeated_nodes_count_once():
    pairs = _pairs(n=3, points=24, overlap=0.6, fixed_nodes={"mode": "mask"})
    b = pairs.batch(slice(0, 3))
    sm, tm = b.masks()
    m = _built(pairs)
    T = m.register(b).T_tgt_src
    # fill every padded slot with a copy of the first real point and call it real ("repeat" mode)
    first_s = b.src[torch.arange(3), sm.long().argmax(1)][:, None]
    first_t = b.tgt[torch.arange(3), tm.long().argmax(1)][:, None]
    rep = b.replace(src=torch.where(sm[..., None], b.src, first_s.expand_as(b.src)),
                    tgt=torch.where(tm[..., None], b.tgt, first_t.expand_as(b.tgt)),
                    src_mask=torch.ones_like(sm), tgt_mask=torch.ones_like(tm))
    assert torch.allclose(m.register(rep).T_tgt_src, T, atol=1e-5)


def test_checkpoint_round_trip_predicts_the_same():
    m = _fitted()
    b = _pairs(n=4, seed=5).batch(slice(0, 4))
    buf = io.BytesIO()
    torch.save(m.state_dict(), buf)
    buf.seek(0)
    fresh = _method(**FAST)
    fresh.load_state_dict(torch.load(buf, weights_only=True))
    assert torch.equal(fresh.register(b).T_tgt_src, m.register(b).T_tgt_src)


def test_the_seed_decides_the_weights():
    a, b, c = _fitted(seed=0), _fitted(seed=0), _fitted(seed=1)
    wa, wb, wc = (torch.cat([p.detach().flatten() for p in x.model.parameters()]) for x in (a, b, c))
    assert torch.equal(wa, wb)
    assert not torch.allclose(wa, wc)


def test_bce_target_is_the_nearest_target_of_the_gt_moved_source_or_adj_gt():
    b = _pairs(n=2).batch(slice(0, 2))
    sm, tm = b.masks()
    vs, rs = I.first_copies(b.src, sm)
    vt, rt = I.first_copies(b.tgt, tm)
    assert bool(vs.all()) and bool(vt.all())  # no repeated points in this pair
    _, idx = G.nearest_neighbor(G.apply_transform(b.T_gt, b.src), b.tgt, ref_mask=tm)
    want = torch.zeros_like(b.adj_gt).scatter_(-1, idx[..., None], True)
    got = correspondence_target(b.replace(adj_gt=None), vs, vt, rs, rt)
    assert torch.equal(got, want) and bool((got.sum(-1) == 1).all())
    # with adj_gt, the target is adj_gt (a known pair: the target is the moved source, shuffled)
    assert torch.equal(correspondence_target(b, vs, vt, rs, rt), b.adj_gt)
    assert torch.equal(correspondence_target(b, vs, vt, rs, rt, gate_m=1.0), b.adj_gt)  # exact pairs: 0 m apart
    perm = b.adj_gt.float().argmax(-1)  # one-to-one here: the shuffled order
    assert torch.equal(perm, idx)


def test_repeated_points_fold_onto_their_first_copy():
    x = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [0, 0, 0], [2, 0, 0]]])
    mask = torch.tensor([[True, True, True, False]])
    valid, rep = I.first_copies(x, mask)
    assert valid.tolist() == [[True, True, False, False]] and rep.tolist() == [[0, 1, 0, 3]]
    adj = torch.zeros(1, 4, 4, dtype=torch.bool)
    adj[0, 2, 2] = True  # the copy of point 0 matched with the copy of target 0
    assert fold(adj, rep, rep).nonzero().tolist() == [[0, 0, 0]]


def test_soft_match_puts_no_mass_on_padded_targets():
    pairs = _pairs(n=3, points=24, overlap=0.6, fixed_nodes={"mode": "mask"})
    b = pairs.batch(slice(0, 3))
    m = _built(pairs)
    with torch.no_grad():
        out = m.forward(m.model, b)
    p = out["log_p"].exp()
    _, tm = b.masks()
    assert bool((~tm).any())
    assert float(p.masked_select(~tm[:, None, :].expand_as(p)).abs().max()) == 0.0
    vs = out["valid_src"]
    assert torch.allclose(p.sum(-1)[vs], torch.ones(int(vs.sum())), atol=1e-5)
    assert bool((out["conf"][~vs] == 0).all()) and bool(((out["conf"] > 0) & (out["conf"] < 1))[vs].all())


def test_bce_is_small_for_the_right_match_and_large_for_the_wrong_one():
    y = torch.eye(3, dtype=torch.bool)[None]
    valid = torch.ones(1, 3, dtype=torch.bool)
    good = torch.log(torch.eye(3)[None] * 0.998 + 0.001)
    bad = torch.log(torch.eye(3)[None].roll(1, -1) * 0.998 + 0.001)
    conf = torch.full((1, 3), 0.999)
    assert float(correspondence_bce(good, conf, y, valid, valid)) < 0.01
    assert float(correspondence_bce(bad, conf, y, valid, valid)) > 5.0


def test_invariant_channels_are_rotation_and_translation_invariant():
    g = torch.Generator().manual_seed(0)
    x = torch.rand(1, 20, 3, generator=g) * 40
    valid = torch.ones(1, 20, dtype=torch.bool)
    R = G.axis_angle_to_matrix(torch.tensor([[0.3, -1.0, 0.5]]), torch.tensor([math.radians(45.0)]))
    T = G.make_transform(R, torch.tensor([[5.0, -3.0, 2.0]]))
    y = G.apply_transform(T, x)

    def chans(p, inputs):
        c, r = I.centre_scale(p, valid)
        return I.descriptors(p, valid, c, r, inputs, 6)

    assert torch.allclose(chans(x, "dist+knn"), chans(y, "dist+knn"), atol=1e-4)
    assert not torch.allclose(chans(x, "xyz"), chans(y, "xyz"), atol=1e-2)
    assert I.channels("xyz+dist+knn+rel", 8) == 3 + 1 + 8 + 24
    with pytest.raises(ValueError):
        I.channels("xyz+colour", 8)


def test_a_bad_pair_gets_the_identity_and_the_others_are_registered():
    b = _pairs(n=3).batch(slice(0, 3))
    m = _built()
    T = m.register(b).T_tgt_src
    src = b.src.clone()
    src[0, 5] = float("nan")  # NaN in a real point
    src[1] = 7.0  # a degenerate cloud: every point the same
    reg = m.register(b.replace(src=src))
    assert reg.ok.tolist() == [False, False, True]
    assert torch.equal(reg.T_tgt_src[:2], torch.eye(4).expand(2, 4, 4))
    assert torch.allclose(reg.T_tgt_src[2], T[2], atol=1e-5)


def test_paper_preset_is_about_25k_parameters():
    m = DiffICP(**method_config("difficp", "paper"))
    m.model_args_ = dict(m.model_args(_pairs(2)))
    m.model = m.make_model(m.model_args_)
    assert 20_000 < m.num_parameters() < 32_000
    assert m.kind == "learned" and m.teacher is None and m.prepares


def test_use_features_encodes_the_node_features():
    from dataclasses import replace

    pairs = _pairs(n=4)
    g = torch.Generator().manual_seed(0)
    feat = torch.nn.functional.one_hot(torch.randint(0, 3, pairs.src.shape[:2], generator=g), 3).float()
    pairs = replace(pairs, src_feat=feat, tgt_feat=feat.flip(1))
    on, off = _method(**{**FAST, "steps": 2, "use_features": True}), _method(**{**FAST, "steps": 2})
    for m in (on, off):
        m.fit(pairs, None, FitContext(seed=0, progress=False))
    assert on.model_args_["feat_dim"] == 3 and off.model_args_["feat_dim"] == 0
    b = pairs.batch(slice(0, 4))
    T = on.register(b).T_tgt_src
    assert torch.isfinite(T).all()
    other = on.register(b.replace(src_feat=1 - b.src_feat)).T_tgt_src
    assert not torch.allclose(other, T)  # the features are read
