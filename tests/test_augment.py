"""Training augmentation (bench/methods/augment.py), one function for dcp, predator_lite, difficp
and dgr: the ground truth stays consistent, the source turns about its centroid while the target
stays, and where a method's convention was kept its augmented batches are bit-identical to its
formula before the four were merged (copied below from commit aa999f6)."""
import pytest
import torch

from bench import geometry as G
from bench.api import BenchError, PairBatch
from bench.factory import create
from bench.methods.augment import Augmentation, augment


def _batch(B=4, N=16, seed=0):
    """Noise-free pairs, the target a shuffled rigid copy, 6..16 real points, garbage in the padding."""
    g = torch.Generator().manual_seed(seed)
    src = (torch.rand(B, N, 3, generator=g) * 2 - 1) * 10 + torch.tensor([20.0, -5.0, 1.0])  # far from the origin
    T = G.make_transform(G.random_rotation(B, 30.0, generator=g), torch.randn(B, 3, generator=g))
    tgt = G.apply_transform(T, src)
    perm = torch.stack([torch.randperm(N, generator=g) for _ in range(B)])
    mask = torch.arange(N)[None] < torch.tensor([6, 9, 12, 16])[:B, None]
    tgt, tmask = torch.gather(tgt, 1, perm[..., None].expand(-1, -1, 3)), torch.gather(mask, 1, perm)
    src = torch.where(mask[..., None], src, torch.full_like(src, 1e3))
    return PairBatch(src=src, tgt=tgt, src_mask=mask, tgt_mask=tmask, T_gt=T)


# ----------------------------------------------------------------------------- the formulas before (aa999f6)


def _predator_before(b, gen, augment_deg=0.0, augment_axis="any", augment_noise=0.0, augment_drop=0.0):
    """PredatorLite._augment at aa999f6 (its loss called it when any of the three was on)."""
    B, dt, dev = b.batch_size, b.src.dtype, b.device
    sm, tm = b.masks()
    src, tgt, T_gt = b.src, b.tgt, b.T_gt
    if augment_deg > 0:
        if augment_axis == "z":
            ang = (torch.rand(B, generator=gen, dtype=torch.float64) * 2 - 1) * torch.pi * augment_deg / 180
            axis = torch.zeros(B, 3, dtype=torch.float64)
            axis[:, 2] = 1.0
            A = G.axis_angle_to_matrix(axis, ang).to(dev, dt)
        else:
            A = G.random_rotation(B, augment_deg, generator=gen, dtype=dt).to(dev)
        mu = (torch.where(sm[..., None], src, torch.zeros_like(src)).sum(1)
              / sm.sum(1).clamp_min(1)[:, None].to(dt))
        TA = G.make_transform(A, mu - (A @ mu[..., None])[..., 0])
        src, T_gt = G.apply_transform(TA, src), G.compose(T_gt, G.invert(TA))
    if augment_noise > 0:
        spacing = torch.nan_to_num(G.nn_spacing(torch.where(sm[..., None], src, torch.zeros_like(src)), sm), nan=1.0)
        sig = (augment_noise * spacing)[:, None, None].to(dt)
        src = src + sig * torch.randn(src.shape, generator=gen, dtype=dt).to(dev)
        tgt = tgt + sig * torch.randn(tgt.shape, generator=gen, dtype=dt).to(dev)
    if augment_drop > 0:
        def drop(m):
            d = m & (torch.rand(m.shape, generator=gen).to(dev) < augment_drop)
            keep = m & ~d
            return torch.where((keep.sum(-1) >= 3)[:, None], keep, m)

        sm, tm = drop(sm), drop(tm)
    return b.replace(src=src, tgt=tgt, T_gt=T_gt, src_mask=sm, tgt_mask=tm)


