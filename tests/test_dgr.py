"""DGR (bench/methods/dgr): mutual matches + minimum count, the safeguard, masking,
checkpoints, seeds, bad pairs and an overfit of 4 pairs."""
import dataclasses
import math

import pytest
import torch

from bench import geometry as G
from bench.api import FitContext
from bench.data.synthetic import DEFAULTS, make_split
from bench.factory import create
from bench.methods.dgr import DGR
from bench.methods.dgr.inputs import first_copies
from bench.methods.dgr.matching import min_count, mutual_matches, weighted_registration

torch.set_num_threads(1)

SMALL = {"hidden": 16, "blocks": 1, "inlier_hidden": 16, "inlier_blocks": 1, "k": 8, "inlier_k": 4,
         "val_every": 10**6, "checkpoint_every": 10**6, "log_every": 1}


def _cfg(n=16, **kw):
    return {**DEFAULTS, "num_points": n, "rotation_max_deg": 30.0, "translation_max_m": 5.0, **kw}


def _fit(steps=5, seed=0, pairs=None, **kw):
    m = create("dgr", **{**SMALL, "steps": steps, **kw})
    pairs = pairs if pairs is not None else make_split(_cfg(), 8, 3, "train")
    m.fit(pairs, None, FitContext(seed=seed, progress=False))
    return m


def _rot_errors(T, T_gt):
    T, T_gt = T.double(), T_gt.double()
    rte = (T[:, :3, 3] - T_gt[:, :3, 3]).norm(dim=-1)
    rre = G.rotation_angle_deg(T[:, :3, :3].transpose(1, 2) @ T_gt[:, :3, :3])
    return rte, rre


def _proper(T):
    R = T[:, :3, :3].double()
    eye = torch.eye(3, dtype=torch.float64).expand_as(R)
    return torch.allclose(R @ R.transpose(1, 2), eye, atol=1e-5) and torch.allclose(
        torch.det(R), torch.ones(R.shape[0], dtype=torch.float64), atol=1e-5)


# ----------------------------------------------------------------------------- matching


def test_mutual_matches_of_a_hand_built_feature_set():
    e = torch.eye(8)
    # sources 0-4 = e0..e4; source 5 leans towards e0 (its nearest target is t0, whose nearest
    # source is source 0: not mutual); targets are e0..e4 permuted plus padding
    src = torch.stack([e[0], e[1], e[2], e[3], e[4], torch.nn.functional.normalize(e[0] + 0.5 * e[5], dim=0)])[None]
    perm = torch.tensor([3, 0, 4, 1, 2])  # target j holds e[perm[j]]
    tgt = torch.cat([e[perm], e[5:6]])[None]  # last target (= e5, source 5's best) is padding
    sv = torch.ones(1, 6, dtype=torch.bool)
    tv = torch.tensor([[True] * 5 + [False]])
    m = mutual_matches(src, tgt, sv, tv, min_matches=3, min_fraction=0.0)
    inv = torch.argsort(perm)
    assert m.idx[0, :5].tolist() == inv.tolist()
    assert m.idx[0, 5].item() == int(inv[0])  # never the padded target
    assert m.mutual[0].tolist() == [True] * 5 + [False]
    assert m.selected[0].tolist() == [True] * 5 + [False]  # 5 mutual >= 3 needed: no top-up


def test_fewer_than_ten_mutual_matches_are_topped_up_by_similarity():
    e = torch.eye(8)
    a = 0.05 * torch.arange(1, 17, dtype=torch.float32)  # source i ~ e[i % 4] + a_i e4: similarity falls with i
    src = torch.nn.functional.normalize(e[torch.arange(16) % 4] + a[:, None] * e[4], dim=-1)[None]
    tgt = e[:4][None]
    sv = torch.ones(1, 16, dtype=torch.bool)
    tv = torch.ones(1, 4, dtype=torch.bool)
    m = mutual_matches(src, tgt, sv, tv, min_matches=10, min_fraction=0.1)
    assert m.mutual[0].nonzero()[:, 0].tolist() == [0, 1, 2, 3]  # the closest source per target
    assert m.selected[0].nonzero()[:, 0].tolist() == list(range(10))  # + the 6 most similar one-way matches
    # a masked source never counts, even if it is the most similar
    sv2 = sv.clone()
    sv2[0, 5] = False
    m2 = mutual_matches(src, tgt, sv2, tv, min_matches=10, min_fraction=0.1)
    assert m2.selected[0].nonzero()[:, 0].tolist() == [0, 1, 2, 3, 4, 6, 7, 8, 9, 10]
    # 10% of the points once that exceeds 10, capped at what is available
    assert min_count(torch.tensor([150, 64, 6]), 10, 0.1).tolist() == [15, 10, 6]


