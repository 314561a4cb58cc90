"""Known answers for the paper's metrics."""
import math

import numpy as np
import pytest
import torch

from bench import geometry as G
from bench import metrics as M


def _T(angle_deg, t):
    R = G.axis_angle_to_matrix(torch.tensor([[0.0, 0, 1]], dtype=torch.float64), torch.tensor([math.radians(angle_deg)], dtype=torch.float64))
    return G.make_transform(R, torch.tensor([t], dtype=torch.float64))


def test_rte_rre_known_values():
    ref = _T(0.0, [0, 0, 0])
    est = _T(30.0, [3.0, 4.0, 0.0])
    assert M.rte_m(est, ref).item() == pytest.approx(5.0)
    assert M.rre_deg(est, ref).item() == pytest.approx(30.0, abs=1e-9)
    assert M.rre_deg(_T(179.0, [0, 0, 0]), ref).item() == pytest.approx(179.0, abs=1e-7)
    # tiny rotations are not swallowed by the arccos
    assert M.rre_deg(_T(1e-4, [0, 0, 0]).float(), ref.float()).item() == pytest.approx(1e-4, rel=1e-2)


def test_mse_per_axis_respects_mask():
    x = torch.zeros(1, 4, 3)
    ref = torch.zeros(1, 4, 3)
    ref[0, :, 0] = torch.tensor([1.0, 1.0, 1.0, 100.0])
    mask = torch.tensor([[True, True, True, False]])
    assert M.mse_per_axis(x, ref, mask)[0].tolist() == [1.0, 0.0, 0.0]


def test_correspondence_scores_against_sklearn():
    sk = pytest.importorskip("sklearn.metrics")
    g = torch.Generator().manual_seed(0)
    pred = torch.rand(3, 10, 12, generator=g) > 0.7
    ref = torch.rand(3, 10, 12, generator=g) > 0.8
    sm = torch.ones(3, 10, dtype=torch.bool)
    sm[:, 8:] = False
    s = M.correspondence_scores(pred, ref, sm, None)
    for b in range(3):
        p, r = pred[b, :8].flatten().numpy(), ref[b, :8].flatten().numpy()
        assert s["precision"][b].item() == pytest.approx(sk.precision_score(r, p, zero_division=0))
        assert s["recall"][b].item() == pytest.approx(sk.recall_score(r, p, zero_division=0))
        assert s["f1"][b].item() == pytest.approx(sk.f1_score(r, p, zero_division=0))
        assert s["balanced_acc"][b].item() == pytest.approx(sk.balanced_accuracy_score(r, p))


def test_box_stats_tukey_outliers():
    v = np.array([1.0, 2, 3, 4, 5, 6, 7, 8, 100])
    s = M.box_stats(v)
    assert s["median"] == 5.0 and s["iqr"] == 4.0 and s["outliers"] == 1.0 and s["count"] == 9


def test_summarize_all_pairs_vs_registered_and_both_protocols():
    table = {
        "ok": np.array([True, True, True, False]),
        "gt/rte_m": np.array([0.1, 0.2, 3.0, 0.1]),
        "gt/rre_deg": np.array([0.1, 1.0, 0.1, 0.1]),
    }
    for m in M.PAIR_METRICS[2:]:
        table[f"gt/{m}"] = np.ones(4)
    s = M.summarize(table, "gt/", M.RRThresholds(2.0, 0.6))
    assert s["gt/rr"] == 25.0 and s["gt/rr_paper"] == 25.0  # only pair 0: pair 1 fails RRE<0.6, pair 3 not ok
    assert s["gt/rr_geotransformer"] == 50.0  # RRE < 5 deg lets pair 1 in
    assert s["gt/rte_m"] == pytest.approx(np.mean([0.1, 0.2, 3.0, 0.1]))
    assert s["gt/rte_m_registered"] == pytest.approx(0.1)
    assert s["gt/failed"] == 1.0
    assert s["gt/rte_m_median"] == pytest.approx(0.15)


def test_bounded_means_leave_out_the_diverged_and_the_unreturned_pairs():
    table = {"ok": np.array([True, True, True, False, True]),
             "gt/rte_m": np.array([0.5, 1.5, 1e10, 0.25, np.inf]),
             "gt/rre_deg": np.array([1.0, 3.0, 90.0, 0.5, 2.0])}
    for m in M.PAIR_METRICS[2:]:
        table[f"gt/{m}"] = np.array([1.0, 2.0, 1e20, 4.0, 5.0])
    s = M.summarize(table, "gt/", M.RRThresholds(2.0, 0.6))
    assert s["gt/failed_bounded"] == 3.0  # beyond the bound, not returned, not finite
    assert s["gt/rte_m_bounded"] == pytest.approx(1.0) and s["gt/rre_deg_bounded"] == pytest.approx(2.0)
    assert s["gt/mse_x_bounded"] == pytest.approx(1.5) and s["gt/f1_bounded"] == pytest.approx(1.5)
    assert s["gt/rte_m"] > 1e9  # the mean over all pairs is as it was
    assert M.bounded(table, "gt/", bound=2e10)["gt/failed_bounded"] == 2.0
    assert M.within_bound(np.array([M.FAIL_RTE_M, M.FAIL_RTE_M * 1.01]), np.array([True, True])).tolist() == [True, False]


