"""The synthetic builder: known transforms, options, seeding, caching."""
import torch

from bench import geometry as G
from bench.data import synthetic


def _cfg(**kw):
    base = {"num_points": 32, "sizes": {"train": 4, "val": 2, "test": 3}}
    base.update(kw)
    return base


def test_target_is_the_transformed_source(tmp_path):
    s = synthetic.build(_cfg(rotation_max_deg=30.0), 0, tmp_path, progress=False)["synthetic"]
    ps = s.test
    assert ps.src.shape == (3, 32, 3) and ps.src.abs().max() <= 40.0
    moved = G.apply_transform(ps.T_gt, ps.src)
    # every target point is a moved source point, in shuffled order: adj_gt says which
    assert torch.allclose(ps.adj_gt.double().transpose(1, 2) @ moved.double(), ps.tgt.double(), atol=1e-4)
    assert (ps.adj_gt.sum(1) == 1).all()
    assert not torch.equal(ps.adj_gt, torch.eye(32, dtype=torch.bool).expand(3, 32, 32))
    assert G.rotation_angle_deg(ps.T_gt[:, :3, :3]).max() <= 30.0 + 1e-4
    assert ps.T_gt[:, :3, 3].norm(dim=-1).max() <= 10.0 + 1e-5


def test_same_seed_same_data_other_seed_other_data(tmp_path):
    a = synthetic.build(_cfg(), 1, tmp_path / "a", progress=False)["synthetic"].train
    b = synthetic.build(_cfg(), 1, tmp_path / "b", progress=False)["synthetic"].train
    c = synthetic.build(_cfg(), 2, tmp_path / "c", progress=False)["synthetic"].train
    assert torch.equal(a.src, b.src) and torch.equal(a.T_gt, b.T_gt)
    assert not torch.equal(a.src, c.src)


def test_noise_outliers_partial_overlap_and_masking(tmp_path):
    s = synthetic.build(_cfg(noise_std_m=0.1, outlier_fraction=0.25, overlap=0.5, fixed_nodes={"mode": "mask"}),
                        0, tmp_path, progress=False)["synthetic"].test
    assert (~s.src_mask).any() and (~s.tgt_mask).any()  # cropped clouds are padded with masked nodes
    assert (s.src[~s.src_mask] == 0).all()
    # padding never takes part in ground-truth correspondences
    assert not s.adj_gt[~s.src_mask].any() and not s.adj_gt.transpose(1, 2)[~s.tgt_mask].any()
    rep = synthetic.build(_cfg(overlap=0.5), 0, tmp_path, progress=False)["synthetic"].test
    assert rep.src_mask.all()  # repetition padding: every node real


def test_cache_is_reused_and_rebuilt_when_truncated(tmp_path):
    synthetic.build(_cfg(), 0, tmp_path, progress=False)
    files = list((tmp_path / "synthetic").glob("*.pt"))
    assert len(files) == 1
    mtime = files[0].stat().st_mtime_ns
    synthetic.build(_cfg(), 0, tmp_path, progress=False)
    assert files[0].stat().st_mtime_ns == mtime
    files[0].write_bytes(files[0].read_bytes()[:100])
    again = synthetic.build(_cfg(), 0, tmp_path, progress=False)["synthetic"]
    assert len(again.test) == 3


def test_the_paper_protocol_is_its_keys_written_out_and_named(tmp_path):
    import pytest

    from bench.api import BenchError

    named = synthetic.build(_cfg(protocol="paper"), 0, tmp_path, progress=False)
    assert list(named) == ["synthetic-paper"]
    spelled = synthetic.build(_cfg(**synthetic.PROTOCOLS["paper"]), 0, tmp_path, progress=False)["synthetic"]
    p = named["synthetic-paper"].test
    assert p.meta["protocol"] == "paper" and "35 deg" in p.meta["description"]
    assert p.meta["hash"] == spelled.test.meta["hash"] and torch.equal(p.src, spelled.test.src)
    with pytest.raises(BenchError, match="protocol: paper sets rotation_max_deg itself"):
        synthetic.build(_cfg(protocol="paper", rotation_max_deg=90.0), 0, tmp_path, progress=False)
    with pytest.raises(BenchError, match="protocol must be one of paper or null, got 'x'"):
        synthetic.build(_cfg(protocol="x"), 0, tmp_path, progress=False)