def test_duplicates_count_once():
    x = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [0.0, 0, 0], [2, 0, 0], [1, 0, 0]]])
    mask = torch.tensor([[True, True, True, False, True]])
    assert first_copies(x, mask)[0].tolist() == [True, True, False, False, False]


# ----------------------------------------------------------------------------- safeguard


def _rigid_pair(n=20, seed=0):
    g = torch.Generator().manual_seed(seed)
    src = torch.randn(1, n, 3, generator=g, dtype=torch.float64)
    T = G.make_transform(G.random_rotation(1, 40.0, generator=g, dtype=torch.float64),
                         torch.tensor([[0.3, -0.2, 0.1]], dtype=torch.float64))
    return src, G.apply_transform(T, src), T


def test_safeguard_on_all_zero_inlier_weights():
    src, tgt, T_gt = _rigid_pair()
    sel = torch.ones(1, 20, dtype=torch.bool)
    T, ok, info = weighted_registration(src, tgt, torch.zeros(1, 20, dtype=torch.float64), sel, sel)
    assert bool(info["safeguard"][0]) and bool(ok[0]) and _proper(T)
    assert torch.allclose(T, T_gt, atol=1e-9)  # unweighted Procrustes over all matches
    # degenerate: all points on a line -> still a proper rotation, ok False
    line = torch.linspace(-1, 1, 20, dtype=torch.float64)[None, :, None] * torch.tensor([1.0, 2.0, 3.0],
                                                                                        dtype=torch.float64)
    T2, ok2, info2 = weighted_registration(line, line + 1.0, torch.zeros(1, 20, dtype=torch.float64), sel, sel)
    assert bool(info2["safeguard"][0]) and not bool(ok2[0]) and _proper(T2) and torch.isfinite(T2).all()
    # nothing matched at all: identity, ok False
    none = torch.zeros(1, 20, dtype=torch.bool)
    T3, ok3, _ = weighted_registration(src, tgt, torch.zeros(1, 20, dtype=torch.float64), none, none)
    assert not bool(ok3[0]) and torch.allclose(T3, torch.eye(4, dtype=torch.float64)[None])


def test_weighted_path_ignores_clipped_outliers_and_low_weight_sums_trigger_the_safeguard():
    src, tgt, T_gt = _rigid_pair()
    tgt = tgt.clone()
    tgt[0, :5] += 3.0  # five outliers, confidence 0 (clipped)
    probs = torch.ones(1, 20, dtype=torch.float64)
    probs[0, :5] = 0.0
    sel = torch.ones(1, 20, dtype=torch.bool)
    T, ok, info = weighted_registration(src, tgt, probs, sel, sel, weight_floor=0.0)
    assert not bool(info["safeguard"][0]) and bool(ok[0])
    assert torch.allclose(T, T_gt, atol=1e-9)
    T, ok, info = weighted_registration(src, tgt, probs * 0.1, sel, sel, weight_floor=0.0, safeguard_wsum=2.0)
    assert bool(info["safeguard"][0]) and bool(ok[0]) and not torch.allclose(T, T_gt, atol=1e-3)


# ----------------------------------------------------------------------------- method


@pytest.mark.slow  # make test-slow (CI); the default run stays under 5 minutes
def test_overfits_four_pairs_and_recovers_their_transforms():
    pairs = make_split(_cfg(16), 4, 11, "train")
    logs = []
    m = create("dgr", **{**SMALL, "hidden": 32, "steps": 400, "batch_size": 4, "lr": 3e-3,
                                  "schedule": "cosine", "weight_decay": 0.0, "augment_rotation_deg": 0.0})
    m.fit(pairs, None, FitContext(seed=0, progress=False, log=lambda d, s: logs.append(dict(d))))
    start = logs[0]["loss"]
    with torch.no_grad():
        final, _ = m.loss(m.model, m.batch_of(pairs, slice(0, 4)), None)
    assert float(final) < 0.01 * start, (start, float(final))
    batch = pairs.batch(slice(0, 4))
    reg = m.register(batch)
    rte, rre = _rot_errors(reg.T_tgt_src, batch.T_gt)
    assert reg.ok.all() and rte.max() < 0.01 and rre.max() < 0.1, (rte, rre)


