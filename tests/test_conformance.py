"""One conformance test for every registered method (timm-style): proper rotations,
no NaN, the known transform of 64 synthetic points recovered by the classical ones."""
import math

import pytest
import torch

from bench import geometry as G
from bench import registry
from bench.api import FitContext, PairBatch, Trainable
from bench.config import method_config
from bench.data.synthetic import make_split

#: config keys that shrink a learned method to a seconds-long fit (only those it has are used)
TINY = {"steps": 2, "hidden": 8, "max_iterations": 2, "val_every": 1000, "checkpoint_every": 1000, "epochs": 1,
        "batch_size": 4}


def _known_pair(B=3, N=64, seed=0):
    g = torch.Generator().manual_seed(seed)
    src = (torch.rand(B, N, 3, generator=g, dtype=torch.float64) * 2 - 1) * 40
    axis = torch.randn(B, 3, generator=g, dtype=torch.float64)
    R = G.axis_angle_to_matrix(axis, torch.full((B,), math.radians(10.0), dtype=torch.float64))
    t = torch.randn(B, 3, generator=g, dtype=torch.float64)
    T = G.make_transform(R, t / t.norm(dim=-1, keepdim=True))
    return PairBatch(src=src.float(), tgt=G.apply_transform(T, src).float(), T_gt=T.float(),
                     ids=tuple(f"p{i}" for i in range(B)))


def _make(name):
    cls = registry.resolve(name)
    cfg = method_config(name, "quick")
    if issubclass(cls, Trainable):
        cfg.update({k: v for k, v in TINY.items() if k in cfg})
    return registry.build(name, cfg)


@pytest.mark.parametrize("name", registry.list_methods())
def test_method_conformance(name, tmp_path):
    method = _make(name)
    assert method.kind in ("floor", "classical", "teacher", "learned")
    assert isinstance(method.prepares, str) and method.prepares
    batch = _known_pair()
    if isinstance(method, Trainable):
        cfg = {"num_points": 16, "extent_m": 40.0, "rotation_max_deg": 10.0, "translation_max_m": 1.0,
               "noise_std_m": 0.0, "outlier_fraction": 0.0, "overlap": 1.0, "fixed_nodes": {"mode": "repeat"},
               "direction": "tgt_to_src"}
        train, val = make_split(cfg, 8, 1, "train"), make_split(cfg, 4, 2, "val")
        method.fit(train, val, FitContext(seed=0, device="cpu", progress=False, cache_dir=str(tmp_path),
                                          checkpoint_dir=str(tmp_path / "ckpt")))
        assert method.num_parameters() > 0
    reg = method.register(batch)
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
    if method.kind in ("classical", "teacher"):
        if name == "kiss_icp":
            pytest.skip("KISS-ICP's default kernel (sigma 2 m) is for dense LiDAR; checked below with sigma for sparse clouds")
        err = (T[:, :3, 3].double() - batch.T_gt[:, :3, 3].double()).norm(dim=-1)
        moved = G.apply_transform(T.double(), batch.src.double())
        assert (moved - batch.tgt.double()).norm(dim=-1).max() < 1e-3, name
        assert err.max() < 1e-3, name


def test_kiss_icp_recovers_the_known_pair_with_a_sparse_cloud_kernel():
    method = registry.create("kiss_icp", **{**method_config("kiss_icp"), "initial_threshold": 10.0})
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
