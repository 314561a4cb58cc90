"""NAR-*ICP model: exact triplets, padding has no influence, learning, termination."""
from __future__ import annotations

import pytest
import torch

from bench.data.synthetic import DEFAULTS, make_split
from bench.icp import TeacherConfig, run_icp
from bench.methods.naricp.model import NARConfig, NARModel
from bench.methods.naricp.processors import PROCESSORS, TripletMPNN
from bench.perf.naive_processor import NaiveDenseTripletMPNN

torch.set_num_threads(1)


def pairs(n=4, points=12, seed=0, rot=30.0, **kw):
    return make_split(dict(DEFAULTS, num_points=points, rotation_max_deg=rot, translation_max_m=5.0, **kw),
                      n, seed, "t")


def test_factorised_triplets_equal_the_naive_dense_ones():
    torch.manual_seed(0)
    B, N, M, H = 3, 6, 5, 16
    core = TripletMPNN(H)
    naive = NaiveDenseTripletMPNN(core)
    sm = torch.ones(B, N, dtype=torch.bool)
    tm = torch.ones(B, M, dtype=torch.bool)
    sm[1, 4:] = False
    tm[2, 3:] = False
    em = (sm[:, :, None] & tm[:, None, :])[..., None]
    args = (torch.randn(B, N + M, H), torch.randn(B, N, M, H) * em, torch.randn(B, H), torch.randn(B, N + M, H), sm, tm)
    h1, e1 = core(*args)
    h2, e2 = naive(*args)
    torch.testing.assert_close(h1, h2, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(e1 * em, e2 * em, atol=1e-5, rtol=1e-5)


def _padded_batch():
    ps = pairs(3, points=10, seed=1, fixed_nodes={"mode": "mask"}, overlap=0.6)
    b = ps.batch(slice(0, 3))
    assert (~b.src_mask).any() and (~b.tgt_mask).any()
    return b


@pytest.mark.parametrize("processor,options", [(p, {}) for p in sorted(PROCESSORS)] + [
    ("triplet_mpnn", {"descriptor_edges": True, "out_positions": "pointer"}),
    ("mpnn", {"descriptor_edges": True, "out_positions": "pointer"})])
def test_padded_nodes_have_no_influence(processor, options):
    torch.manual_seed(0)
    b = _padded_batch()
    model = NARModel(NARConfig(hidden=16, processor=processor, plus=True, feat_dim=2, descriptor_k=3,
                               **options)).eval()
    g = torch.Generator().manual_seed(5)
    feat_s, feat_t = torch.randn(*b.src.shape[:2], 2, generator=g), torch.randn(*b.tgt.shape[:2], 2, generator=g)
    b = b.replace(src_feat=feat_s, tgt_feat=feat_t)
    junk = lambda x, m: torch.where(m[..., None], x, 1e3 * torch.randn(x.shape, generator=g))  # noqa: E731
    b2 = b.replace(src=junk(b.src, b.src_mask), tgt=junk(b.tgt, b.tgt_mask),
                   src_feat=junk(feat_s, b.src_mask), tgt_feat=junk(feat_t, b.tgt_mask))
    r1, r2 = model.rollout(b, 6), model.rollout(b2, 6)
    sm, tm = b.src_mask, b.tgt_mask
    torch.testing.assert_close(r1["src_final"][sm], r2["src_final"][sm], atol=1e-4, rtol=1e-4)
    em = sm[:, :, None] & tm[:, None, :]
    torch.testing.assert_close(r1["adj"][em], r2["adj"][em], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(r1["stop_prob"], r2["stop_prob"], atol=1e-5, rtol=1e-5)
    assert torch.equal(r1["steps"], r2["steps"])
    assert (r1["adj"][~em] == 0).all()


def _traj(b, **kw):
    return run_icp(b, TeacherConfig(**{"max_iterations": 3, **kw}))


def test_loss_falls_on_a_tiny_set():
    torch.manual_seed(0)
    b = pairs(4, points=8, seed=2).batch(slice(0, 4))
    tr = _traj(b, max_iterations=2)
    model = NARModel(NARConfig(hidden=16, max_iterations=2))
    opt = torch.optim.Adam(model.parameters(), 5e-3)
    first = None
    for _ in range(15):
        loss, _ = model.training_loss(b, tr, 0.1, torch.Generator().manual_seed(0))
        first = float(loss.detach()) if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss) < 0.5 * first


@pytest.mark.slow
def test_one_trajectory_overfits_and_termination_fires_at_the_teachers_end():
    torch.manual_seed(0)
    b = pairs(1, seed=3).batch(slice(0, 1))
    tr = _traj(b)
    model = NARModel(NARConfig(hidden=32, max_iterations=3))
    opt = torch.optim.Adam(model.parameters(), 3e-3)
    first = None
    for _ in range(200):
        loss, met = model.training_loss(b, tr, 0.0)
        first = float(loss.detach()) if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss) < 0.01 * first, met
    r = model.rollout(b, max_steps=20)
    # learned stop: fires (well before the cap) exactly where the teacher stopped
    assert int(r["steps"][0]) == int(tr.lengths[0]) - 1
    assert (r["stop_prob"][0, :-1] < 0.5).all() and r["stop_prob"][0, -1] > 0.5


