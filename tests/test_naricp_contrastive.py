"""NAR-*ICP on contrastive object embeddings (bench/methods/naricp/contrastive.py): the eight variants and their
configs, embeddings (not coordinates) as the input nodes with the teacher's trajectories unchanged, a frozen or a
fine-tuned encoder, seeded determinism, checkpoints, and a clear refusal of pairs without object points.
(The method contract itself: tests/test_conformance.py, which gives these methods object points.)"""
from __future__ import annotations

import io

import pytest
import torch

from bench.api import BenchError, FitContext, InputError
from bench.config import method_config, method_description
from bench.data.synthetic import DEFAULTS, make_split, with_object_points
from bench.factory import create
from bench.registry import list_methods

torch.set_num_threads(1)

CONTRASTIVE = [n for n in list_methods() if n.endswith("_contrastive")]
TINY = {"hidden": 8, "steps": 3, "max_iterations": 2, "val_every": 2, "checkpoint_every": 2, "k_normals": 5,
        "contrastive_steps": 4, "contrastive_dim": 8, "contrastive_channels": [8, 8], "contrastive_batch_size": 16}


@pytest.fixture(scope="module")
def data():
    cfg = dict(DEFAULTS, num_points=10, rotation_max_deg=30.0, translation_max_m=5.0)
    return (with_object_points(make_split(cfg, 8, 0, "train"), 12, (0,)),
            with_object_points(make_split(cfg, 4, 1, "val"), 12, (1,)))


def fitted(name, data, tmp_path, seed=3, **over):
    m = create(name, **method_config(name, "quick", {**TINY, **over}))
    m.fit(data[0], data[1], FitContext(seed=seed, progress=False, checkpoint_dir=str(tmp_path / "ck")))
    return m


def test_every_coordinate_model_has_its_contrastive_twin():
    assert set(CONTRASTIVE) == {f"naricp_{v}_contrastive" for v in
                                ("p2pv1", "p2pv2", "p2l", "gicp", "p2pv1_plus", "p2pv2_plus", "p2l_plus", "gicp_plus")}
    for name in CONTRASTIVE:
        twin = name[: -len("_contrastive")]
        for preset in ("quick", "paper"):
            cfg, base = method_config(name, preset), method_config(twin, preset)
            extra = {k: v for k, v in cfg.items() if k not in base}
            assert set(extra) == {"use_coords"} | {k for k in extra if k.startswith("contrastive_")}
            assert {k: cfg[k] for k in base} == base  # the coordinate model's settings, teacher and all
            m = create(name, preset)
            assert m.name == name and m.teacher == create(twin, preset).teacher and m.plus == name.endswith("_plus_contrastive")
        d, t = method_description(name), method_description(twin)
        assert d.group == "nar" and d.label == f"{t.label} (contrastive)" and d.order > t.order
    assert method_config("naricp_gicp_plus_contrastive", "paper")["contrastive_steps"] == 5000
    assert "use_coords" not in method_config("naricp_gicp_plus") and "contrastive_dim" not in method_config("naricp_gicp")


def test_the_embeddings_are_the_input_nodes_and_the_teachers_trajectories_are_the_coordinate_models(data, tmp_path):
    m = fitted("naricp_p2pv2_plus_contrastive", data, tmp_path)
    coords = create("naricp_p2pv2_plus", **method_config("naricp_p2pv2_plus", "quick",
                                                          {k: v for k, v in TINY.items() if not k.startswith("contrastive_")}))
    coords.fit(data[0], data[1], FitContext(seed=3, progress=False))
    nar = m.model.nar
    assert "x" not in nar.encoders.probes and nar.encoders.probes["feat"].in_features == 8
    for k in ("src", "corr", "src_final", "lengths"):  # the same teacher on the same centroids
        assert torch.equal(getattr(m._traj, k), getattr(coords._traj, k)), k
    b = data[1].batch(slice(0, 4))
    r = m.register(b)
    assert r.ok.all() and torch.isfinite(r.T_tgt_src).all()
    # other objects at the same centroids: another input, another answer
    other = m.register(b.replace(src_points=b.src_points.flip(1), tgt_points=b.tgt_points.flip(1)))
    assert not torch.equal(other.src_final, r.src_final)
    with pytest.raises(InputError, match="object_points"):
        m.register(b.replace(src_points=None, tgt_points=None))


def test_a_frozen_encoder_stays_as_its_own_training_left_it_and_a_fine_tuned_one_moves(data, tmp_path):
    logged = []
    m = create("naricp_gicp_contrastive", **method_config("naricp_gicp_contrastive", "quick", TINY))
    fig = m.fit(data[0], data[1], FitContext(seed=0, progress=False, log=lambda x, s: logged.append(dict(x))))
    assert any(k.startswith("contrastive/") for x in logged for k in x)
    assert {"contrastive_val_top1", "contrastive_val_top1_untrained", "contrastive_objects"} <= set(fig)
    from bench.methods.contrastive.training import distinct_objects, fit_encoder

    train = data[0]
    objects = torch.cat([distinct_objects(train.src_points, train.src_mask), distinct_objects(train.tgt_points, train.tgt_mask)])
    alone, _ = fit_encoder(objects, distinct_objects(data[1].src_points, data[1].src_mask), m.contrastive, 0)
    for k, v in alone.encoder.state_dict().items():
        assert torch.equal(m.model.encoder.state_dict()[k], v), k  # NAR training left the frozen encoder alone
    tuned = create("naricp_gicp_contrastive", **method_config("naricp_gicp_contrastive", "quick",
                                                                {**TINY, "contrastive_finetune": True}))
    tuned.fit(data[0], data[1], FitContext(seed=0, progress=False))
    assert any(not torch.equal(tuned.model.encoder.state_dict()[k], v) for k, v in alone.encoder.state_dict().items()
               if v.is_floating_point())


def test_same_seed_same_model_and_the_checkpoint_round_trip(data, tmp_path):
    a = fitted("naricp_gicp_plus_contrastive", data, tmp_path / "a")
    b = fitted("naricp_gicp_plus_contrastive", data, tmp_path / "b")
    batch = data[1].batch(slice(0, 4))
    assert torch.equal(a.register(batch).T_tgt_src, b.register(batch).T_tgt_src)
    c = fitted("naricp_gicp_plus_contrastive", data, tmp_path / "c", seed=4)
    assert not torch.equal(a.register(batch).T_tgt_src, c.register(batch).T_tgt_src)
    buf = io.BytesIO()
    torch.save(a.state_dict(), buf)
    buf.seek(0)
    d = create("naricp_gicp_plus_contrastive", **method_config("naricp_gicp_plus_contrastive", "quick", TINY))
    d.load_state_dict(torch.load(buf, weights_only=True))
    assert torch.equal(a.register(batch).T_tgt_src, d.register(batch).T_tgt_src)
    assert list((tmp_path / "a" / "ck" / "encoder").glob("step-*.pt"))  # the encoder's own checkpoints


def test_training_pairs_without_object_points_are_refused(tmp_path):
    cfg = dict(DEFAULTS, num_points=10)
    m = create("naricp_p2pv1_contrastive", **method_config("naricp_p2pv1_contrastive", "quick", TINY))
    with pytest.raises(BenchError, match="object_points"):
        m.fit(make_split(cfg, 4, 0, "train"), None, FitContext(progress=False))
