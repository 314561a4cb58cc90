"""The calibration (experiment=calibration, bench.report.calibration): its arithmetic on known inputs (the distance
to the paper's rows, each cell's bootstrap interval and verdict), and the whole path on a tiny sweep: the numbers
the report reads back from the runner's logged runs are the teachers' own on the same pairs."""
import numpy as np
import pytest

from bench import registry
from bench.calibrate import DATASETS, tables_of
from bench.config import compose, data_config, method_config
from bench.data import registry as data_registry
from bench.metrics import rre_deg, rte_m
from bench.report import calibration as R
from bench.report import calibration_stats as S
from bench.runner import run
from bench.schema import validate


def _cells(scale_rte, scale_rre, column="1.6", pairs=7):
    """Every teacher's every pair at ``scale`` x the paper's value."""
    return {column: {t: [{"rte": np.full(pairs, scale_rte * S.PAPER[t][column][0]),
                          "rre": np.full(pairs, scale_rre * S.PAPER[t][column][1])}] for t in S.TEACHERS}}


def test_a_rows_distance_is_the_mean_and_worst_relative_gap():
    assert S.entry(["x"], S.spread(_cells(1.0, 1.0)))["distance"] == pytest.approx((0.0, 0.0))
    assert S.entry(["x"], S.spread(_cells(1.2, 0.6)))["distance"] == pytest.approx((0.3, 0.4))


def test_bootstrap_interval_resamples_whole_pairs():
    const = np.full((10, 3), 2.5)
    assert S.bootstrap_mean_ci(const) == pytest.approx((2.5, 2.5))
    rng = np.random.default_rng(0)
    v = rng.normal(1.0, 0.5, (400, 1))
    lo, hi = S.bootstrap_mean_ci(v)
    assert lo < v.mean() < hi and hi - lo == pytest.approx(2 * 1.96 * 0.5 / 20, rel=0.2)  # ~ the normal interval
    # a pair's seeds move together: resampling pairs (not single errors) keeps the interval as wide as the pairs'
    shared = np.repeat(v, 5, axis=1)
    assert S.bootstrap_mean_ci(shared)[1] - S.bootstrap_mean_ci(shared)[0] == pytest.approx(hi - lo, rel=0.15)


def test_spread_verdicts():
    p = S.PAPER["p2p_icp"]["24"][0]

    def cell(values):
        seeds = [{"rte": np.asarray(values, float), "rre": np.asarray(values, float)}]
        return [r for r in S.spread({"24": {"p2p_icp": seeds}}) if r["metric"] == "rte"][0]

    assert cell([p * 1.1] * 7)["verdict"] == "within"
    assert cell([p * 2.0] * 7)["verdict"] == "off"  # every pair far off: the interval misses the band
    wide = cell([p * 0.2, p * 0.3, p * 3.0, p * 3.1, p * 0.2, p * 3.2, p * 0.4])  # mean 1.49 p, 7 scattered pairs
    assert wide["verdict"] == "noise" and wide["lo"] <= 1.3 * p


def test_entries_count_the_verdicts_and_tabulate_every_cell_of_any_entry():
    near = S.entry(["near"], S.spread({c: {"g_icp": _cells(1.1, 1.1, c)[c]["g_icp"]} for c in ("1.6", "24")}))
    far = S.entry(["far"], S.spread(_cells(2.0, 2.0, "24")))  # every teacher, one band
    assert near["counts"] == {"within": 4, "noise": 0, "off": 0} and near["distance"] == pytest.approx((0.1, 0.1))
    assert far["counts"] == {"within": 0, "noise": 0, "off": 6} and far["distance"] == pytest.approx((1.0, 1.0))
    table = S.format_entries([near, far], ["candidate"]).splitlines()
    assert len(table) == 4 and table[0].count("|") == 3 + 8 + 1  # 3 leading columns, 8 cells (either entry's)
    assert table[0].index("g_icp 1.6 RTE") < table[0].index("p2p_icp 24 RTE") < table[0].index("g_icp 24 RTE")
    assert "| far | 1.00 / 1.00 | 0 / 0 / 6 |" in table[3] and table[3].count("+100 %, off") == 6
    assert table[2].count("+10 %, within") == 4 and [c.strip() for c in table[2].split("|")].count("") == 2 + 4  # near lacks p2p/p2l at 24 m


