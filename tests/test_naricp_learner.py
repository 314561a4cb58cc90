"""The learner options of issue 25 (each a difference between our learner and CLRS's, or a setting
beyond both): known answers for the new loss and decoder, padding invariance with them on, soft hint
re-prediction passing gradients through the fed-back hints, the pdist unit and the one-step floor."""
from __future__ import annotations

import pytest
import torch

from bench.api import BenchError
from bench.data.synthetic import DEFAULTS, make_split
from bench.icp import TeacherConfig, run_icp
from bench.methods.naricp.decoders import _PointerHead
from bench.methods.naricp.losses import pointer_loss
from bench.methods.naricp.model import NARConfig, NARModel
from bench.factory import create

torch.set_num_threads(1)

#: every learner option away from its default at once
OPTIONS = dict(pointer_head="clrs", adj_loss="ce", hint_repred_mode="soft", pdist_unit="nn", graph_alpha=1.0,
               zero_init_offsets=True)


def _batch(n=3, points=10, seed=0, mode="mask"):
    cfg = dict(DEFAULTS, num_points=points, rotation_max_deg=30.0, translation_max_m=5.0, overlap=0.8,
               fixed_nodes={"mode": mode})
    return make_split(cfg, n, seed, "t").batch(slice(0, n))


def test_pointer_loss_is_the_cross_entropy_of_each_targets_softmax_over_its_real_sources():
    g = torch.Generator().manual_seed(0)
    B, N, M = 2, 5, 4
    logits = torch.randn(B, N, M, generator=g)
    sm = torch.tensor([[1, 1, 1, 0, 0], [1, 1, 1, 1, 1]], dtype=torch.bool)
    tm = torch.tensor([[1, 1, 1, 0], [1, 1, 1, 1]], dtype=torch.bool)
    true = torch.tensor([[2, 0, 1, 0], [4, 4, 0, 3]])
    y = torch.zeros(B, N, M)
    y.scatter_(1, true[:, None], 1.0)
    y = y * tm[:, None]
    got = pointer_loss(logits, y, sm, tm)
    for b in range(B):
        n, m = int(sm[b].sum()), int(tm[b].sum())
        ref = torch.nn.functional.cross_entropy(logits[b, :n, :m].T, true[b, :m])
        torch.testing.assert_close(got[b], ref)


def test_clrs_pointer_head_is_clrs_node_pointer_formula():
    torch.manual_seed(0)
    B, N, M, D, E, H = 2, 3, 4, 6, 5, 7
    head = _PointerHead(D, E, H, query="tgt")
    hs, ht, e = torch.randn(B, N, D), torch.randn(B, M, D), torch.randn(B, N, M, E)
    out = head(hs, ht, e)
    for b in range(B):
        for i in range(N):
            for j in range(M):  # target j points at source i: w . max(p1(h_j), p2(h_i) + p3(e_ij)) + b
                m = torch.maximum(head.p1(ht[b, j]), head.p2(hs[b, i]) + head.p3(e[b, i, j]))
                torch.testing.assert_close(out[b, i, j], head.p4(m)[0])
    # unlike the additive head, the node terms do not cancel out of a softmax over the sources
    hs2 = hs.clone()
    hs2[:, 0] += 3.0
    assert not torch.allclose(torch.softmax(head(hs2, ht, e), 1)[:, 1:], torch.softmax(out, 1)[:, 1:])