def _dcp_before(b, gen, augment_mirror=False, augment_yaw_deg=0.0):
    """DCP.augment at aa999f6 with its whole-pair steps only (its source rotation and its drop changed)."""
    B, dtype, dev = b.batch_size, b.src.dtype, b.device
    src, tgt, T_gt = b.src, b.tgt, b.T_gt
    sm, tm = b.masks()
    zero = torch.zeros(B, 3, dtype=dtype, device=dev)
    if augment_mirror or augment_yaw_deg > 0:
        Q = torch.eye(3, dtype=dtype).repeat(B, 1, 1)
        if augment_mirror:
            Q[:, 1, 1] = torch.where(torch.rand(B, generator=gen) < 0.5, -1.0, 1.0).to(dtype)
        if augment_yaw_deg > 0:
            a = torch.deg2rad((torch.rand(B, generator=gen) * 2 - 1) * augment_yaw_deg).to(dtype)
            Z = G.axis_angle_to_matrix(torch.tensor([0.0, 0.0, 1.0], dtype=dtype).expand(B, 3), a)
            Q = Z @ Q
        A = G.make_transform(Q.to(dev), zero)
        A_inv = G.make_transform(A[:, :3, :3].transpose(1, 2), zero)
        src, tgt, T_gt = G.apply_transform(A, src), G.apply_transform(A, tgt), A @ T_gt @ A_inv
    return b.replace(src=src, tgt=tgt, T_gt=T_gt, src_mask=sm, tgt_mask=tm)


def _dgr_draws(b, gen, augment_rotation_deg):
    """DGR._augment at aa999f6 (source about the origin, float64): what it drew."""
    G.random_rotation(b.batch_size, augment_rotation_deg, generator=gen, dtype=torch.float64)


def _difficp_draws(b, gen, aug_rot_deg, aug_drop):
    """DiffICP.augment at aa999f6 (the target turned, no 3-point floor): what it drew."""
    G.random_rotation(b.batch_size, aug_rot_deg, generator=gen, dtype=b.src.dtype)
    sm, tm = b.masks()
    torch.rand(sm.shape, generator=gen), torch.rand(tm.shape, generator=gen)


KEPT = [
    ("predator_lite", dict(augment_deg=20.0, augment_drop=0.15), dict(rotation_deg=20.0, drop=0.15)),
    ("predator_lite z", dict(augment_deg=40.0, augment_axis="z", augment_noise=0.3, augment_drop=0.5),
     dict(rotation_deg=40.0, rotation_axis="z", noise=0.3, drop=0.5)),
    ("predator_lite noise", dict(augment_noise=0.5), dict(noise=0.5)),
    ("dcp mirror", dict(augment_mirror=True), dict(mirror=True)),
    ("dcp yaw", dict(augment_yaw_deg=180.0), dict(yaw_deg=180.0)),
    ("dcp mirror+yaw", dict(augment_mirror=True, augment_yaw_deg=45.0), dict(mirror=True, yaw_deg=45.0)),
]


@pytest.mark.parametrize("case, old, new", KEPT, ids=[k[0] for k in KEPT])
def test_kept_conventions_give_bit_identical_batches(case, old, new):
    b = _batch()
    before_fn = _predator_before if case.startswith("predator") else _dcp_before
    g_old, g_new = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
    want, got = before_fn(b, g_old, **old), augment(b, Augmentation(**new), g_new)
    for name in ("src", "tgt", "T_gt"):
        assert torch.equal(getattr(want, name), getattr(got, name)), (case, name)
    assert all(torch.equal(x, y) for x, y in zip(want.masks(), got.masks())), case
    assert torch.equal(g_old.get_state(), g_new.get_state()), "a different number of random draws"


@pytest.mark.parametrize("draws, old, new", [
    (_dgr_draws, dict(augment_rotation_deg=30.0), dict(rotation_deg=30.0)),
    (_difficp_draws, dict(aug_rot_deg=10.0, aug_drop=0.1), dict(rotation_deg=10.0, drop=0.1)),
], ids=["dgr", "difficp"])
def test_changed_conventions_draw_the_same_random_numbers_in_the_same_order(draws, old, new):
    """dgr and difficp now turn the source about its centroid (dgr: about the origin in float64;
    difficp: the target), from the same draws, so what the step's generator gives the loss
    afterwards (dgr's hardest-negative sample) is unchanged."""
    b = _batch()
    g_old, g_new = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    draws(b, g_old, **old)
    augment(b, Augmentation(**new), g_new)
    assert torch.equal(g_old.get_state(), g_new.get_state())