def test_synthetic_entries_say_where_the_paper_falls_against_one_test_sets_range():
    rng = np.random.default_rng(0)
    seeds = [{"rte": rng.normal(S.PAPER["g_icp"]["synthetic"][0], 0.05, 64),
              "rre": rng.normal(3 * S.PAPER["g_icp"]["synthetic"][1], 0.05, 64)} for _ in range(5)]
    e = S.entry(["x"], S.spread({"synthetic": {"g_icp": seeds}}))
    assert e["outside_set_range"] == 1  # the RRE, 3x the paper's; the RTE is the paper's
    assert "paper outside one test set's range" in S.format_entries([e], ["candidate"]).splitlines()[0]


def test_bench_calibrate_only_picks_each_datasets_tables():
    tables = validate(compose(["experiment=calibration"]))["tables"]
    picked = {d: [t for t in tables if tables_of(d, t)] for d in DATASETS}
    assert all(picked.values()) and sum(map(len, picked.values())) == len(tables)
    assert {t["experiment"] for t in picked["kitti"]} == {"calibration_kitti", "calibration_kitti_knobs"}


TINY = ["progress=false", "methods=[p2p_icp,g_icp,g_icp_eps100]",
        "++data_overrides.synthetic.sizes={train: 1, val: 1, test: 5}", "++data_overrides.synthetic.num_points=16"]


def test_the_report_reads_back_the_teachers_own_errors_pooled_over_seeds(tmp_path):
    for rot in (20.0, 40.0):
        for seed in (0, 1):
            run(compose(["experiment=calibration_synthetic_knobs", f"workdir={tmp_path}", f"seed={seed}", *TINY,
                         f"++data_overrides.synthetic.rotation_max_deg={rot}"]))
    from bench.tracking import Tracker, default_uri

    cands = R.load(Tracker(default_uri(tmp_path), "bench", fallback=False), ["calibration_synthetic_knobs"])
    assert sorted(c.label for c in cands) == ["rotation_max_deg=20.0", "rotation_max_deg=40.0"]
    c = next(c for c in cands if c.label == "rotation_max_deg=40.0")
    assert c.seeds == {0, 1} and c.methods == {"": {"p2p_icp": "p2p_icp", "g_icp": "g_icp"}, "eps100": {"g_icp": "g_icp_eps100"}}
    assert R.set_settings(cands, "synthetic") == {"": "gicp_epsilon=0.001 (g_icp)", "eps100": "gicp_epsilon=0.1"}
    # the teachers themselves on the same pairs (the dataset rebuilt, registered in one batch)
    over = {"sizes": {"train": 1, "val": 1, "test": 5}, "num_points": 16, "rotation_max_deg": 40.0}
    for seed in (0, 1):
        test = next(iter(data_registry.build("synthetic", data_config("synthetic", "paper", over), seed,
                                             tmp_path / "cache", progress=False).values())).test
        b = test.batch(slice(0, len(test)))
        for suffix, name, settings in (("", "p2p_icp", {}), ("eps100", "g_icp", {"gicp_epsilon": 0.1})):
            T = registry.build(name, method_config(name, "paper", settings)).register(b).T_tgt_src.double()
            got = c.errors[suffix]["synthetic"][name][seed]
            assert got["seed"] == seed
            np.testing.assert_allclose(got["rte"], rte_m(T, b.T_gt.double()).numpy(), rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(got["rre"], rre_deg(T, b.T_gt.double()).numpy(), rtol=1e-6, atol=1e-5)
    # pooled over the seeds: the synthetic set has new pairs every seed, 2 x 5 of them
    cell = next(r for r in S.spread(c.errors[""]) if r["teacher"] == "g_icp" and r["metric"] == "rte")
    pooled = np.concatenate([e["rte"] for e in c.errors[""]["synthetic"]["g_icp"]])
    assert cell["pairs"] == 10 and cell["mean"] == pytest.approx(pooled.mean())
    page = R.render(default_uri(tmp_path), tmp_path / "out", "bench", "calibration")
    md = (tmp_path / "out" / "calibration.md").read_text()
    assert [p.name for p in page] == ["calibration.md", "calibration.csv", "report.json"]
    assert md.count("| rotation_max_deg=40.0 | ") == 2 and "| eps100 | gicp_epsilon=0.1 |" in md
