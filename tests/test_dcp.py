"""DCP (bench/methods/dcp): the input-aware EdgeConv graph, masking, the normalisation
round trip, overfitting, checkpoints, seeds and bad pairs."""
import copy
import io

import pytest
import torch

from bench import geometry as G
from bench.api import FitContext, PairBatch
from bench.data.synthetic import make_split
from bench.methods.dcp import DCP
from bench.methods.dcp.layers import DGCNN, MaskedBatchNorm, neighbourhood
from bench.methods.dcp.model import normalise, to_metres, to_normalised

torch.set_num_threads(1)

TINY = dict(hidden=16, channels=[8, 8, 16, 16], k=4, n_heads=2, ff_dims=32, iterations=2, batch_size=4,
            val_every=1000, checkpoint_every=1000, lr=1e-3)


def _cfg(n=12, mode="mask", extent=5.0, rot=30.0, trans=2.0):
    return {"num_points": n, "extent_m": extent, "rotation_max_deg": rot, "translation_max_m": trans,
            "noise_std_m": 0.0, "outlier_fraction": 0.0, "overlap": 1.0, "fixed_nodes": {"mode": mode},
            "direction": "tgt_to_src"}


def _padded_batch(B=3, n_real=(5, 9, 12), N=16, seed=0):
    """``B`` pairs with ``n_real[b]`` real points each, padded to ``N`` with garbage."""
    g = torch.Generator().manual_seed(seed)
    src = (torch.rand(B, N, 3, generator=g) * 2 - 1) * 10
    R = G.random_rotation(B, 30.0, generator=g)
    T = G.make_transform(R, torch.randn(B, 3, generator=g))
    tgt = G.apply_transform(T, src)
    perm = torch.stack([torch.randperm(N, generator=g) for _ in range(B)])
    mask = torch.arange(N)[None] < torch.tensor(n_real)[:, None]
    tgt, tmask = torch.gather(tgt, 1, perm[..., None].expand(-1, -1, 3)), torch.gather(mask, 1, perm)
    return PairBatch(src=src, tgt=tgt, src_mask=mask, tgt_mask=tmask, T_gt=T)


def _fit(method, pairs, seed=0):
    method.fit(pairs, None, FitContext(seed=seed, device="cpu", progress=False))
    return method


def _errors(T, T_gt):
    rte = (T[:, :3, 3] - T_gt[:, :3, 3]).norm(dim=-1)
    rre = G.rotation_angle_deg(T[:, :3, :3].transpose(1, 2) @ T_gt[:, :3, :3])
    return rte, rre


# ----------------------------------------------------------------------------- components


def test_edgeconv_k_stays_within_real_points_and_never_names_padding():
    g = torch.Generator().manual_seed(0)
    x = torch.rand(2, 12, 3, generator=g) * 10
    mask = torch.zeros(2, 12, dtype=torch.bool)
    mask[0, [1, 4, 6, 7, 10]] = True  # 5 real points, scattered among the padding
    mask[1, :9] = True
    x[0, ~mask[0]] = 0.01 * torch.rand(7, 3, generator=g)  # padding crowded near one point
    idx, valid, k = neighbourhood(x, mask, k_max=10)
    assert k.tolist() == [4, 8]  # min(k_max, real - 1)
    real0 = set(torch.nonzero(mask[0]).flatten().tolist())
    assert set(idx[0].flatten().tolist()) <= real0  # every slot, used or not, names a real point
    assert set(idx[1].flatten().tolist()) <= set(range(9))
    used = valid.sum(-1)
    assert (used[0] == 5).all() and (used[1] == 9).all()  # the point and k others: never above the real count
    for i in real0:  # a real point's neighbourhood: itself and its k distinct real neighbours
        assert sorted(idx[0, i][valid[0, i]].tolist()) == sorted(real0)
    _, _, k_small = neighbourhood(x, mask, k_max=2)
    assert k_small.tolist() == [2, 2]


def test_masked_batch_norm_and_dgcnn_ignore_padding():
    torch.manual_seed(0)
    net = DGCNN(3, (8, 8, 16, 16), 16, k=4).train()
    b = _padded_batch()
    x = torch.where(b.src_mask[..., None], b.src, torch.zeros_like(b.src))
    out = net(x, x, b.src_mask)
    x2 = torch.where(b.src_mask[..., None], b.src, torch.randn_like(b.src) * 1e3)
    out2 = copy.deepcopy(net)(x2, x2, b.src_mask)  # train mode: batch statistics must skip the padding
    assert torch.allclose(out[b.src_mask], out2[b.src_mask], atol=1e-5)
    bn = MaskedBatchNorm(2).train()
    v = torch.tensor([[[1.0, 2.0], [3.0, 4.0], [1e6, -1e6]]])
    y = bn(v, torch.tensor([[True, True, False]]))
    assert torch.allclose(y[0, :2], torch.tensor([[-1.0, -1.0], [1.0, 1.0]]), atol=1e-4)


