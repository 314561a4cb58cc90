"""The simulated street: bands, ground truth that aligns its centroids, seeded determinism."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree

from bench.config import data_config
from bench.data import street_sim as ss

SMALL = {"sizes": {"train": 6, "val": 3, "test": 3}, "pairs_per_street": 6}


def _mutual(A, B, gate=1.0):
    dA, iA = cKDTree(A).query(B)
    _, iB = cKDTree(B).query(A)
    keep = (iB[iA] == np.arange(len(B))) & (dA < gate)
    return dA[keep]


def test_bands_ground_truth_and_labels(tmp_path):
    cfg = {**data_config("street_sim", "quick"), **SMALL, "fixed_nodes": {"n": 64, "mode": "mask"}}
    out = ss.build(cfg, seed=0, cache_dir=tmp_path, progress=False)
    assert set(out) == {"street_sim@1.6", "street_sim@11.3", "street_sim@24"}
    for name, splits in out.items():
        lo, hi = cfg["bands"][name.split("@")[1]]
        for split, ps in splits.items():
            assert ps.meta["simulated"] is True and ps.meta["gt"] == "simulated"
            assert len(ps) == SMALL["sizes"][split] and ps.src_feat.shape[-1] == 9
            d = ps.T_gt[:, :3, 3].norm(dim=1)
            assert ((d >= lo - 0.3) & (d <= hi + 0.3)).all(), (name, d)
            res, res0 = [], []
            for k in range(len(ps)):
                s = ps.src[k][ps.src_mask[k]].double().numpy()
                t = ps.tgt[k][ps.tgt_mask[k]].double().numpy()
                T = ps.T_gt[k].double().numpy()
                res += list(_mutual(t, s @ T[:3, :3].T + T[:3, 3]))
                res0 += list(_mutual(t, s))
            assert len(res) >= 3 * len(ps) and np.median(res) < 0.4, (name, len(res), np.median(res))
            assert len(res0) < 0.5 * len(res)


def test_seeded_and_splits_from_different_streets(tmp_path):
    a = ss.build(SMALL, seed=1, cache_dir=tmp_path / "a", progress=False)["street_sim@11.3"]
    b = ss.build(SMALL, seed=1, cache_dir=tmp_path / "b", progress=False)["street_sim@11.3"]
    c = ss.build(SMALL, seed=2, cache_dir=tmp_path / "c", progress=False)["street_sim@11.3"]
    assert torch.equal(a.train.src, b.train.src) and torch.equal(a.test.T_gt, b.test.T_gt)
    assert not torch.equal(a.train.src, c.train.src)
    assert not torch.equal(a.train.src[:3], a.test.src[:3])


def test_occlusion_hides_objects_behind_a_facade():
    world = ss.World(
        samples=np.array([[10.0, 0.0, 4.0], [10.0, 1.0, 4.0], [10.0, -1.0, 4.0], [20.0, 0.0, 3.5], [0.0, 20.0, 3.5]]),
        owner=np.array([0, 0, 0, 1, 2]),
        classes=np.array([50, 80, 80], np.int32),
        poses=np.eye(4)[None],
    )
    seen = ss.observe(world, 0, np.random.default_rng(0), range_m=50.0, miss_prob=0.0)
    assert sorted(seen.classes.tolist()) == [50, 80]  # the pole behind the building is hidden
    assert seen.centroids[seen.classes == 80][0, 1] > 15


def test_node_order_does_not_give_away_correspondences(tmp_path):
    """Both scans of a street list objects in world order; the builder shuffles the target."""
    from bench.config import data_config
    from bench.data import street_sim

    cfg = data_config("street_sim", "quick", {"sizes": {"train": 4, "val": 2, "test": 16}})
    for name, sp in street_sim.build(cfg, 0, tmp_path, progress=False).items():
        a = sp.test.adj_gt
        on_diagonal = a.diagonal(dim1=1, dim2=2).sum().item() / max(1, a.sum().item())
        assert on_diagonal < 0.1, (name, on_diagonal)


def test_geotransformer_protocol_pairs_are_about_ten_metres_apart(tmp_path):
    from bench.config import data_config
    from bench.data.street_sim import build

    cfg = data_config("street_sim", "quick", {"protocol": "geotransformer", "sizes": {"train": 12, "val": 4, "test": 8}})
    out = build(cfg, 0, tmp_path, progress=False)
    assert list(out) == ["street_sim@10"]
    sp = out["street_sim@10"]
    d = sp.test.T_gt[:, :3, 3].norm(dim=-1)
    assert (d > 7.0).all() and (d <= 10.0 + 1e-4).all()
    assert sp.test.meta["protocol"] == "geotransformer" and sp.test.meta["simulated"]
    streets = {k: {i.split("/")[1] for i in v.ids} for k, v in sp.items()}
    assert streets["train"] and streets["test"]  # split names prefix ids: train/, val/, test/ use separate streets
    assert all(i.startswith("test/") for i in sp.test.ids) and all(i.startswith("train/") for i in sp.train.ids)


# --- profiles (issue 12 item 4): legacy pinned, kitti00 calibrated on SemanticKITTI sequence 00 -----------------------

#: computed from the code before profiles existed (seed 3, SMALL): test ids, sum of T_gt / src of the test split, sum
#: of the train split's targets, and the cache file name
LEGACY_SEED3 = {
    "street_sim@1.6": (["test/street1/00183-00185", "test/street1/00004-00006", "test/street1/00171-00173"],
                       6.894418433075771, 2091.6628460884094, -179.8631547689438),
    "street_sim@11.3": (["test/street1/00413-00427", "test/street1/00613-00627", "test/street1/00216-00230"],
                        -23.240077804774046, 1290.6489013433456, 502.5567715167999),
    "street_sim@24": (["test/street1/00192-00220", "test/street1/00585-00613", "test/street1/00108-00137"],
                      -56.53670324385166, 715.5214707609266, 29.202111333608627),
}

#: ``bench data stats kitti_objects --root ../shared/data/semantickitti --geometry-only --sequences 00``
#: (paper preset, seed 0, test split = every pair; 29 / 21 / 7 pairs): per band objects per scan, NN spacing (m),
#: height (m, sensor frame), identity RTE (m) and RRE (deg); "all": the 31 distinct scans (frames 0-30) pooled
REAL_00 = {
    "1.6": {"objects_per_scan": 73.0, "nn_spacing_m": 2.8523, "height_m": -0.3955, "motion_m": 1.7201, "motion_deg": 0.3344},
    "11.3": {"objects_per_scan": 72.0, "nn_spacing_m": 2.8921, "height_m": -0.6782, "motion_m": 11.1649, "motion_deg": 1.3159},
    "24": {"objects_per_scan": 68.0, "nn_spacing_m": 2.8359, "height_m": -0.9191, "motion_m": 23.2753, "motion_deg": 2.7819},
    "all": {"objects_per_scan": 74.0, "nn_spacing_m": 2.8523, "height_m": -0.3911},
}


def _rel(sim, real, key):
    scale = max(abs(real), 0.5) if key == "height_m" else abs(real)  # as bench.data.stats.compare
    return abs(sim - real) / scale


def test_legacy_profile_is_unchanged(tmp_path):
    for cfg in (SMALL, {**SMALL, "profile": "legacy"}):
        out = ss.build(cfg, seed=3, cache_dir=tmp_path / str(len(cfg)), progress=False)
        assert set(out) == set(LEGACY_SEED3)
        for name, (ids, tsum, ssum, tgsum) in LEGACY_SEED3.items():
            sp = out[name]
            assert list(sp.test.ids) == ids and "profile" not in sp.test.meta
            assert float(sp.test.T_gt.double().sum()) == pytest.approx(tsum, abs=1e-9)
            assert float(sp.test.src.double().sum()) == pytest.approx(ssum, abs=1e-9)
            assert float(sp.train.tgt.double().sum()) == pytest.approx(tgsum, abs=1e-9)
        assert [p.name for p in (tmp_path / str(len(cfg)) / "street_sim").iterdir()] == ["splits-5173ddf9e54f23e8.pt"]
    # the yaml's `profile: legacy` hashes as before it existed (the cache of `bench data stats street_sim --preset quick`)
    from bench.data import cli
    cfg = ss.builder_cfg(dict(cli.stats_config("street_sim", "quick", None, False, None, {})), "street_sim")
    assert cfg["profile"] == "legacy" and ss.cache_key(cfg, 0) == "0ce8df76c55f1286"
    assert ss.cache_key({**cfg, "profile": "kitti00"}, 0) != "0ce8df76c55f1286"


#: computed from the code before the four-sequence profile existed (seed 3, SMALL; as LEGACY_SEED3)
KITTI00_SEED3 = {
    "street_sim-kitti00@1.6": (["test/street1/00676-00678", "test/street1/00279-00281", "test/street1/00158-00160"],
                               7.582529469276778, 759.012092710007, 2972.580630391836),
    "street_sim-kitti00@11.3": (["test/street1/00623-00637", "test/street1/00214-00228", "test/street1/00112-00126"],
                                -21.999586222460493, 1117.748652977869, -77.43002329859883),
    "street_sim-kitti00@24": (["test/street1/00156-00184", "test/street1/00265-00293", "test/street1/00063-00092"],
                              -57.59432785020908, -751.2320672078058, 1903.4649793899152),
}


def test_kitti00_profile_is_unchanged(tmp_path):
    """The sequence-00 profile generates the same pairs under the same cache key as before later profiles existed."""
    out = ss.build({**SMALL, "profile": "kitti00"}, seed=3, cache_dir=tmp_path, progress=False)
    assert set(out) == set(KITTI00_SEED3)
    for name, (ids, tsum, ssum, tgsum) in KITTI00_SEED3.items():
        sp = out[name]
        assert list(sp.test.ids) == ids and sp.test.meta["profile"] == "kitti00"
        assert float(sp.test.T_gt.double().sum()) == pytest.approx(tsum, abs=1e-9)
        assert float(sp.test.src.double().sum()) == pytest.approx(ssum, abs=1e-9)
        assert float(sp.train.tgt.double().sum()) == pytest.approx(tgsum, abs=1e-9)
    assert [p.name for p in (tmp_path / "street_sim").iterdir()] == ["splits-7de21100d8607189.pt"]


def test_profile_is_checked(tmp_path):
    from bench.api import BenchError

    with pytest.raises(BenchError, match="profile must be one of legacy, kitti00, semantic4, got 'kitti'"):
        ss.build({**SMALL, "profile": "kitti"}, seed=0, cache_dir=tmp_path, progress=False)


def _kitti00_stats(tmp_path, extra=None):
    from bench.data import cli
    from bench.data.stats import pairset_stats

    cfg = cli.stats_config("street_sim", "quick", None, False, None,
                           {"profile": "kitti00", "sizes": {"train": 2, "val": 2, "test": 48}, "pairs_per_street": 8,
                            **(extra or {})})
    out = ss.build(ss.builder_cfg(cfg, "street_sim"), seed=0, cache_dir=tmp_path, progress=False)
    return out, {name: pairset_stats(sp.test) for name, sp in out.items()}


@pytest.mark.slow  # make test-slow (CI); the default run stays under 5 minutes
def test_kitti00_profile_matches_the_real_scans(tmp_path):
    out, rows = _kitti00_stats(tmp_path)
    assert set(rows) == {"street_sim-kitti00@1.6", "street_sim-kitti00@11.3", "street_sim-kitti00@24"}
    for name, r in rows.items():
        band = name.split("@")[1]
        meta = out[name].test.meta
        assert meta["profile"] == "kitti00" and "kitti00" in meta["description"] and meta["simulated"]
        for key in ("objects_per_scan", "nn_spacing_m", "motion_m", "motion_deg"):
            assert _rel(r[key], REAL_00[band][key], key) <= 0.2, (name, key, r[key], REAL_00[band][key])
        # heights: the pooled 31 scans (and the 1.6 m band, 29 of them); the 11.3 m / 24 m bands' targets are the
        # last 16 / 2 scans of the 31 (-0.68 / -0.92 m), which no stationary street matches together with -0.40 m
        assert _rel(r["height_m"], REAL_00["all"]["height_m"], "height_m") <= 0.2, (name, r["height_m"])
        assert _rel(r["height_m"], REAL_00["1.6"]["height_m"], "height_m") <= 0.2, (name, r["height_m"])
    legacy = {"1.6": 4.88, "11.3": 4.71, "24": 5.04}  # legacy NN spacing (reports/calibration.md): far off
    assert all(_rel(legacy[b], REAL_00[b]["nn_spacing_m"], "nn_spacing_m") > 0.5 for b in legacy)


def test_kitti00_profile_names_itself_with_a_frame_protocol(tmp_path):
    cfg = {**SMALL, "profile": "kitti00", "frame_protocol": "paper"}
    out = ss.build(cfg, seed=0, cache_dir=tmp_path, progress=False)
    assert set(out) == {"street_sim-kitti00-paper@1.6", "street_sim-kitti00-paper@11.3", "street_sim-kitti00-paper@24"}
    meta = out["street_sim-kitti00-paper@1.6"].test.meta
    assert meta["profile"] == "kitti00" and meta["frame_protocol"] == "paper"


REAL_ROOT = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "semantickitti"


@pytest.mark.skipif(not (REAL_ROOT / "sequences" / "00" / "velodyne").is_dir(), reason="real scans not present")
def test_real_constants_still_hold(tmp_path):
    """REAL_00 recomputed from the scans (when ../shared/data is there), as ``bench data stats kitti_objects``."""
    from bench.data import cli, registry
    from bench.data.stats import pairset_stats

    cfg = cli.stats_config("kitti_objects", "paper", str(REAL_ROOT), True, ["00"], {})
    out = registry.build("kitti_objects", cfg, 0, tmp_path, progress=False)
    for name, sp in out.items():
        r, want = pairset_stats(sp.test), REAL_00[name.split("@")[1]]
        for key, v in want.items():
            assert r[key] == pytest.approx(v, abs=0.01), (name, key)


# --- profile semantic4 (issue 26 item 3): fitted to the semantic objects of sequences 00, 02, 04, 06 ------------------

#: ``bench data stats kitti_objects --root ../shared/data/semantickitti_paper --preset paper`` (seed 0; frames 0-9 of each
#: sequence, SGPR's rules; reports/data_semantickitti_paper.md): the 40 labelled scans pooled ("scans", class = mean
#: objects per scan) and the pooled pairs of the two bands that have any (35 and 9 pairs; none 24 m apart)
REAL_SEM4 = {
    "scans": {"objects_per_scan": 30.0, "nn_spacing_m": 4.2636, "height_m": -0.468,
              "classes": {"car": 4.05, "truck": 0.35, "other-vehicle": 0.725, "building": 3.25, "fence": 3.275,
                          "vegetation": 10.725, "trunk": 4.85, "pole": 1.325, "traffic-sign": 0.7}},
    "1.6": {"objects_per_scan": 30.0, "motion_m": 1.3459, "motion_deg": 0.1087, "shared": 0.79},
    "11.3": {"objects_per_scan": 32.0, "motion_m": 10.5665, "motion_deg": 0.2921, "shared": 0.3603},
}


@pytest.mark.slow  # make test-slow (CI); the default run stays under 5 minutes
def test_semantic4_profile_fits_the_four_sequences(tmp_path):
    """Class mix, density, heights and the objects a scan shares with its partner per band, within 20 % (a class's share
    of the objects within 5 points) of the real scans; kitti00, fitted to geometry-only objects, is far off."""
    from bench.data import stats_cli, stats_page

    cfg = stats_cli.stats_config("street_sim", "quick", None, False, None,
                                 {"profile": "semantic4", "sizes": {"train": 2, "val": 2, "test": 32}, "pairs_per_street": 8})
    sim = stats_cli.describe("street_sim", "street_sim", cfg, 0, tmp_path, "test")
    assert set(sim.bands) == {"street_sim-semantic4@1.6", "street_sim-semantic4@11.3", "street_sim-semantic4@24"}
    real_bands = {b: REAL_SEM4[b] for b in ("1.6", "11.3")}
    fit = stats_page.fit(REAL_SEM4["scans"], real_bands, stats_cli._pooled_scans(sim), stats_cli._pooled_bands(sim))
    assert len(fit) == 3 + 9 + 2 * 4 and all(c["ok"] for c in fit.values()), {k: c for k, c in fit.items() if not c["ok"]}
    meta = ss.build(ss.builder_cfg(cfg, "street_sim"), 0, tmp_path, progress=False)["street_sim-semantic4@1.6"].test.meta  # cached
    assert meta["profile"] == "semantic4" and "00, 02, 04, 06" in meta["description"]
    # sharing falls with distance as on the real scans (79 % -> 36 %)
    shared = [sim.bands[f"street_sim-semantic4@{b}"]["shared"] for b in ("1.6", "11.3", "24")]
    assert shared[0] > shared[1] > shared[2]
    kitti00 = {"objects_per_scan": 68.0, "nn_spacing_m": 2.78}  # reports/data_semantickitti_paper.md
    assert _rel(kitti00["objects_per_scan"], REAL_SEM4["scans"]["objects_per_scan"], "objects_per_scan") > 1.0


SEM4_ROOT = Path(__file__).resolve().parents[2] / "shared" / "data" / "semantickitti_paper"


@pytest.mark.skipif(not (SEM4_ROOT / "sequences" / "06" / "labels").is_dir(), reason="semantickitti_paper not present")
def test_real_semantic_constants_still_hold(tmp_path):
    """REAL_SEM4 recomputed from the 40 labelled scans, as ``bench data stats kitti_objects`` does."""
    from bench.data import stats_cli

    cfg = stats_cli.stats_config("kitti_objects", "paper", str(SEM4_ROOT), False, None, {})
    real = stats_cli.describe("kitti_objects", "kitti_objects", cfg, 0, tmp_path, "test")
    scans = stats_cli._pooled_scans(real)
    assert scans["scans"] == 40
    for k, v in REAL_SEM4["scans"].items():
        assert scans[k] == (pytest.approx(v, abs=0.01) if k != "classes" else {c: pytest.approx(x, abs=0.01) for c, x in v.items()})
    bands = stats_cli._pooled_bands(real)
    assert set(bands) == {"1.6", "11.3"} and real.bands["kitti_objects@24"].startswith("no pair 21-27 m apart")
    for b in ("1.6", "11.3"):
        for k, v in REAL_SEM4[b].items():
            assert bands[b][k] == pytest.approx(v, abs=0.01), (b, k)
