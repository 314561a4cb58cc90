"""One conformance test for every registered method (timm-style). The contract, for every
method: shapes, proper rotations, no NaN, padding that changes nothing, determinism, no
crash on a bad pair. Accuracy, only where a method declares it (``Method.tolerance_m``):
the known transform of 64 synthetic points recovered to that tolerance."""
import math

import pytest
import torch

from bench import geometry as G
from bench import registry
from bench.api import FitContext, PairBatch, Trainable
from bench.config import method_config
from bench.data.synthetic import make_split, with_object_points
from bench.factory import create

#: config keys that shrink a learned method to a seconds-long fit (only those it has are used)
TINY = {"steps": 2, "hidden": 8, "max_iterations": 2, "val_every": 1000, "checkpoint_every": 1000, "epochs": 1,
        "batch_size": 4, "contrastive_steps": 2, "contrastive_dim": 8, "contrastive_channels": [8, 8],
        "contrastive_batch_size": 16}


def _known_pair(B=3, N=64, seed=0):
    g = torch.Generator().manual_seed(seed)
    src = (torch.rand(B, N, 3, generator=g, dtype=torch.float64) * 2 - 1) * 40
    axis = torch.randn(B, 3, generator=g, dtype=torch.float64)
    R = G.axis_angle_to_matrix(axis, torch.full((B,), math.radians(10.0), dtype=torch.float64))
    t = torch.randn(B, 3, generator=g, dtype=torch.float64)
    T = G.make_transform(R, t / t.norm(dim=-1, keepdim=True))
    return PairBatch(src=src.float(), tgt=G.apply_transform(T, src).float(), T_gt=T.float(),
                     ids=tuple(f"p{i}" for i in range(B)))


def _with_points(batch, seed=0, P=8):
    """``batch`` with object points for every node (methods that read them: ``needs_object_points``): random
    blobs, each target's the same as its source's (the known pair keeps node order), turned by ``T_gt``."""
    g = torch.Generator().manual_seed(seed)
    B, N, _ = batch.src.shape
    src_points = torch.randn(B, N, P, 3, generator=g) * torch.rand(B, N, 1, 3, generator=g) * 3
    tgt_points = src_points @ batch.T_gt[:, None, :3, :3].transpose(-1, -2)
    return batch.replace(src_points=src_points, tgt_points=tgt_points)


def _make(name):
    cls = registry.resolve(name)
    cfg = method_config(name, "quick")
    if issubclass(cls, Trainable):
        cfg.update({k: v for k, v in TINY.items() if k in cfg})
    return registry.build(name, cfg)


@pytest.mark.parametrize("name", registry.list_methods())
def test_method_conformance(name, tmp_path):
    if hasattr(registry.resolve(name), "unavailable"):  # an optional extra's method: its own test runs with the extra
        pytest.skip(f"{name} needs an optional extra; tests/test_clrs_parity.py checks it where the extra is installed")
    method = _make(name)
    assert method.kind in ("floor", "classical", "teacher", "learned")
    assert isinstance(method.prepares, str) and method.prepares
    points = getattr(method, "needs_object_points", False)
    batch = _with_points(_known_pair()) if points else _known_pair()
    if isinstance(method, Trainable):
        cfg = {"num_points": 16, "extent_m": 40.0, "rotation_max_deg": 10.0, "translation_max_m": 1.0,
               "noise_std_m": 0.0, "outlier_fraction": 0.0, "overlap": 1.0, "fixed_nodes": {"mode": "repeat"},
               "direction": "tgt_to_src"}
        train, val = make_split(cfg, 8, 1, "train"), make_split(cfg, 4, 2, "val")
        if points:
            train, val = with_object_points(train, 8, (1,)), with_object_points(val, 8, (2,))
        method.fit(train, val, FitContext(seed=0, device="cpu", progress=False, cache_dir=str(tmp_path),
                                          checkpoint_dir=str(tmp_path / "ckpt")))
        assert method.num_parameters() > 0
    reg = method.register(batch)
    assert reg.seconds is None, f"{name} sets Registration.seconds, which the runner measures"  # one clock
    T = reg.T_tgt_src
    assert T.shape == (3, 4, 4) and torch.isfinite(T).all()
    R = T[:, :3, :3].double()
    assert torch.allclose(R @ R.transpose(1, 2), torch.eye(3, dtype=torch.float64).expand(3, 3, 3), atol=1e-4)
    assert torch.allclose(torch.det(R), torch.ones(3, dtype=torch.float64), atol=1e-4)
    assert torch.allclose(T[:, 3], torch.tensor([0.0, 0, 0, 1], dtype=T.dtype).expand(3, 4))
    if reg.src_final is not None:
        assert reg.src_final.shape == batch.src.shape and torch.isfinite(reg.src_final).all()
    if reg.steps is not None:
        assert reg.steps.shape == (3,) and (reg.steps >= 0).all()
    _contract(method, batch, reg)
    if method.tolerance_m is not None:
        tol = method.tolerance_m
        err = (T[:, :3, 3].double() - batch.T_gt[:, :3, 3].double()).norm(dim=-1)
        moved = G.apply_transform(T.double(), batch.src.double())
        assert (moved - batch.tgt.double()).norm(dim=-1).max() < tol, name
        assert err.max() < tol, name