def test_normalisation_keeps_the_transform_recoverable_in_metres():
    b = _padded_batch()
    sm, tm = b.masks()
    src = torch.where(sm[..., None], b.src, torch.zeros_like(b.src))
    tgt = torch.where(tm[..., None], b.tgt, torch.zeros_like(b.tgt))
    xs, xt, frame = normalise(src, tgt, sm, tm)
    Tn = to_normalised(b.T_gt, frame)
    moved = G.apply_transform(Tn, xs)
    # normalised gt maps every real normalised source point onto a real normalised target point
    for i in range(3):
        d = torch.cdist(moved[i][sm[i]], xt[i][tm[i]]).min(-1).values
        assert d.max() < 1e-5
    assert torch.allclose(to_metres(Tn, frame), b.T_gt, atol=1e-5)


# ----------------------------------------------------------------------------- the method


@pytest.mark.slow
def test_overfits_four_pairs():
    pairs = make_split(_cfg(n=10, mode="repeat", extent=2.0, rot=30.0, trans=1.0), 4, 3, "train")
    m = DCP(**{**TINY, "hidden": 32, "channels": [16, 16, 32, 32], "ff_dims": 64, "iterations": 2,
               "steps": 200, "lr": 3e-3, "schedule": "cosine", "batch_size": 4, "weight_decay": 0.0})
    b = pairs.batch(slice(0, 4))
    torch.manual_seed(0)
    m.model_args_ = m.model_args(pairs)
    start = float(m.loss(m.make_model(m.model_args_), b, None)[0].detach())
    out = _fit(m, pairs)
    m.model.train()
    final = float(m.loss(m.model, b, None)[0].detach())
    m.model.eval()
    assert final < 0.01 * start, (start, final, out)
    rte, rre = _errors(m.register(b).T_tgt_src.double(), b.T_gt.double())
    assert rte.max() < 0.01 and rre.max() < 0.1, (rte, rre)


@pytest.fixture(scope="module")
def trained():
    pairs = make_split(_cfg(), 8, 1, "train")
    return _fit(DCP(**{**TINY, "steps": 6}), pairs), pairs


def test_padding_does_not_change_the_registration(trained):
    m, _ = trained
    b = _padded_batch()
    ref = m.register(b)
    pad_s, pad_t = ~b.src_mask[..., None], ~b.tgt_mask[..., None]
    for s, t in ((b.src + 1e4 * pad_s, b.tgt - 1e4 * pad_t),
                 (torch.where(pad_s, torch.randn_like(b.src) * 100, b.src), torch.where(pad_t, torch.rand_like(b.tgt), b.tgt)),
                 (torch.where(pad_s, torch.full_like(b.src, float("nan")), b.src), b.tgt)):
        out = m.register(b.replace(src=s, tgt=t))
        assert torch.allclose(out.T_tgt_src, ref.T_tgt_src, atol=1e-5)
        assert torch.equal(out.ok, ref.ok)
    # the training loss ignores padding too (masked batch statistics, attention, softmax)
    model = copy.deepcopy(m.model).train()
    l1 = m.loss(copy.deepcopy(model), b, None)[0]
    l2 = m.loss(copy.deepcopy(model), b.replace(src=b.src + 1e4 * pad_s), None)[0]
    assert torch.allclose(l1, l2, rtol=1e-5)


@pytest.mark.parametrize("norm,weighting,proximity", [("batch", "mask", False), ("instance", "slack", False),
                                                      ("pair", "mask", False), ("batch", "confidence", True),
                                                      ("pair", "confidence", True)])
def test_every_norm_and_head_ignores_padding(norm, weighting, proximity):
    pairs = make_split(_cfg(), 8, 1, "train")
    m = _fit(DCP(**{**TINY, "steps": 3, "norm": norm, "weighting": weighting, "proximity": proximity}), pairs)
    b = _padded_batch()
    pad_s, pad_t = ~b.src_mask[..., None], ~b.tgt_mask[..., None]
    moved = b.replace(src=torch.where(pad_s, torch.randn_like(b.src) * 1e3, b.src), tgt=b.tgt - 1e4 * pad_t)
    assert torch.allclose(m.register(moved).T_tgt_src, m.register(b).T_tgt_src, atol=1e-5)


class _FixedLogits(torch.nn.Module):
    """Stands in for the confidence MLP: the same logit per source point whatever the cue."""

    def __init__(self, logits):
        super().__init__()
        self.logits = logits

    def forward(self, cue):
        return self.logits[..., None].to(cue.dtype).expand(*cue.shape[:-1], 1)