def test_every_option_keeps_padding_out_of_the_real_nodes():
    torch.manual_seed(0)
    b = _batch()
    assert (~b.src_mask).any() and (~b.tgt_mask).any()
    model = NARModel(NARConfig(hidden=16, plus=True, out_positions="pointer", **OPTIONS)).eval()
    g = torch.Generator().manual_seed(5)
    junk = lambda x, m: torch.where(m[..., None], x, 1e3 * torch.randn(x.shape, generator=g))  # noqa: E731
    b2 = b.replace(src=junk(b.src, b.src_mask), tgt=junk(b.tgt, b.tgt_mask))
    r1, r2 = model.rollout(b, 5), model.rollout(b2, 5)
    em = b.src_mask[:, :, None] & b.tgt_mask[:, None, :]
    torch.testing.assert_close(r1["adj"][em], r2["adj"][em], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(r1["src_final"][b.src_mask], r2["src_final"][b.src_mask], atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize("mode,reaches", [("detach", False), ("soft", True)])
def test_soft_hint_repred_lets_a_later_steps_loss_reach_an_earlier_steps_decoder(mode, reaches):
    """CLRS's ``hint_repred_mode='soft'`` feeds the decoded hints back with their gradients: the
    loss of step 2 then reaches the distance decoder of step 1, which only feeds the next step."""
    torch.manual_seed(0)
    b = _batch(mode="repeat")
    tr = run_icp(b, TeacherConfig(max_iterations=3, hints="P12"))
    model = NARModel(NARConfig(hidden=8, max_iterations=3, hint_repred_mode=mode))
    # only the step-0 decoders' outputs enter the next step; zero every loss but the later steps' src term
    loss, _ = model.training_loss(b, tr, 0.0, torch.Generator().manual_seed(0))
    model.zero_grad()
    loss.backward()
    g = model.decoders.heads["dist"].l3.weight.grad
    # the dist decoder is trained directly too, so compare against a run whose dist loss cannot flow back:
    # under "detach" its gradient is the direct term only; under "soft" the fed-back path adds to it
    model2 = NARModel(NARConfig(hidden=8, max_iterations=3, hint_repred_mode="detach"))
    model2.load_state_dict(model.state_dict())
    loss2, _ = model2.training_loss(b, tr, 0.0, torch.Generator().manual_seed(0))
    model2.zero_grad()
    loss2.backward()
    torch.testing.assert_close(loss, loss2)  # the same numbers forward
    assert (not torch.allclose(g, model2.decoders.heads["dist"].l3.weight.grad)) == reaches


def test_the_defaults_are_the_behaviour_before_the_options():
    """Every option at its default computes what the model computed before it existed (the
    other tests of the model pin those numbers); and each option changes the loss."""
    torch.manual_seed(0)
    b = _batch(mode="repeat")
    tr = run_icp(b, TeacherConfig(max_iterations=3, hints="P12"))
    base = NARModel(NARConfig(hidden=8, max_iterations=3, alpha=100.0))
    ref, _ = base.training_loss(b, tr, 0.0, None)
    for k, v in OPTIONS.items():
        if k == "hint_repred_mode":
            continue  # the same forward numbers (the test above)
        m = NARModel(NARConfig(hidden=8, max_iterations=3, alpha=100.0, **{k: v}))
        if k == "zero_init_offsets":  # an initialisation: an untrained model predicts no move
            r = m.eval().rollout(b, 3)
            torch.testing.assert_close(r["trace"], b.src[:, None].expand_as(r["trace"]), atol=1e-4, rtol=0)
            continue
        state = {n: p for n, p in base.state_dict().items() if n in m.state_dict() and
                 m.state_dict()[n].shape == p.shape}
        m.load_state_dict(state, strict=False)
        loss, _ = m.training_loss(b, tr, 0.0, None)
        assert float(loss.detach()) != float(ref.detach()), k


def test_bad_option_values_are_refused_with_the_field_named():
    for k, v in [("pointer_head", "bilinear"), ("adj_loss", "focal"), ("hint_repred_mode", "hard"),
                 ("pdist_unit", "metres")]:
        with pytest.raises(ValueError, match=k):
            NARModel(NARConfig(hidden=8, **{k: v}))
    with pytest.raises(ValueError, match="adj_decoder"):
        NARModel(NARConfig(hidden=8, adj_loss="ce", adj_decoder="mask"))


def test_icp_one_step_is_the_teachers_first_iteration():
    b = _batch(n=4, points=16, mode="repeat")
    floor = create("icp_one_step")
    assert floor.kind == "floor"
    r = floor.register(b)
    tr = run_icp(b.replace(T_gt=None, adj_gt=None), TeacherConfig(max_iterations=10, hints="P2"))
    torch.testing.assert_close(r.T_tgt_src, tr.T_h[:, 1], atol=1e-5, rtol=0)
    with pytest.raises(BenchError, match="icp_one_step.*max_iterations is 1"):
        create("icp_one_step", max_iterations=2)


def test_the_reference_learner_is_listed_as_unavailable_with_the_install_command_without_the_extra(monkeypatch):
    import importlib.util

    from bench.methods.nar_clrs_reference import method as ref

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "clrs" else real(name, *a))
    why = ref.NARCLRSReference.unavailable()
    assert "clrs" in why and "pip install -e '.[clrs]'" in why
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: object())
    assert ref.NARCLRSReference.unavailable() == ""
    with pytest.raises(ValueError, match="P2P-ICP"):
        ref.NARCLRSReference(hints="P12")