def test_padded_nodes_do_not_change_the_result():
    cfg = _cfg(24, fixed_nodes={"mode": "mask"}, overlap=0.7)
    pairs = make_split(cfg, 8, 5, "train")
    feat = lambda b, n: torch.nn.functional.one_hot(torch.randint(0, 3, (b, n)), 3).float()  # noqa: E731
    g = torch.Generator().manual_seed(0)
    m = _fit(steps=5, pairs=pairs)
    batch = pairs.batch(slice(0, 4))
    assert not batch.src_mask.all() and not batch.tgt_mask.all()
    batch = batch.replace(src_feat=feat(4, 24), tgt_feat=feat(4, 24))
    # a model that reads node features too: perturb the padded features as well
    m_feat = _fit(steps=5, pairs=dataclasses.replace(pairs, src_feat=feat(8, 24), tgt_feat=feat(8, 24)),
                  use_features=True)
    for method in (m, m_feat):
        ref = method.register(batch).T_tgt_src
        sm, tm = batch.src_mask, batch.tgt_mask
        src = torch.where(sm[..., None], batch.src, 1e4 * torch.randn(batch.src.shape, generator=g))
        tgt = torch.where(tm[..., None], batch.tgt, torch.full_like(batch.tgt, float("nan")))
        sf = torch.where(sm[..., None], batch.src_feat, torch.rand(batch.src_feat.shape, generator=g))
        out = method.register(batch.replace(src=src, tgt=tgt, src_feat=sf)).T_tgt_src
        assert torch.allclose(out, ref, atol=1e-5, rtol=0)


def test_checkpoint_round_trip_gives_identical_predictions(tmp_path):
    m = _fit(steps=5)
    path = tmp_path / "dgr.pt"
    torch.save(m.state_dict(), path)
    fresh = create("dgr", **{**SMALL, "steps": 5})
    fresh.load_state_dict(torch.load(path, weights_only=True))
    batch = make_split(_cfg(), 4, 9, "test").batch(slice(0, 4))
    assert torch.equal(m.register(batch).T_tgt_src, fresh.register(batch).T_tgt_src)


def test_same_seed_same_weights_other_seed_different():
    a, b, c = _fit(steps=4, seed=0), _fit(steps=4, seed=0), _fit(steps=4, seed=1)
    sa, sb, sc = a.state_dict()["model"], b.state_dict()["model"], c.state_dict()["model"]
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert any(not torch.equal(sa[k], sc[k]) for k in sa)


def test_bad_pairs_give_identity_and_ok_false_without_touching_the_others():
    m = _fit(steps=3)
    batch = make_split(_cfg(), 4, 9, "test").batch(slice(0, 4))
    src = batch.src.clone()
    src[1, 3] = float("nan")  # a non-finite real point
    src[2] = 5.0  # a degenerate cloud: all points identical
    reg = m.register(batch.replace(src=src))
    ref = m.register(batch.select([0, 3]))
    assert reg.ok.tolist()[1:3] == [False, False] and torch.isfinite(reg.T_tgt_src).all() and _proper(reg.T_tgt_src)
    assert torch.equal(reg.T_tgt_src[1], torch.eye(4)) and torch.equal(reg.T_tgt_src[2], torch.eye(4))
    assert torch.allclose(reg.T_tgt_src[[0, 3]], ref.T_tgt_src, atol=1e-6)


def test_paper_preset_builds_a_larger_model():
    from bench.config import method_config

    quick = DGR(**method_config("dgr", "quick"))
    paper = DGR(**method_config("dgr", "paper"))
    n = lambda m: sum(p.numel() for p in m.make_model(m.model_args(None)).parameters())  # noqa: E731
    assert n(paper) > 10 * n(quick)
    assert paper.hparams["feat_out"] == 32 and "FCGF" in DGR.__doc__.splitlines()[0] and "FCGF" in DGR.prepares
    assert math.isfinite(n(paper))