def test_confidence_weights_are_the_procrustes_weights(monkeypatch):
    """``weighting: confidence``: a point whose confidence is ~0 leaves the pass's transform
    as if it were absent from Procrustes, one with confidence ~1 counts fully."""
    from bench.methods.dcp.model import DCPNet
    torch.manual_seed(0)
    net = DCPNet(16, (8, 8, 16, 16), 4, 1, 2, 32, iterations=1, weighting="confidence").eval()
    b = _padded_batch(B=2, n_real=(12, 12), N=12)
    sm, tm = b.masks()
    src, tgt, _ = normalise(b.src, b.tgt, sm, tm)
    logits = torch.full((2, 12), 30.0)
    logits[:, :4] = -30.0  # the first four source points: confidence ~ 0
    net.confidence = _FixedLogits(logits)
    captured = {}
    real = G.procrustes

    def spy(x, corr, w):
        captured.update(x=x.detach(), corr=corr.detach(), w=w.detach())
        return real(x, corr, w)

    import bench.methods.dcp.model as model_module
    monkeypatch.setattr(model_module.G, "procrustes", spy)
    with torch.no_grad():
        Ts, _, _ = net(src, tgt, sm, tm)
    monkeypatch.undo()
    w = captured["w"]
    assert (w[:, :4] < 1e-12).all() and torch.allclose(w[:, 4:], torch.ones(2, 8))
    kept, _ = G.procrustes(captured["x"][:, 4:], captured["corr"][:, 4:])
    assert torch.allclose(Ts[0], kept, atol=1e-5)
    everything, _ = G.procrustes(captured["x"], captured["corr"])
    assert not torch.allclose(Ts[0], everything, atol=1e-3)  # the weights did change the answer


def test_checkpoint_round_trip_gives_identical_predictions(trained):
    m, _ = trained
    buf = io.BytesIO()
    torch.save(m.state_dict(), buf)
    buf.seek(0)
    fresh = DCP(**{**TINY, "steps": 6})
    fresh.load_state_dict(torch.load(buf, weights_only=True))
    b = _padded_batch()
    assert torch.equal(fresh.register(b).T_tgt_src, m.register(b).T_tgt_src)


def test_same_seed_same_weights_other_seed_different(trained):
    m, pairs = trained
    again = _fit(DCP(**{**TINY, "steps": 6}), pairs, seed=0)
    other = _fit(DCP(**{**TINY, "steps": 6}), pairs, seed=1)
    a, b, c = (x.state_dict()["model"] for x in (m, again, other))
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert any(not torch.equal(a[k], c[k]) for k in a if a[k].is_floating_point())


def test_bad_pairs_give_identity_not_ok_and_leave_the_others(trained):
    m, _ = trained
    b = _padded_batch()
    ref = m.register(b)
    src = b.src.clone()
    src[1, 0] = float("nan")  # a real point is NaN
    mask = b.src_mask.clone()
    mask[2] = False
    mask[2, :2] = True  # two real points: degenerate
    out = m.register(b.replace(src=src, src_mask=mask))
    assert out.ok.tolist() == [bool(ref.ok[0]), False, False]
    assert torch.equal(out.T_tgt_src[1:], torch.eye(4).expand(2, 4, 4))
    assert torch.allclose(out.T_tgt_src[0], ref.T_tgt_src[0], atol=1e-6)
    R = out.T_tgt_src[:, :3, :3]
    assert torch.allclose(torch.det(R), torch.ones(3), atol=1e-5)


def test_features_switch_widens_the_input():
    pairs = make_split(_cfg(), 4, 1, "train")
    feat = torch.nn.functional.one_hot(torch.arange(pairs.num_src) % 3, 3).float().expand(len(pairs), -1, -1)
    from dataclasses import replace
    pairs = replace(pairs, src_feat=feat.clone(), tgt_feat=feat.clone())
    on = _fit(DCP(**{**TINY, "steps": 1, "use_features": True}), pairs)
    off = _fit(DCP(**{**TINY, "steps": 1}), pairs)
    assert on.model_args_["feat_dim"] == 3 and off.model_args_["feat_dim"] == 0
    assert on.num_parameters() > off.num_parameters()
    T = on.register(pairs.batch(slice(0, 4))).T_tgt_src
    assert torch.isfinite(T).all()


def test_paper_preset_has_dcp_v2_size():
    from bench.config import method_config
    m = DCP(**method_config("dcp", "paper"))
    net = m.make_model(m.model_args(None))
    n = sum(p.numel() for p in net.parameters())
    assert abs(n - 5.56e6) / 5.56e6 < 0.01, n  # DCP-v2: 5.56M (the paper's table)