def test_recall_curve_at_the_protocol_thresholds_is_rr():
    rte = np.array([0.1, 0.5, 1.9, 2.5, 0.1])
    rre = np.array([0.1, 0.5, 0.5, 0.1, 0.7])
    ok = np.array([True, True, True, True, False])
    curve = M.recall_curve(rte, rre, ok, np.array([0.2, 1.0, 2.0, 3.0]), 0.6)
    assert curve.tolist() == [20.0, 40.0, 60.0, 80.0]
    assert M.recall_curve(rte, rre, ok, 2.0, np.array([0.6]))[0] == pytest.approx(
        M.summarize({"ok": ok, "gt/rte_m": rte, "gt/rre_deg": rre, **{f"gt/{m}": np.ones(5) for m in M.PAIR_METRICS[2:]}},
                    "gt/")["gt/rr"])
    assert np.isnan(M.recall_curve(rte[:0], rre[:0], ok[:0], 2.0, np.array([0.6]))).all()


def test_per_pair_perfect_and_step_mse():
    g = torch.Generator().manual_seed(0)
    src = torch.rand(2, 16, 3, generator=g, dtype=torch.float64) * 10
    T = _T(20.0, [1, 2, 3]).expand(2, 4, 4)
    tgt = G.apply_transform(T, src)
    m = torch.ones(2, 16, dtype=torch.bool)
    out = M.per_pair(src, tgt, m, m, T, T)
    assert out["rte_m"].max() < 1e-12 and out["f1"].min() == 1.0 and out["mse_x"].max() < 1e-20
    trace = torch.zeros(2, 3, 16, 3, dtype=torch.float64)
    ref = trace.clone()
    ref[:, 1] += 1.0
    per = M.step_mse(trace, torch.tensor([3, 2]), ref, torch.tensor([3, 3]), m)
    assert [len(p) for p in per] == [3, 2] and per[0].tolist() == [0.0, 1.0, 0.0]
    curve = M.step_curve(per + [np.array([4.0, np.nan, 2.0, 8.0])])  # a third pair: longer, one NaN step
    assert curve["step"].tolist() == [1, 2, 3, 4] and curve["pairs"].tolist() == [3, 2, 2, 1]
    assert curve["mean"].tolist() == [4 / 3, 1.0, 1.0, 8.0] and curve["median"].tolist() == [0.0, 1.0, 1.0, 8.0]
    assert "corr_acc" not in curve


def test_step_corr_acc_counts_real_queries_matched_as_the_teacher_matched_them():
    ref = torch.tensor([[[0, 1, 2, 3], [1, 1, 2, 3], [1, 1, 2, 3]]])  # (1, 3 steps, 4 targets)
    pred = torch.tensor([[[0, 1, 0, 0], [1, 1, 2, -1], [1, 1, 2, 3], [1, 1, 2, 3]]])  # 4 steps, one past the teacher
    mask = torch.tensor([[True, True, True, False]])  # the last target is padding
    acc = M.step_corr_acc(pred, torch.tensor([4]), ref, torch.tensor([3]), mask)
    assert len(acc) == 1 and acc[0].tolist() == [2 / 3, 1.0, 1.0]
    # no corr_ref entry (-1) is ever a hit, even where the prediction is -1 too
    none = M.step_corr_acc(torch.full((1, 1, 2), -1), torch.tensor([1]), torch.full((1, 1, 2), -1), torch.tensor([1]))
    assert none[0].tolist() == [0.0]
    curve = M.step_curve([np.zeros(3), np.zeros(1)], acc + [np.array([0.5])])
    assert np.allclose(curve["corr_acc"], [(2 / 3 + 0.5) / 2, 1.0, 1.0])


def test_argmax_accuracy_is_each_querys_most_likely_counterpart_against_the_reference():
    ref = torch.zeros(1, 3, 4, dtype=torch.bool)
    ref[0, [0, 1, 2], [0, 1, 2]] = True  # target 3 has no reference match: not counted
    adj = torch.full((1, 3, 4), 0.1)
    adj[0, 0, 0] = adj[0, 2, 1] = adj[0, 2, 2] = 0.4  # target 0 right, 1 wrong (source 2), 2 right; all below 0.5
    sm, tm = torch.ones(1, 3, dtype=torch.bool), torch.ones(1, 4, dtype=torch.bool)
    assert M.argmax_accuracy(adj, ref, sm, tm).tolist() == [2 / 3]
    assert M.correspondence_scores(adj, ref, sm, tm)["recall"].tolist() == [0.0]  # the thresholded scores miss it
    sm2 = torch.tensor([[True, True, False]])  # source 2 is padding: target 1 falls back to its next best
    assert M.argmax_accuracy(adj[:, :, :2], ref[:, :, :2], sm2, tm[:, :2]).tolist() == [0.5]
    # src_to_tgt: the sources are the queries (source 1 ties at 0.1 and takes target 0; source 2 takes target 1)
    assert M.argmax_accuracy(adj, ref, sm, tm, "src_to_tgt").tolist() == [1 / 3]
    assert torch.isnan(M.argmax_accuracy(adj, torch.zeros_like(ref), sm, tm)).all()
