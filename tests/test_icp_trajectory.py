"""The recorded trajectory: Algorithm 2's invariants, hint configurations, masks,
ground truth, degenerate input, storage and normalisation."""
from __future__ import annotations

import math

import pytest
import torch

from bench.api import InputError, PairBatch
from bench.geometry import apply_transform, invert, make_transform, nearest_neighbor, random_rotation
from bench.icp import ALGORITHMS, HINT_CONFIGS, TeacherConfig, error_sigmoid, run_icp
from bench.icp.hints import steps_per_iteration
from bench.icp.store import trajectories_for
from bench.icp.trajectory import concat, trim_steps


def pairs(B=12, N=40, noise=0.05, seed=0, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    src = torch.rand(B, N, 3, generator=g, dtype=torch.float64) * 80 - 40
    T = make_transform(random_rotation(B, 20, generator=g, dtype=torch.float64),
                       torch.randn(B, 3, generator=g, dtype=torch.float64))
    tgt = apply_transform(T, src) + noise * torch.randn(B, N, 3, generator=g, dtype=torch.float64)
    return PairBatch(src=src.to(dtype), tgt=tgt.to(dtype), T_gt=T.to(dtype))


@pytest.mark.parametrize("hints", HINT_CONFIGS)
@pytest.mark.parametrize("alg", ALGORITHMS)
def test_trajectory_invariants(alg, hints):
    batch = pairs()
    # half the pairs noise-free so they stop early on the tolerance: lengths differ
    batch = batch.replace(tgt=torch.where(torch.arange(12)[:, None, None] % 2 == 0,
                                          apply_transform(batch.T_gt, batch.src), batch.tgt))
    cfg = TeacherConfig(alg, max_iterations=8, hints=hints, p1i_chunks=3)
    tr = run_icp(batch, cfg)
    S = steps_per_iteration(hints, 3)
    P, H = tr.error.shape
    assert torch.equal(tr.lengths, 1 + S * tr.iterations)
    assert tr.iterations.min() < 8 and tr.iterations.max() == 8  # both termination rules occur
    assert H == int(tr.lengths.max())
    t = torch.arange(H)
    valid = t[None] < tr.lengths[:, None]
    # stop once, at the last valid step
    assert torch.equal(tr.stop.sum(1), torch.ones(P, dtype=torch.long))
    assert (tr.stop[torch.arange(P), tr.lengths - 1] == 1).all()
    # iter counts up by one per iteration; error never NaN; step 0 is the initial state
    assert ((tr.iter[:, 1:] - tr.iter[:, :-1]) >= 0).all()
    last_iter = tr.iterations - (1 if hints == "P1I" else 0)  # P1I records no phase-2 step
    assert (tr.iter[torch.arange(P), tr.lengths - 1] == last_iter).all()
    assert not torch.isnan(tr.error).any()
    assert torch.isinf(tr.error[:, 0]).all() and torch.equal(tr.src_h[:, 0], tr.src)
    # the stop rule: error <= tolerance, or T_max iterations
    last_err = tr.error[torch.arange(P), tr.lengths - 1]
    early = tr.iterations < 8
    if hints != "P1I":  # P1I's last step is a phase-1 step, which still shows the previous error
        assert (last_err[early] <= cfg.tolerance).all()
    # each step's src_h is the source under that step's transform; phase-2 steps move it
    # by exactly their own step transform from the previous step
    assert torch.allclose(tr.src_h, apply_transform(tr.T_h.reshape(-1, 4, 4), tr.src.repeat_interleave(H, 0)
                                                    ).reshape(tr.src_h.shape), atol=1e-9)
    for p in range(P):
        for s in range(1, int(tr.lengths[p])):
            if tr.phase[p, s] == 1:
                T_step = tr.T_h[p, s] @ invert(tr.T_h[p, s - 1][None])[0]
                assert torch.allclose(tr.src_h[p, s], apply_transform(T_step[None], tr.src_h[p, s - 1][None])[0], atol=1e-9)
                assert tr.iter[p, s] == tr.iter[p, s - 1] + 1
            elif tr.iter[p, s] == tr.iter[p, s - 1]:  # (P1I shows a move at an iteration's first step)
                assert torch.equal(tr.src_h[p, s], tr.src_h[p, s - 1])  # phase 1 moves nothing
    # phase-1 steps hold the nearest neighbours of the step's source (the last P1I chunk)
    ph0_full = (tr.phase == 0) & valid
    if hints in ("P1I", "P1I2"):
        ph0_full &= ((t[None] - 1) % S) == (S - (2 if hints == "P1I2" else 1))
    d2, idx = nearest_neighbor(tr.tgt.repeat_interleave(H, 0), tr.src_h.reshape(-1, tr.src.shape[1], 3))
    assert torch.equal(tr.corr.reshape(-1, tr.corr.shape[-1])[ph0_full.reshape(-1)], idx[ph0_full.reshape(-1)])
    # outputs
    last = tr.lengths - 1
    assert torch.allclose(tr.src_final, apply_transform(tr.T_final, tr.src), atol=1e-9)
    if hints != "P1I":
        assert torch.allclose(tr.src_h[torch.arange(P), last], tr.src_final)
    assert torch.equal(tr.tgt_final, tr.tgt)


def test_hint_configs_share_the_algorithm_and_p1i_runs_its_arg_min():
    batch = pairs(B=6, N=33, seed=4)
    runs = {h: run_icp(batch, TeacherConfig("p2p_icp", 6, hints=h, p1i_chunks=4)) for h in HINT_CONFIGS}
    for h in HINT_CONFIGS:  # P2/P12 run compiled on CPU, P1I/P1I2 batched torch: equal to rounding
        assert torch.allclose(runs[h].T_final, runs["P12"].T_final, rtol=0, atol=1e-12)
    p1i, p12 = runs["P1I"], runs["P12"]
    # P1I chunk c of iteration 0 sees source points 0 .. ceil-ish((c+1) * 33 / 4) only
    for c in range(4):
        allowed = (torch.arange(33) * 4 // 33) <= c
        d = torch.cdist(p1i.tgt, p1i.src).masked_fill(~allowed[None, None], float("inf"))
        assert torch.equal(p1i.corr[:, 1 + c], d.argmin(-1))
    assert torch.equal(p1i.corr[:, 4], p12.corr[:, 1])  # the last chunk is phase 1's result
    # dist never grows along the chunks (running minimum)
    assert (p1i.dist[:, 2:5] <= p1i.dist[:, 1:4] + 1e-12).all()


def test_deterministic_and_masks_respected():
    batch = pairs(B=4, N=30, seed=5)
    a, b = run_icp(batch, TeacherConfig("g_icp", 10)), run_icp(batch, TeacherConfig("g_icp", 10))
    assert torch.equal(a.src_h, b.src_h) and torch.equal(a.corr, b.corr)
    # pad every cloud with 10 far-away junk points masked off: same teacher results
    junk = torch.full((4, 10, 3), 1e4, dtype=torch.float64)
    padded = PairBatch(src=torch.cat([batch.src, junk], 1), tgt=torch.cat([batch.tgt, -junk], 1),
                       src_mask=torch.arange(40)[None].expand(4, 40) < 30,
                       tgt_mask=torch.arange(40)[None].expand(4, 40) < 30, T_gt=batch.T_gt)
    for alg, hints in zip(ALGORITHMS, ("P12", "P1I2", "P2")):
        ref = run_icp(batch, TeacherConfig(alg, 10, hints=hints))
        got = run_icp(padded, TeacherConfig(alg, 10, hints=hints))
        assert torch.allclose(got.T_final, ref.T_final, atol=1e-9), alg
        assert torch.equal(got.corr[..., :30], ref.corr) and (got.corr[..., 30:] == 0).all()
        assert (got.corr < 30).all()  # padding is never matched
        assert torch.allclose(got.dist[..., :30], ref.dist, atol=1e-9) and (got.dist[..., 30:] == 0).all()


def test_ground_truth_outputs():
    batch = pairs(B=3, N=20)
    tr = run_icp(batch, TeacherConfig("p2p_icp", 5, gt_optimisation=True))
    moved = apply_transform(batch.T_gt, batch.src)
    assert torch.allclose(tr.src_final_gt, moved)
    assert torch.equal(tr.corr_final_gt, torch.cdist(batch.tgt, moved).argmin(-1))  # same direction as the teacher
    with pytest.raises(InputError, match="T_gt"):
        run_icp(batch.replace(T_gt=None), TeacherConfig("p2p_icp", 5, gt_optimisation=True))


@pytest.mark.parametrize("alg", ALGORITHMS)
def test_degenerate_correspondences_are_flagged_not_nan(alg):
    g = torch.Generator().manual_seed(0)
    tgt = torch.rand(2, 32, 3, generator=g, dtype=torch.float64)  # a 1 m cube near the origin
    far = torch.randn(2, 32, 3, generator=g, dtype=torch.float64)
    far = 1000 * far / far.norm(dim=-1, keepdim=True)
    src = far.clone()
    src[0, 0] = 0.5  # pair 0: every target point matches this one source point
    src[1, :3] = torch.tensor([[0.0, 0, 0], [0.5, 0, 0], [1.0, 0, 0]], dtype=torch.float64)  # pair 1: a line
    tr = run_icp(PairBatch(src=src, tgt=tgt), TeacherConfig(alg, 5))
    if alg != "g_icp":  # GICP moves the 32 distinct target points onto covariances: well posed
        assert tr.degenerate.all()
        assert tr.degenerate_h[:, 1].all()
    for x in (tr.src_h, tr.error, tr.T_final, tr.dist):
        assert not torch.isnan(x).any()
    R = tr.T_final[:, :3, :3]
    assert torch.allclose(R @ R.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand(2, 3, 3), atol=1e-9)


def test_flat_clouds_take_the_documented_fallbacks():
    """A planar cloud: normals are the plane's, point-to-plane cannot fix in-plane motion
    (flagged, identity steps, finite), GICP's plane covariances stay well defined."""
    g = torch.Generator().manual_seed(1)
    src = torch.rand(1, 40, 3, generator=g, dtype=torch.float64) * 20
    src[..., 2] = 0
    T = make_transform(random_rotation(1, 5, generator=g, dtype=torch.float64), torch.tensor([[0.2, 0.1, 0.3]], dtype=torch.float64))
    batch = PairBatch(src=src, tgt=apply_transform(T, src))
    p2l = run_icp(batch, TeacherConfig("p2l_icp", 5))
    assert p2l.degenerate.all() and torch.isfinite(p2l.T_final).all()
    gicp = run_icp(batch, TeacherConfig("g_icp", 30))
    assert not gicp.degenerate.any() and torch.isfinite(gicp.error[gicp.phase == 1][1:]).all()


def test_bad_clouds_raise_the_core_errors():
    batch = pairs(B=3, N=10)
    src = batch.src.clone()
    src[1, 2, 0] = float("nan")
    with pytest.raises(InputError, match="pair 1: src: 1 point.*NaN"):
        run_icp(batch.replace(src=src), TeacherConfig())
    line = torch.linspace(0, 1, 10, dtype=torch.float64)[:, None] * torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64)
    tgt = batch.tgt.clone()
    tgt[2] = line
    with pytest.raises(InputError, match="pair 2: tgt: all points are collinear"):
        run_icp(batch.replace(tgt=tgt), TeacherConfig())
    mask = torch.zeros(3, 10, dtype=torch.bool)
    mask[:, :2] = True
    with pytest.raises(InputError, match="registration needs at least 3"):
        run_icp(batch.replace(src_mask=mask), TeacherConfig())


def test_float32_inputs_keep_their_dtype():
    tr = run_icp(pairs(B=2, N=16, dtype=torch.float32), TeacherConfig("p2l_icp", 4))
    assert tr.src_h.dtype == tr.T_final.dtype == tr.dist.dtype == torch.float32


def test_error_sigmoid():
    e = torch.tensor([0.0, 1e-10, math.exp(5.0), 1e3, float("inf")], dtype=torch.float64)
    f = error_sigmoid(e)
    assert f[0] == 0 and f[-1] == 1 and torch.isclose(f[2], torch.tensor(0.5, dtype=torch.float64))
    assert torch.isclose(f[1], torch.tensor(1e-10 / (1e-10 + math.exp(5)), dtype=torch.float64))


def test_store_caches_and_pads(tmp_path, monkeypatch):
    from bench.data.pairset import PairSet
    import bench.icp.store as store

    b = pairs(B=10, N=24, noise=0.0)
    noisy = pairs(B=10, N=24, noise=0.1, seed=1)
    src = torch.cat([b.src, noisy.src]); tgt = torch.cat([b.tgt, noisy.tgt])
    ones = torch.ones(20, 24, dtype=torch.bool)
    ps = PairSet(src=src, tgt=tgt, src_mask=ones, tgt_mask=ones, T_gt=torch.cat([b.T_gt, noisy.T_gt]),
                 meta={"name": "test"})
    cfg = TeacherConfig("p2p_icp", 7)
    tr = trajectories_for(ps, cfg, tmp_path, batch_size=10, progress=False)
    direct = concat([run_icp(ps.batch(slice(0, 10)), cfg), run_icp(ps.batch(slice(10, 20)), cfg)])
    assert torch.equal(tr.src_h, direct.src_h) and torch.equal(tr.corr, direct.corr)
    assert torch.equal(tr.stop.sum(1), torch.ones(20, dtype=torch.long))  # padding never stops
    files = list(tmp_path.glob("traj-p2p_icp-P12-*.pt"))
    assert len(files) == 1
    monkeypatch.setattr(store, "run_icp", lambda *a, **k: pytest.fail("not read from the cache"))
    again = trajectories_for(ps, cfg, tmp_path, progress=False)
    assert torch.equal(again.src_h, tr.src_h) and again.corr.dtype == torch.long
    sub = trim_steps(tr.subset(torch.tensor([0, 1])))  # noise-free pairs: short trajectories, trimmed
    assert sub.num_steps == int(sub.lengths.max()) < tr.num_steps
