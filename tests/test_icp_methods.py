"""The teacher rows p2p_icp / p2l_icp / g_icp through the registry and their configs."""
from __future__ import annotations

import math

import pytest
import torch

from bench.api import PairBatch
from bench.config import method_config
from bench.factory import create
from bench.geometry import apply_transform, axis_angle_to_matrix, make_transform, rotation_angle_deg
from bench.icp import TeacherConfig, run_icp

TEACHERS = ["p2p_icp", "p2l_icp", "g_icp"]


def known_pairs(B=4, N=64, seed=0):
    g = torch.Generator().manual_seed(seed)
    src = torch.rand(B, N, 3, generator=g) * 80 - 40
    R = axis_angle_to_matrix(torch.randn(B, 3, generator=g), torch.full((B,), math.radians(10.0)))
    t = torch.nn.functional.normalize(torch.randn(B, 3, generator=g), dim=-1)  # 1 m
    T = make_transform(R, t)
    return PairBatch(src=src, tgt=apply_transform(T, src), T_gt=T), T


@pytest.mark.parametrize("preset", ["quick", "paper"])
@pytest.mark.parametrize("name", TEACHERS)
def test_teacher_recovers_a_known_transform(name, preset):
    batch, T = known_pairs()
    m = create(name, preset)
    assert m.kind == "teacher" and m.name == name
    r = m.register(batch)
    assert r.ok.all()
    assert (r.T_tgt_src[:, :3, 3] - T[:, :3, 3]).norm(dim=-1).max() < 1e-3
    assert rotation_angle_deg(r.T_tgt_src[:, :3, :3].transpose(1, 2) @ T[:, :3, :3]).max() < 1e-2
    # trace: the moved source after each iteration, padded with the last one
    assert r.trace.shape == (4, m.cfg.max_iterations, 64, 3)
    last = r.trace[torch.arange(4), r.steps - 1]
    assert torch.allclose(last, r.src_final) and torch.allclose(r.trace[:, -1], r.src_final)
    assert r.adj.shape == (4, 64, 64) and (r.adj.sum(1) == 1).all()  # tgt_to_src: one source per target
    # beside each traced step, the correspondences it was fitted through: the last are the final ones
    assert r.corr_trace.shape == (4, m.cfg.max_iterations, 64) and r.corr_trace.dtype == torch.long
    assert torch.equal(r.adj[torch.arange(4)[:, None], r.corr_trace[torch.arange(4), r.steps - 1], torch.arange(64)],
                       torch.ones(4, 64, dtype=torch.bool))


@pytest.mark.parametrize("name", TEACHERS)
def test_teacher_row_is_the_hint_generator(name):
    """The row runs with exactly the settings that generate the hints (same final transform)."""
    batch, _ = known_pairs(seed=3)
    batch = batch.replace(tgt=batch.tgt + 0.05 * torch.randn(batch.tgt.shape, generator=torch.Generator().manual_seed(1)))
    m = create(name, **method_config(name))
    tr = run_icp(batch.replace(T_gt=None), TeacherConfig(algorithm=name, hints="P12", max_iterations=m.cfg.max_iterations))
    assert torch.equal(m.register(batch).T_tgt_src, tr.T_final)


def test_a_bad_pair_is_not_registered_and_does_not_raise():
    batch, _ = known_pairs(B=3)
    src = batch.src.clone()
    src[1, 0] = float("nan")
    r = create("p2p_icp", **method_config("p2p_icp")).register(batch.replace(src=src))
    assert r.ok.tolist() == [True, False, True]
    assert torch.isfinite(r.T_tgt_src).all() and r.info["skipped_pairs"] == [1]
