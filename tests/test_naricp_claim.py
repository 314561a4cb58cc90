"""Pieces the NAR-*ICP claim runs rely on (reports/naricp_claim.md)."""
from __future__ import annotations

import pytest
import torch

from bench.api import BenchError
from bench.data.street_sim import build
from bench.methods.floors.constant_motion import mean_transform
from bench.geometry import make_transform, random_rotation


def test_street_sim_null_band_is_dropped(tmp_path):
    cfg = {"bands": {"1.6": None, "11.3": [9.0, 13.6], "24": None}, "sizes": {"train": 2, "val": 1, "test": 1},
           "fixed_nodes": {"n": 16, "mode": "repeat"}}
    out = build(cfg, 0, tmp_path, progress=False)
    assert list(out) == ["street_sim@11.3"]
    assert len(out["street_sim@11.3"].train) == 2


def test_street_sim_all_bands_null_is_an_error(tmp_path):
    with pytest.raises(BenchError, match="null"):
        build({"bands": {"1.6": None}}, 0, tmp_path, progress=False)


def test_mean_transform_of_equal_transforms_is_that_transform():
    g = torch.Generator().manual_seed(0)
    T = make_transform(random_rotation(1, generator=g, dtype=torch.float64)[0], torch.tensor([1.0, -2.0, 3.0], dtype=torch.float64))
    got = mean_transform(T.expand(5, 4, 4))
    assert torch.allclose(got, T, atol=1e-9)
    assert torch.allclose(got[:3, :3] @ got[:3, :3].T, torch.eye(3, dtype=torch.float64), atol=1e-9)


def test_floor_methods_constant_motion_and_descriptor_match():
    """The two floors the claim is read against: the mean training motion, and matching
    shape descriptors with no learning (exact on noise-free full-overlap pairs)."""
    from bench import metrics as M
    from bench.api import FitContext
    from bench.data.synthetic import DEFAULTS, make_split
    from bench.factory import create

    cfg = dict(DEFAULTS, num_points=24, rotation_max_deg=90.0, translation_max_m=5.0)
    train, test = make_split(cfg, 16, 0, "train"), make_split(cfg, 8, 1, "test")
    prior = create("constant_motion")
    assert prior.kind == "floor"
    prior.fit(train, None, FitContext(progress=False))
    b = test.batch(slice(0, len(test)))
    T = prior.register(b).T_tgt_src
    assert torch.allclose(T, mean_transform(train.T_gt).expand_as(T))
    again = create("constant_motion")
    again.load_state_dict(prior.state_dict())
    assert torch.equal(again.register(b).T_tgt_src, T)
    match = create("descriptor_match").register(b)
    assert float(M.rte_m(match.T_tgt_src, b.T_gt).max()) < 1e-3 and match.ok.all()
    far = create("descriptor_match", k=1).register(b.replace(src=b.src + 1e3 * torch.randn_like(b.src)))
    assert float(M.rte_m(far.T_tgt_src, b.T_gt).mean()) > 1.0  # it does use the clouds


def test_shuffle_targets_is_a_dataset_option(tmp_path):
    """``shuffle_targets: true`` permutes every target cloud's points (and its mask,
    features and ground-truth correspondences with it): the same problem, another order."""
    from bench.config import compose
    from bench.runner import plan

    def built(extra):
        cfg = compose(["datasets=[synthetic]", "methods=[identity]", f"workdir={tmp_path}", "progress=false",
                       "+data_overrides.synthetic.sizes={train: 4, val: 2, test: 3}"] + extra)
        return plan(cfg).variants["synthetic"].test

    a, b = built([]), built(["+data_overrides.synthetic.shuffle_targets=true"])
    assert torch.equal(a.src, b.src) and torch.equal(a.T_gt, b.T_gt) and not torch.equal(a.tgt, b.tgt)
    assert torch.equal(a.tgt.sort(1).values, b.tgt.sort(1).values)
    idx_a = a.adj_gt.float().argmax(2)  # each source point's true target, followed through the permutation
    idx_b = b.adj_gt.float().argmax(2)
    assert torch.equal(torch.gather(a.tgt, 1, idx_a[..., None].expand(-1, -1, 3)),
                       torch.gather(b.tgt, 1, idx_b[..., None].expand(-1, -1, 3)))
    assert b.meta["targets_shuffled"] is True