def _contract(method, batch, reg):
    """Determinism, padding, bad pairs: what every method owes, accurate or not."""
    again = method.register(batch)
    assert torch.allclose(again.T_tgt_src, reg.T_tgt_src, atol=1e-6), "the same batch twice gives another result"
    # padding: 8 masked slots appended to both clouds; what they hold must not matter
    B, N, M = batch.src.shape[0], batch.src.shape[1], batch.tgt.shape[1]
    g = torch.Generator().manual_seed(1)

    def padded(fill):
        src = torch.cat([batch.src, fill(B, 8)], 1)
        tgt = torch.cat([batch.tgt, fill(B, 8)], 1)
        sm = torch.cat([torch.ones(B, N, dtype=torch.bool), torch.zeros(B, 8, dtype=torch.bool)], 1)
        tm = torch.cat([torch.ones(B, M, dtype=torch.bool), torch.zeros(B, 8, dtype=torch.bool)], 1)
        points = {}
        if batch.src_points is not None:  # a padded node's object points, whatever they hold
            P = batch.src_points.shape[2]
            points = {"src_points": torch.cat([batch.src_points, fill(B, 8 * P).reshape(B, 8, P, 3)], 1),
                      "tgt_points": torch.cat([batch.tgt_points, fill(B, 8 * P).reshape(B, 8, P, 3)], 1)}
        return batch.replace(src=src, tgt=tgt, src_mask=sm, tgt_mask=tm, **points)

    a = method.register(padded(lambda b, k: torch.zeros(b, k, 3))).T_tgt_src
    b = method.register(padded(lambda b, k: 500 * torch.randn(b, k, 3, generator=g))).T_tgt_src
    assert torch.allclose(a, b, atol=1e-4), "masked padding changed the result"
    # a bad pair (NaN in one source) is flagged, never raised, and leaves the others alone
    src = batch.src.clone()
    src[1, 3] = float("nan")
    bad = method.register(batch.replace(src=src))
    assert bad.T_tgt_src.shape == (B, 4, 4) and torch.isfinite(bad.T_tgt_src[[0, 2]]).all()
    assert torch.allclose(bad.T_tgt_src[[0, 2]], reg.T_tgt_src[[0, 2]], atol=1e-4), "a bad pair changed the others"
    assert not bool(bad.ok_mask[1]) or torch.isfinite(bad.T_tgt_src[1]).all(), \
        "a NaN pair must come back with ok=False or a finite transform"


def test_accuracy_is_declared_not_implied_by_kind():
    """An honest inexact classical method passes the contract without calling itself a floor."""
    from bench.api import Method, Registration

    class Centroids(Method):
        kind = "classical"
        prepares = "centroids only"

        def register(self, batch):
            sm, tm = batch.masks()
            T = G.identity(batch.batch_size, batch.src.dtype)
            c_s = (torch.nan_to_num(batch.src) * sm[..., None]).sum(1) / sm.sum(1, keepdim=True)
            c_t = (torch.nan_to_num(batch.tgt) * tm[..., None]).sum(1) / tm.sum(1, keepdim=True)
            T[:, :3, 3] = c_t - c_s
            ok = torch.isfinite(batch.src).flatten(1).all(1) & torch.isfinite(batch.tgt).flatten(1).all(1)
            return Registration(T_tgt_src=T, ok=ok)

    m = Centroids()
    assert m.tolerance_m is None
    batch = _known_pair()
    _contract(m, batch, m.register(batch))


def test_kiss_icp_recovers_the_known_pair_with_a_sparse_cloud_kernel():
    method = create("kiss_icp", **{**method_config("kiss_icp"), "initial_threshold": 10.0})
    batch = _known_pair()
    T = method.register(batch).T_tgt_src
    moved = G.apply_transform(T.double(), batch.src.double())
    assert (moved - batch.tgt.double()).norm(dim=-1).max() < 1e-3


def test_unknown_method_suggests_closest():
    with pytest.raises(registry.UnknownMethodError, match="Did you mean 'o3d_gicp'"):
        registry.resolve("o3d_gcip")


def test_entry_point_plugins_are_listed(monkeypatch):
    monkeypatch.setattr(registry, "_entry_points", lambda: {"my_method": "bench.methods.floors.identity:Identity"})
    assert "my_method" in registry.list_methods()
    assert registry.resolve("my_method").kind == "floor"