def test_each_pair_stops_at_its_own_step_and_the_cap_holds():
    torch.manual_seed(0)
    b = pairs(3, seed=4).batch(slice(0, 3))
    model = NARModel(NARConfig(hidden=16, plus=True)).eval()
    # a stop head that fires for everything: one hint step, plus the ground-truth step
    with torch.no_grad():
        model.decoders.heads["stop"].l2.bias.copy_(torch.tensor([-100.0, 100.0]))
    r = model.rollout(b, max_steps=9)
    assert r["hint_steps"].tolist() == [1, 1, 1] and r["steps"].tolist() == [2, 2, 2]
    with torch.no_grad():
        model.decoders.heads["stop"].l2.bias.copy_(torch.tensor([100.0, -100.0]))
    r = model.rollout(b, max_steps=9)
    assert r["hint_steps"].tolist() == [9, 9, 9]
    r = model.rollout(b, n_steps=torch.tensor([2, 5, 3]))  # NAR-CLRS: the teacher's lengths
    assert r["hint_steps"].tolist() == [2, 5, 3] and r["steps"].tolist() == [3, 6, 4]


def test_plus_model_trains_its_ground_truth_step():
    torch.manual_seed(0)
    b = pairs(2, seed=5).batch(slice(0, 2))
    tr = _traj(b)
    loss, met = NARModel(NARConfig(hidden=16, plus=True, max_iterations=3)).training_loss(b, tr, 0.1)
    assert "loss_gt" in met and met["loss_gt"] > 0
    _, met0 = NARModel(NARConfig(hidden=16, plus=False, max_iterations=3)).training_loss(b, tr, 0.1)
    assert "loss_gt" not in met0


def test_gradient_checkpointing_gives_the_same_loss_and_gradients():
    b = pairs(2, points=8, seed=6).batch(slice(0, 2))
    tr = _traj(b, max_iterations=2)
    grads = []
    for ck in (False, True):
        torch.manual_seed(0)
        model = NARModel(NARConfig(hidden=8, max_iterations=2, plus=True, grad_checkpoint=ck))
        loss, _ = model.training_loss(b, tr, 0.5, torch.Generator().manual_seed(1))
        loss.backward()
        grads.append((float(loss), [p.grad.clone() for p in model.parameters()]))
    assert abs(grads[0][0] - grads[1][0]) < 1e-6
    for g0, g1 in zip(grads[0][1], grads[1][1]):
        torch.testing.assert_close(g0, g1, atol=1e-5, rtol=1e-4)


def test_pointer_positions_put_every_source_node_on_a_target_node():
    torch.manual_seed(0)
    b = _padded_batch()
    model = NARModel(NARConfig(hidden=16, plus=True, descriptor_k=3, descriptor_edges=True,
                               out_positions="pointer")).eval()
    r = model.rollout(b, 4)
    sm, tm = b.masks()
    d = torch.cdist(r["src_final"], b.tgt).masked_fill(~tm[:, None, :], float("inf")).amin(2)
    w = r["weights"]
    assert (w[~sm] == 0).all() and (w[sm] > 0).all() and (w <= 1).all()
    for i in range(b.batch_size):
        on_targets = bool((d[i][sm[i]] < 1e-4).all())  # argmax decoding: on a real target node, never on padding
        named = len(set(torch.cdist(r["src_final"][i][sm[i]], b.tgt[i]).argmin(1).tolist())) if on_targets else 0
        # ... or, where the argmax names fewer than 3 distinct targets, the current moved source, weighted alike
        assert (on_targets and named >= 3) or bool((w[i][sm[i]] == 1).all()), i
    with pytest.raises(ValueError, match="out_positions"):
        NARModel(NARConfig(hidden=8, out_positions="nearest"))
    with pytest.raises(ValueError, match="descriptor_k"):
        NARModel(NARConfig(hidden=8, descriptor_edges=True))


def test_descriptor_differences_vanish_at_the_true_correspondences_whatever_the_motion():
    from bench.geometry import apply_transform, make_transform, random_rotation
    from bench.methods.naricp.graph import shape_descriptor

    g = torch.Generator().manual_seed(1)
    src = torch.rand(2, 12, 3, generator=g) * 80 - 40
    perm = torch.randperm(12, generator=g)
    T = make_transform(random_rotation(2, 180, generator=g), torch.randn(2, 3, generator=g) * 5)
    tgt = apply_transform(T, src)[:, perm]
    m = torch.ones(2, 12, dtype=torch.bool)
    one = torch.ones(2)
    d_src, d_tgt = shape_descriptor(src, m, 4, one), shape_descriptor(tgt, m, 4, one)
    diff = (d_src[:, :, None] - d_tgt[:, None, :]).abs().sum(-1)  # what the edge probe encodes
    true = diff[:, perm, torch.arange(12)]  # source perm[j] is target j
    assert true.max() < 1e-3
    assert (diff + 1e9 * torch.eye(12)[perm].T[None]).amin() > 1e-2  # every wrong pair differs
