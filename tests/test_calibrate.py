"""The calibration's arithmetic (bench.data.calibrate): the distance to the paper's rows, and each cell's
bootstrap interval and verdict, on known inputs."""
import numpy as np
import pytest

from bench.data import calibrate as C


def _rows(rte, rre):
    return {"1.6": {t: {"rte": rte * C.PAPER[t]["1.6"][0], "rre": rre * C.PAPER[t]["1.6"][1]} for t in C.TEACHERS}}


def test_distance_is_the_mean_and_worst_relative_gap():
    assert C.distance(_rows(1.0, 1.0), ["1.6"]) == pytest.approx((0.0, 0.0))
    assert C.distance(_rows(1.2, 0.6), ["1.6"]) == pytest.approx((0.3, 0.4))


def test_bootstrap_interval_resamples_whole_pairs():
    const = np.full((10, 3), 2.5)
    assert C.bootstrap_mean_ci(const) == pytest.approx((2.5, 2.5))
    rng = np.random.default_rng(0)
    v = rng.normal(1.0, 0.5, (400, 1))
    lo, hi = C.bootstrap_mean_ci(v)
    assert lo < v.mean() < hi and hi - lo == pytest.approx(2 * 1.96 * 0.5 / 20, rel=0.2)  # ~ the normal interval
    # a pair's seeds move together: resampling pairs (not single errors) keeps the interval as wide as the pairs'
    shared = np.repeat(v, 5, axis=1)
    assert C.bootstrap_mean_ci(shared)[1] - C.bootstrap_mean_ci(shared)[0] == pytest.approx(hi - lo, rel=0.15)


def test_spread_verdicts():
    p = C.PAPER["p2p_icp"]["24"][0]

    def cell(values):
        seeds = [{"rte": np.asarray(values, float), "rre": np.asarray(values, float)}]
        return [r for r in C.spread({"24": {"p2p_icp": seeds}}) if r["metric"] == "rte"][0]

    assert cell([p * 1.1] * 7)["verdict"] == "within"
    assert cell([p * 2.0] * 7)["verdict"] == "off"  # every pair far off: the interval misses the band
    wide = cell([p * 0.2, p * 0.3, p * 3.0, p * 3.1, p * 0.2, p * 3.2, p * 0.4])  # mean 1.49 p, 7 scattered pairs
    assert wide["verdict"] == "noise" and wide["lo"] <= 1.3 * p


def test_teachers_none_is_open3ds_point_to_plane_even_though_the_method_config_sets_the_fallback():
    from bench.config import method_config

    assert method_config("p2l_icp", "paper")["p2l_stability"] == C.P2L_STABILITY  # what `None` has to undo
    assert C.teachers(None)["p2l_icp"].cfg.p2l_stability is None
    assert C.teachers()["p2l_icp"].cfg.p2l_stability == C.P2L_STABILITY
    over = C.teachers(None, over=C.PAPER_TEACHERS)
    assert over["p2l_icp"].cfg.p2l_stability is None and over["g_icp"].cfg.gicp_epsilon == 0.1


def test_trade_off_entries_count_the_verdicts_and_tabulate_every_cell():
    def cells(scale):  # every pair at scale x the paper's value, in two bands
        seeds = {c: {"g_icp": [{"rte": np.full(7, scale * C.PAPER["g_icp"][c][0]),
                                "rre": np.full(7, scale * C.PAPER["g_icp"][c][1])}]} for c in ("1.6", "24")}
        return C.spread(seeds)

    near, far = C.trade_off_entry("near", cells(1.1)), C.trade_off_entry("far", cells(2.0))
    assert near["counts"] == {"within": 4, "noise": 0, "off": 0} and near["distance"] == pytest.approx((0.1, 0.1))
    assert far["counts"] == {"within": 0, "noise": 0, "off": 4} and far["distance"] == pytest.approx((1.0, 1.0))
    table = C.format_trade_offs([near, far]).splitlines()
    assert len(table) == 4 and "g_icp 24 RRE" in table[0]
    assert "| far | 1.00 / 1.00 | 0 / 0 / 4 |" in table[3] and table[3].count("+100 %, off") == 4


def test_synthetic_trade_offs_say_where_the_paper_falls_against_one_test_sets_range():
    rng = np.random.default_rng(0)
    seeds = [{"rte": rng.normal(C.PAPER[t]["synthetic"][0], 0.05, 64), "rre": rng.normal(3 * C.PAPER[t]["synthetic"][1], 0.05, 64)}
             for t in ("g_icp",) for _ in range(5)]
    e = C.trade_off_entry("x", C.spread({"synthetic": {"g_icp": seeds}}))
    assert e["outside_set_range"] == 1  # the RRE, 3x the paper's; the RTE is the paper's
    assert "paper outside one test set's range" in C.format_trade_offs([e]).splitlines()[0]
