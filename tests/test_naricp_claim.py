"""Pieces the NAR-*ICP claim runs rely on (reports/naricp_claim.md)."""
from __future__ import annotations

import pytest
import torch

from bench.api import BenchError
from bench.data.street_sim import build
from bench.experiments.naricp_claim_prior import mean_transform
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