OPTIONS = [dict(mirror=True), dict(yaw_deg=180.0), dict(rotation_deg=60.0), dict(rotation_deg=60.0, rotation_axis="z"),
           dict(drop=0.5), dict(mirror=True, yaw_deg=90.0, rotation_deg=30.0, drop=0.4)]


@pytest.mark.parametrize("opts", OPTIONS, ids=lambda o: "+".join(o))
def test_the_ground_truth_stays_consistent(opts):
    b = _batch()
    a = augment(b, Augmentation(**opts), torch.Generator().manual_seed(0))
    R = a.T_gt[:, :3, :3].double()
    assert torch.allclose(torch.det(R), torch.ones(4, dtype=torch.float64), atol=1e-5)
    assert torch.allclose(R @ R.transpose(1, 2), torch.eye(3, dtype=torch.float64).expand(4, 3, 3), atol=1e-5)
    moved = G.apply_transform(a.T_gt, a.src)
    sm, tm = a.masks()
    for i in range(4):
        assert (sm[i] <= b.src_mask[i]).all() and (tm[i] <= b.tgt_mask[i]).all() and sm[i].sum() >= 3
        d = torch.cdist(moved[i][sm[i]], a.tgt[i][b.tgt_mask[i]]).min(-1).values
        assert d.max() < 1e-4, opts
    if "drop" in opts:
        assert (sm.sum() < b.src_mask.sum()) and (tm.sum() < b.tgt_mask.sum())


def test_the_source_turns_about_its_centroid_and_the_target_stays():
    b = _batch()
    a = augment(b, Augmentation(rotation_deg=60.0), torch.Generator().manual_seed(1))
    assert torch.equal(a.tgt, b.tgt) and not torch.allclose(a.src, b.src, atol=1e-2)
    m = b.src_mask[..., None].float()
    centroid = lambda x: (x * m).sum(1) / m.sum(1)  # noqa: E731
    assert torch.allclose(centroid(a.src), centroid(b.src), atol=1e-4)
    turned = G.rotation_angle_deg(a.T_gt[:, :3, :3].transpose(1, 2) @ b.T_gt[:, :3, :3])
    assert (turned > 0.01).all() and (turned <= 60.0 + 1e-3).all()


def test_a_cloud_never_drops_below_three_points():
    b = _batch()
    a = augment(b, Augmentation(drop=0.95), torch.Generator().manual_seed(2))
    sm, tm = a.masks()
    assert (sm.sum(-1) >= 3).all() and (tm.sum(-1) >= 3).all()


def test_validation_and_an_empty_config_leave_the_batch_and_the_generator_alone():
    b = _batch()
    assert augment(b, Augmentation(rotation_deg=30.0), None) is b
    g = torch.Generator().manual_seed(0)
    state = g.get_state()
    assert augment(b, Augmentation(), g) is b and torch.equal(g.get_state(), state)


def test_every_method_reads_the_one_vocabulary_from_its_yaml():
    assert create("dcp").augmentation == Augmentation()
    assert create("predator_lite").augmentation == Augmentation(rotation_deg=20.0, drop=0.15)
    assert create("difficp").augmentation == Augmentation(rotation_deg=10.0, drop=0.1)
    assert create("dgr").augmentation == Augmentation(rotation_deg=30.0)
    assert create("dgr", augment_drop=0.2).augmentation == Augmentation(rotation_deg=30.0, drop=0.2)
    with pytest.raises(BenchError, match="aug_rot_deg"):  # the old spellings are gone
        create("difficp", aug_rot_deg=5.0)
    with pytest.raises(BenchError, match="rotation_axis"):
        create("predator_lite", augment_rotation_axis="x")
