"""The paper's tables (bench.report.paper) from hand-built rows: layout, marks, scaling, pairing,
missing cells, and their Markdown / LaTeX / HTML / CSV text. No MLflow."""
from __future__ import annotations

import re
from typing import Any

import pytest

from bench.report.html import _table
from bench.report.paper import paper_tables
from bench.report.grid import fmt_value, number_format
from bench.report.suite_tables import dataset_tables, suite_tables
from bench.report.text import csv_rows, latex_table, markdown_table

M = "\u2014"
NAR_CFG = {
    "naricp_p2pv1": ("p2p_icp", "P2", "False", "True"),
    "naricp_p2pv2": ("p2p_icp", "P12", "False", "True"),
    "nar_clrs": ("p2p_icp", "P12", "False", "False"),
    "naricp_p2l": ("p2l_icp", "P12", "False", "True"),
    "naricp_gicp": ("g_icp", "P12", "False", "True"),
    "naricp_p2pv1_plus": ("p2p_icp", "P2", "True", "True"),
    "naricp_p2pv2_plus": ("p2p_icp", "P12", "True", "True"),
    "naricp_p2l_plus": ("p2l_icp", "P12", "True", "True"),
    "naricp_gicp_plus": ("g_icp", "P12", "True", "True"),
}
FLOORS = ("identity", "constant_motion", "descriptor_match")
LEARNED = ("dcp", "difficp", "dgr", "geotransformer_lite", "predator_lite")


def row(method: str, dataset: str = "synthetic", status: str = "FINISHED", base: str = "",
        cfg: dict[str, str] | None = None, **metrics: float) -> dict[str, Any]:
    """One (method, dataset) cell as the loader gives it; metrics as keyword arguments with ``__``
    for ``/`` (``gt__rte_m=0.5``)."""
    name = base or method
    if name in NAR_CFG:
        alg, hints, plus, term = NAR_CFG[name]
        kind, teacher = "learned", alg
        cfg = {"algorithm": alg, "hints": hints, "plus": plus, "termination": term, "processor": "triplet_mpnn",
               "teacher_forcing": "0.1", **(cfg or {})}
    else:
        kind = "floor" if method in FLOORS else "learned" if method in LEARNED else "algorithm"
        teacher, cfg = "", cfg or {}
    return {"method": method, "method_base": base, "method_cfg": cfg, "dataset": dataset, "kind": kind,
            "teacher": teacher, "status": status, "simulated": dataset.startswith("street_sim"), "pairs": "64",
            "split": "test", "preset": "quick", "rr_protocol": "paper", "seed": "0", "run_id": f"{method}@{dataset}",
            "run_ids": [f"{method}@{dataset}"], "n_seeds": 1, "seeds": ["0"], "commit": "abc", "dirty": "false",
            **{k.replace("__", "/"): v for k, v in metrics.items()}}


def by_id(tables: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {t["id"]: t for t in tables}


def labels(t: dict[str, Any]) -> list[str]:
    return [parts[0][0] for parts in t["table"]["body"]]


def column(t: dict[str, Any], name: str) -> list[tuple[str, Any]]:
    """The (text, mark) cells of the column named ``name`` (group and header: ``"synthetic RTE"``)."""
    names = list(csv_rows(t["table"])[0])
    j = names.index(name)
    return [parts[j] for parts in t["table"]["body"]]


DS = ("synthetic", "street_sim@11.3")
#: RTE^GT per method (the same on both datasets, plus 1 on street_sim); RRE^GT = 2 x RTE
RTE = {"identity": 5.0, "constant_motion": 2.0, "descriptor_match": 3.0, "p2p_icp": 0.859, "naricp_p2pv1": 0.904,
       "naricp_p2pv2": 0.822, "p2l_icp": 0.986, "naricp_p2l": 0.346, "g_icp": 0.901, "naricp_gicp": 1.037}
RTE_T = {"naricp_p2pv1": 0.607, "naricp_p2pv2": 0.637, "naricp_p2l": 0.952, "naricp_gicp": 0.890}


def algorithms() -> list[dict[str, Any]]:
    rows = []
    for i, ds in enumerate(DS):
        for m, v in RTE.items():
            extra = {}
            if m in RTE_T:
                k = list(RTE_T).index(m)  # NAR-P2Pv1 has the lowest MSE^T
                extra = {"teacher__rte_m": RTE_T[m] + i, "teacher__rre_deg": 2 * RTE_T[m],
                         "teacher__mse_x": 0.01792 + k, "teacher__mse_y": 0.02386 + k, "teacher__mse_z": 0.02267 + k,
                         "teacher__f1": 0.30, "teacher__balanced_acc": 0.63, "teacher__precision": 0.29,
                         "teacher__recall": 0.31}
            rows.append(row(m, ds, gt__rte_m=v + i, gt__rre_deg=2 * v, **extra))
    return rows


def test_y_good_layout_groups_and_best_within_each_group():
    t = by_id(paper_tables({"algorithms": algorithms()}))["tab:y_good"]
    assert labels(t) == ["identity", "constant_motion", "descriptor_match", "P2P-ICP", "NAR-P2Pv1", "NAR-P2Pv2",
                         "P2L-ICP", "NAR-P2L", "G-ICP", "NAR-GICP"]
    assert t["table"]["sections"] == [3, 6, 8]
    assert t["table"]["groups"] == [("", 1), ("synthetic", 2), ("street_sim @ 11.3 m", 2)]
    assert t["table"]["header"] == ["Method", "RTE", "RRE", "RTE", "RRE"]
    rte = column(t, "synthetic RTE")
    assert rte[0] == ("5.000", False)  # a floor: never marked
    assert [mark for _, mark in rte[3:]] == [False, False, "best", False, "best", "best", False]
    assert "second" not in {mark for parts in t["table"]["body"] for _, mark in parts}
    assert "street_sim" in t["caption"] and "KITTI" in t["caption"]


def test_y_good_marks_no_best_where_a_floor_wins_and_marks_what_does_not_beat_the_identity():
    rows = algorithms()
    for r in rows:
        if r["dataset"] == "synthetic" and r["method"] == "constant_motion":
            r["gt/rte_m"] = 0.3  # beats every method but NAR-P2L (0.346): no group's best is marked
        if r["dataset"] == "street_sim@11.3" and r["method"] == "identity":
            r["gt/rte_m"] = 1.9  # the identity beats NAR-GICP (2.037) and G-ICP is no better (1.901 vs 1.900)
        if r["dataset"] == "street_sim@11.3" and r["method"] == "g_icp":
            r["gt/rte_m"] = 1.9
    t = by_id(paper_tables({"algorithms": rows}))["tab:y_good"]
    assert [mark for _, mark in column(t, "synthetic RTE")] == [False] * 10
    street = column(t, "street_sim @ 11.3 m RTE")
    marks = dict(zip(labels(t), [m for _, m in street]))
    assert marks["NAR-GICP"] == "worse" and marks["G-ICP"] == "worse"  # equal as shown: not better
    assert marks["identity"] is False and marks["constant_motion"] is False  # floors are never marked
    assert marks["NAR-P2L"] == "best"  # its group's best, below every floor
    md = "\n".join(markdown_table(t["table"]))
    assert "| NAR-GICP | 1.037 | 2.07 | 2.037\u2020 | 2.07 |" in md


def test_numbers_shown_equal_the_input_rows():
    rows = algorithms()
    t = by_id(paper_tables({"algorithms": rows}))["tab:y_good"]
    cells = {(r["method"], r["dataset"]): r for r in rows}
    names = {"identity": "identity", "constant_motion": "constant_motion", "descriptor_match": "descriptor_match",
             "P2P-ICP": "p2p_icp", "NAR-P2Pv1": "naricp_p2pv1", "NAR-P2Pv2": "naricp_p2pv2", "P2L-ICP": "p2l_icp",
             "NAR-P2L": "naricp_p2l", "G-ICP": "g_icp", "NAR-GICP": "naricp_gicp"}
    fmts = {(ds, k): number_format([r[k] for r in rows if r["dataset"] == ds]) for ds in DS
            for k in ("gt/rte_m", "gt/rre_deg")}  # one format per column, from its range
    for parts in t["table"]["body"]:
        m = names[parts[0][0]]
        shown = [s for s, _ in parts[1:]]
        want = [fmts[(ds, k)](cells[(m, ds)][k]) for ds in DS for k in ("gt/rte_m", "gt/rre_deg")]
        assert shown == want
    assert {id(r) for r in t["rows"]} == {id(r) for r in rows}


def test_mean_and_std_of_several_seeds():
    rows = [row("p2p_icp", gt__rte_m=0.5, gt__rre_deg=1.0), row("naricp_p2pv2", gt__rte_m=0.25, gt__rre_deg=1.5)]
    rows[1]["gt/rte_m#std"] = 0.125
    t = by_id(paper_tables({"algorithms": rows}))["tab:y_good"]
    assert t["table"]["body"][1][1] == ("0.250 ± 0.125", "best")


def test_y_icp_best_second_and_ties():
    rows = algorithms()
    for r in rows:  # NAR-P2L ties NAR-P2Pv1 for the best RTE^T on synthetic
        if r["method"] == "naricp_p2l" and r["dataset"] == "synthetic":
            r["teacher/rte_m"] = RTE_T["naricp_p2pv1"]
    t = by_id(paper_tables({"algorithms": rows}))["tab:y_icp_rte_rre"]
    assert labels(t) == ["NAR-P2Pv1", "NAR-P2Pv2", "NAR-P2L", "NAR-GICP"]
    assert [m for _, m in column(t, "synthetic RTE")] == ["best", "second", "best", False]
    assert [m for _, m in column(t, "synthetic RRE")] == ["best", "second", False, False]
    assert [s for s, _ in column(t, "street_sim @ 11.3 m RTE")] == [fmt_value(v + 1) for v in RTE_T.values()]


def test_mse_pred_is_times_100_and_scores_in_the_papers_order():
    tabs = by_id(paper_tables({"algorithms": algorithms()}))
    t = tabs["tab:mse_pred"]
    assert t["table"]["header"][1:4] == ["MSE_x (\u00d710^-2)", "MSE_y (\u00d710^-2)", "MSE_z (\u00d710^-2)"]
    # one format per column: 1.792 beside 301.8 is 1.8
    assert t["table"]["body"][0][1:4] == [("1.8", "best"), ("2.4", "best"), ("2.3", "best")]
    assert t["table"]["body"][1][1:4] == [("101.8", False), ("102.4", False), ("102.3", False)]
    c = tabs["tab:class_pred"]
    assert c["table"]["header"][1:5] == ["F1", "A", "P", "R"]
    assert [s for s, _ in c["table"]["body"][0][1:5]] == ["0.300", "0.630", "0.290", "0.310"]


def termination_rows() -> list[dict[str, Any]]:
    mse = {"naricp_p2pv2": (0.02, 0.01, 0.03), "nar_clrs": (0.04, 0.05, 0.06), "naricp_p2pv1": (0.1, 0.1, 0.1)}
    rows = [row("identity", gt__rte_m=0.1)]
    for m, (x, y, z) in mse.items():
        rows.append(row(m, teacher__mse_x=x, teacher__mse_y=y, teacher__mse_z=z,
                        time__s_per_pair={"nar_clrs": 0.172, "naricp_p2pv2": 0.069}.get(m, 0.06),
                        steps__mean={"nar_clrs": 37.0, "naricp_p2pv2": 15.0}.get(m, 7.0)))
    return rows


def test_terminations_pair_nar_clrs_with_naricp_p2pv2():
    t = by_id(paper_tables({"termination": termination_rows()}))["tab:terminations"]
    assert labels(t) == ["NAR-P2Pv2"]  # NAR-P2Pv1 has no last twin here: not shown
    assert t["table"]["header"] == ["Method", "last", "stop"]
    assert t["table"]["body"][0][1:] == [(fmt_value(0.05), False), (fmt_value(0.02), "best")]
    assert "nar_clrs" in t["caption"]


def test_time_groups_teacher_last_stop_and_borrows_the_teacher_from_algorithms():
    term = termination_rows()
    algs = [row("p2p_icp", time__s_per_pair=0.051, steps__mean=10.0)]
    t = by_id(paper_tables({"termination": term, "algorithms": algs}))["tab:time"]
    assert labels(t) == ["P2P-ICP", "NAR-P2Pv1 (stop)", "P2P-ICP", "NAR-P2Pv2 (last: nar_clrs)", "NAR-P2Pv2 (stop)"]
    assert t["table"]["sections"] == [2]
    body = t["table"]["body"]
    assert body[0][1:] == [("0.051", "best"), ("10.00", False)]
    assert body[3][1:] == [("0.172", False), ("37.00", False)]
    assert body[4][1:] == [("0.069", False), ("15.00", False)]
    assert body[1][1:] == [("0.060", False), ("7.00", "best")]
    assert "algorithms suite" in t["caption"]
    # without the algorithms rows the teacher is not invented
    t2 = by_id(paper_tables({"termination": term}))["tab:time"]
    assert labels(t2) == ["NAR-P2Pv1 (stop)", "NAR-P2Pv2 (last: nar_clrs)", "NAR-P2Pv2 (stop)"]


def gt_step_rows() -> list[dict[str, Any]]:
    rows = [row("identity", gt__mse_x=0.0)]
    for m, v in (("p2p_icp", 0.06568), ("naricp_p2pv1_plus", 0.01101), ("naricp_p2pv2_plus", 0.01117),
                 ("p2l_icp", 0.04655), ("naricp_p2l_plus", 0.01355)):
        rows.append(row(m, gt__rte_m=v, gt__rre_deg=v, gt__mse_x=v, gt__mse_y=v, gt__mse_z=v, gt__f1=1 - v,
                        gt__balanced_acc=1 - v, gt__precision=1 - v, gt__recall=1 - v))
    return rows


def test_mse_optimisation_repeats_the_teacher_row_above_each_plus_model():
    tabs = by_id(paper_tables({"ground_truth_step": gt_step_rows()}))
    t = tabs["tab:mse_optimisation"]
    assert labels(t) == ["P2P-ICP", "NAR-P2Pv1+", "P2P-ICP", "NAR-P2Pv2+", "P2L-ICP", "NAR-P2L+"]
    body = t["table"]["body"]
    assert body[0] == body[2] and t["table"]["sections"] == [2, 4]
    assert body[0][1] == ("6.568", False) and body[1][1] == ("1.101", "best")
    c = tabs["tab:classification"]
    assert labels(c) == labels(t) and c["table"]["header"][1:] == ["F1", "A", "P", "R"]
    assert c["table"]["body"][1][1][1] == "best"
    y = tabs["tab:y_gt_rte_rre"]
    assert labels(y) == ["identity", "P2P-ICP", "NAR-P2Pv1+", "NAR-P2Pv2+", "P2L-ICP", "NAR-P2L+"]
    assert set(tabs) == {"tab:y_gt_rte_rre", "tab:mse_optimisation", "tab:classification"}


def test_missing_cells_show_the_marker_never_a_number():
    rows = algorithms()
    for r in rows:
        if r["method"] == "naricp_p2pv2" and r["dataset"] == "street_sim@11.3":
            r["status"] = "FAILED"  # its metrics must not be shown
    rows = [r for r in rows if not (r["method"] == "naricp_gicp" and r["dataset"] == "synthetic")]  # no run
    for r in rows:
        if r["method"] == "naricp_p2l":
            del r["gt/rre_deg"]  # not logged
    t = by_id(paper_tables({"algorithms": rows}, missing=M))["tab:y_good"]
    body = {parts[0][0]: [s for s, _ in parts[1:]] for parts in t["table"]["body"]}
    assert body["NAR-P2Pv2"][2:] == [M, M]
    assert body["NAR-GICP"][:2] == [M, M]
    assert body["NAR-P2L"][1] == "n/a" and body["NAR-P2L"][3] == "n/a"
    assert all(r["status"] == "FINISHED" for r in t["rows"])
    # the FAILED and the absent cells are not candidates for best either
    assert column(t, "street_sim @ 11.3 m RTE")[5][1] is False


def test_absent_experiments_give_no_tables():
    assert paper_tables({}) == []
    ids = [t["id"] for t in paper_tables({"algorithms": algorithms()})]
    assert ids == ["tab:y_good", "tab:y_icp_rte_rre", "tab:mse_pred", "tab:class_pred"]
    # only floors and teachers: their table II rows, and no NAR-only tables
    only_algs = [r for r in algorithms() if not r["method"].startswith("nar")]
    assert [t["id"] for t in paper_tables({"algorithms": only_algs})] == ["tab:y_good"]
    only_floors = [r for r in algorithms() if r["kind"] == "floor"]
    assert paper_tables({"algorithms": only_floors}) == []


def benchmark_rows(dataset: str = "street_sim@10") -> list[dict[str, Any]]:
    vals = {"identity": (9.35, 2.48, 0.0, 1e-6, 0.0), "p2p_icp": (0.02, 0.02, 99.9, 0.01, 0.0),
            "geotransformer_lite": (0.335, 0.512, 85.2, 0.13, 1e6), "predator_lite": (0.433, 0.371, 74.1, 0.34, 22.8e6),
            "difficp": (0.245, 0.375, 98.7, 0.10, 25e3), "dgr": (0.252, 0.371, 98.7, 0.09, 235e6),
            "dcp": (0.147, 0.376, 99.4, 0.03, 5.56e6), "naricp_p2pv2_plus": (0.148, 0.334, 98.2, 0.02, 773e3),
            "naricp_gicp_plus": (0.137, 0.333, 98.2, 0.08, 773e3)}
    return [row(m, dataset, gt__rte_m=a, gt__rre_deg=b, gt__rr=c, time__s_per_pair=s, model__params=p)
            for m, (a, b, c, s, p) in vals.items()] + [row("dcp", "synthetic", gt__rte_m=1.0)]


def test_benchmarks_layout_marks_and_the_cpu_key():
    tabs = by_id(paper_tables({"benchmarks_cpu": benchmark_rows()}))
    t = tabs["tab:benchmarks"]
    assert t["experiment"] == "benchmarks_cpu"
    assert labels(t) == ["identity", "P2P-ICP", "GeoTransformer (lite)", "Predator (lite)", "DiffICP", "DGR", "DCP",
                         "NAR-P2Pv2+", "NAR-GICP+"]
    assert t["table"]["sections"] == [1, 2, 7]
    assert [g for g, _ in t["table"]["groups"]] == ["", "street_sim @ 10 m", "synthetic"]  # KITTI stand-in first
    rte, rr = column(t, "street_sim @ 10 m RTE"), column(t, "street_sim @ 10 m RR")
    assert rte[0][1] is False and rte[1][1] is False  # references: never marked
    assert rte[8][1] == "best" and rte[6][1] == "second"
    assert rr[6] == ("99.40", "best") and [m for _, m in rr[4:6]] == ["second", "second"]
    assert column(t, "synthetic RTE")[0][0] == M
    r = tabs["tab:learned_runtime_params_transposed"]
    assert r["table"]["header"][1:] == ["GeoTransformer (lite)", "Predator (lite)", "DiffICP", "DGR", "DCP",
                                        "NAR-P2Pv2+", "NAR-GICP+"]
    assert r["table"]["groups"] == [("", 1), ("Learned baselines", 5), ("NAR-*ICP", 2)]
    time, params = r["table"]["body"]
    assert time[5] == ("0.030", "second") and time[6] == ("0.020", "best")
    assert params[3] == ("25,000", "best") and params[6] == ("773,000", "second") and params[7][1] == "second"
    assert "street_sim@10" in r["caption"]
    # benchmarks first where both are present
    both = by_id(paper_tables({"benchmarks": benchmark_rows("kitti_objects@10"), "benchmarks_cpu": benchmark_rows()}))
    assert both["tab:benchmarks"]["experiment"] == "benchmarks"
    assert both["tab:benchmarks"]["table"]["groups"][1][0] == "kitti_objects @ 10 m"


def ablation_rows(key: str, values: list[str]) -> list[dict[str, Any]]:
    rows = [row("p2p_icp")]
    for i, v in enumerate(values):
        mse = 0.01 * (i + 1)
        rows.append(row(f"naricp_p2pv2_plus_{v}", base="naricp_p2pv2_plus", cfg={key: v}, gt__mse_x=mse,
                        gt__mse_y=2 * mse, gt__mse_z=3 * mse, gt__f1=0.5 + 0.1 * (i % 3), gt__balanced_acc=0.9))
        rows.append(row(f"naricp_p2pv2_{v}", base="naricp_p2pv2", cfg={key: v}, teacher__mse_x=mse,
                        teacher__mse_y=mse, teacher__mse_z=mse, teacher__f1=0.3, teacher__balanced_acc=0.6 - 0.01 * i))
    return rows


def test_ablation_model_rows_are_processors_in_the_papers_order():
    rows = ablation_rows("processor", ["mpnn", "triplet_mpnn", "gatv2", "gat", "pgn"])
    t = by_id(paper_tables({"ablation_processors": rows}))["tab:ablation_model"]
    assert labels(t) == ["PGN", "GAT-Full", "Triplet-MPNN", "GATv2-Full", "MPNN"]
    assert t["table"]["groups"] == [("", 1), ("NAR-P2Pv2+", 3), ("NAR-P2Pv2", 3)]
    assert t["table"]["header"] == ["Processor", "MSE^GT", "F1^GT", "A^GT", "MSE^T", "F1^T", "A^T"]
    mpnn = t["table"]["body"][4]  # mpnn came first: i = 0, MSE^GT = mean(0.01, 0.02, 0.03)
    assert mpnn[1] == (fmt_value(0.02), "best") and mpnn[4] == (fmt_value(0.01), "best")
    assert "second" not in {m for parts in t["table"]["body"] for _, m in parts}  # the paper bolds only
    assert {m for _, m in column(t, "NAR-P2Pv2 F1^T")} == {False}  # all tied: nothing is best
    assert {m for _, m in column(t, "NAR-P2Pv2+ A^GT")} == {False}


def test_ablation_hints_best_and_second_and_missing_twin():
    rows = ablation_rows("hints", ["P2", "P12", "P1I", "P1I2"])
    rows = [r for r in rows if r["method"] != "naricp_p2pv2_P1I"]
    t = by_id(paper_tables({"ablation_hints": rows}))["tab:ablation_hints"]
    assert labels(t) == ["P2", "P12", "P1I", "P1I2"]
    assert [m for _, m in column(t, "NAR-P2P+ MSE^GT")] == ["best", "second", False, False]
    assert [m for _, m in column(t, "NAR-P2P+ F1^GT")] == [False, "second", "best", False]
    assert [s for s, _ in t["table"]["body"][2][4:]] == [M, M, M]


def test_teacher_forcing_table():
    rows = [row(f"naricp_p2pv2_tf{v}", base="naricp_p2pv2", cfg={"teacher_forcing": v}, step__mse_median=med,
                step__mse_iqr=iqr, step__mse_outliers=out)
            for v, med, iqr, out in (("0.5", 0.03, 0.02, 4.0), ("0.0", 0.02, 0.01, 9.0), ("0.1", 0.01, 0.015, 1.0))]
    t = by_id(paper_tables({"ablation_teacher_forcing": rows}))["fig:ablation_teacher"]
    assert labels(t) == ["P_T = 0.0", "P_T = 0.1", "P_T = 0.5"]
    assert t["table"]["body"][1][1:] == [("0.010", "best"), ("0.015", "second"), ("1", "best")]


def test_paper_order_of_every_table():
    tabs = paper_tables({"algorithms": algorithms(), "ground_truth_step": gt_step_rows(),
                         "termination": termination_rows(), "benchmarks": benchmark_rows(),
                         "ablation_processors": ablation_rows("processor", ["mpnn", "pgn"]),
                         "ablation_hints": ablation_rows("hints", ["P2", "P12"]),
                         "ablation_teacher_forcing": ablation_rows("teacher_forcing", ["0.1", "0.5"])})
    assert [t["id"] for t in tabs] == [
        "tab:y_good", "tab:y_gt_rte_rre", "tab:y_icp_rte_rre", "tab:benchmarks", "tab:learned_runtime_params_transposed",
        "tab:time", "tab:mse_pred", "tab:class_pred", "tab:terminations", "tab:mse_optimisation", "tab:classification",
        "tab:ablation_model", "fig:ablation_teacher", "tab:ablation_hints"]
    for t in tabs:
        assert set(t) >= {"id", "title", "caption", "table", "rows", "stat"} and t["title"] and t["stat"]
        n = len(t["table"]["header"])
        assert sum(span for _, span in t["table"]["groups"]) == n
        assert all(len(parts) == n for parts in t["table"]["body"])
        latex_table(t["table"]), markdown_table(t["table"]), _table(t["table"])


def test_markdown_latex_html_csv_carry_the_marks():
    t = by_id(paper_tables({"benchmarks": benchmark_rows()}))["tab:benchmarks"]["table"]
    md = "\n".join(markdown_table(t))
    assert "**0.137**" in md and "<u>0.147</u>" in md and "| Method | street_sim @ 10 m RTE |" in md
    tex = latex_table(t)
    assert tex.startswith("\\begin{tabular}{l|ccc||ccc}") and tex.endswith("\\end{tabular}")
    assert "\\textbf{0.137}" in tex and "\\underline{0.147}" in tex
    assert "\\multicolumn{3}{c||}{street\\_sim @ 10 m} & \\multicolumn{3}{c}{synthetic}" in tex
    assert tex.count("\\hline") == 1 + len(t["sections"]) and "---" in tex and "\u2014" not in tex
    html = _table(t)
    assert '<td class="best">0.137</td>' in html and '<td class="second">0.147</td>' in html
    assert '<th class="group" colspan="3">street_sim @ 10 m</th>' in html
    assert html.count('<tr class="section">') == len(t["sections"])
    rows = csv_rows(t)
    assert rows[-1]["Method"] == "NAR-GICP+" and rows[-1]["street_sim @ 10 m RTE"] == "0.137"
    assert re.search(r"MSE\$\^\{GT\}\$", latex_table(by_id(paper_tables(
        {"ablation_hints": ablation_rows("hints", ["P2", "P12"])}))["tab:ablation_hints"]["table"]))


def test_the_suite_tables_are_built_and_marked_as_the_papers():
    """The suite page's wide tables go through the same grid: a flat header, the best marked, floors never."""
    rows = [row("dcp", gt__rte_m=0.3), row("p2p_icp", gt__rte_m=0.5), row("identity", gt__rte_m=1.0)]
    t = next(e for e in suite_tables(rows) if e["title"].startswith("Registration against"))
    t = t["table"]
    assert t["header"] == ["method", "synthetic RTE", "synthetic RRE"] and t["groups"] == []
    # by group, whatever order the rows came in: the floor, the teacher, the learned baseline
    assert [parts[0][0] for parts in t["body"]] == ["identity", "p2p_icp", "dcp"] and t["sections"] == [1, 2]
    assert t["body"][2][:2] == [("dcp", False), ("0.300", "best")] and t["body"][0][1] == ("1.000", False)
    assert markdown_table(t)[-1] == "| dcp | **0.300** | n/a |"
    assert '<td class="best">0.300</td>' in _table(t) and "colspan" not in _table(t)
    assert "\\textbf{0.300}" in latex_table(t)


@pytest.mark.parametrize("value,other,text", [
    (0.0, 1.0, "0.000"), (1234.0, 1.0, "1234"), (12.34, 1.0, "12.34"), (0.5, 1.0, "0.500"), (123.45, 1.0, "123.5"),
    (2.5e5, 1.0, "2.50e+05"), (1.33e-6, 7.498, "0.000"), (1.33e-6, 4e-3, "1.33e-06"), (0.0, 0.0, "0")])
def test_one_format_per_column_chosen_by_its_range(value, other, text):
    t = by_id(paper_tables({"algorithms": [row("p2p_icp", gt__rte_m=value, gt__rre_deg=value),
                                           row("naricp_p2pv2", gt__rte_m=other, gt__rre_deg=other)]}))["tab:y_good"]
    assert t["table"]["body"][0][1][0] == text
    other_text = t["table"]["body"][1][1][0]
    assert ("e" in other_text) == ("e" in text)  # the whole column in one notation


def test_a_x10_column_raises_its_power_rather_than_hold_four_digit_values():
    rows = [row("naricp_p2pv2", teacher__mse_x=74.9, teacher__mse_y=0.0179, teacher__mse_z=0.0227,
                teacher__rte_m=1.0, teacher__rre_deg=1.0),
            row("naricp_p2pv1", teacher__mse_x=12.0, teacher__mse_y=0.0239, teacher__mse_z=0.0229,
                teacher__rte_m=1.0, teacher__rre_deg=1.0)]
    t = by_id(paper_tables({"algorithms": rows}))["tab:mse_pred"]
    assert t["table"]["header"][1:4] == ["MSE_x (\u00d710^1)", "MSE_y (\u00d710^-2)", "MSE_z (\u00d710^-2)"]
    assert [parts[1][0] for parts in t["table"]["body"]] == ["1.200", "7.490"]  # not 7.49e+03 under x10^-2
    assert "divided by 10^k" in t["caption"]


PLUGIN = '''
from bench.methods.floors.identity import Identity


class MyNar(Identity):
    """A NAR model from outside bench (for the report: only its description matters)."""


class MyBaseline(Identity):
    """A learned baseline from outside bench."""


class MyFloor(Identity):
    """A floor from outside bench; it logs kind "learned", its description says floor."""
    kind = "learned"
'''
DESCRIBED = {"my_nar": "describe: {label: NAR-Mine, group: nar, order: 115}\nalgorithm: p2p_icp\nhints: P12\nplus: false\n",
             "my_baseline": "describe: {label: Mine (learned), group: learned, order: 405}\n",
             "my_floor": "describe: {group: floor, order: 35}\n"}


@pytest.fixture
def described_plugins(tmp_path, monkeypatch):
    """Three plugin methods (entry points), each with a ``describe:`` block in the YAML beside its module."""
    from bench import registry

    (tmp_path / "described_plugin.py").write_text(PLUGIN)
    for name, text in DESCRIBED.items():
        (tmp_path / f"{name}.yaml").write_text(text)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry, "_entry_points", lambda: {"my_nar": "described_plugin:MyNar",
                                                            "my_baseline": "described_plugin:MyBaseline",
                                                            "my_floor": "described_plugin:MyFloor"})


def test_a_described_plugin_appears_in_its_group_and_place_of_every_table(described_plugins):
    """No report code names the plugins: their YAML's describe block puts them in place."""
    mine = row("my_nar", gt__rte_m=0.5, gt__rre_deg=1.0, teacher__rte_m=0.1, teacher__rre_deg=0.2)
    mine.update(kind="learned", teacher="p2p_icp", method_cfg={})  # its settings: from its YAML
    tabs = by_id(paper_tables({"algorithms": algorithms() + [mine]}))
    assert labels(tabs["tab:y_good"]) == ["identity", "constant_motion", "descriptor_match", "P2P-ICP", "NAR-P2Pv1",
                                          "NAR-Mine", "NAR-P2Pv2", "P2L-ICP", "NAR-P2L", "G-ICP", "NAR-GICP"]
    assert tabs["tab:y_good"]["table"]["sections"] == [3, 7, 9]  # in P2P-ICP's group
    assert labels(tabs["tab:y_icp_rte_rre"]) == ["NAR-P2Pv1", "NAR-Mine", "NAR-P2Pv2", "NAR-P2L", "NAR-GICP"]
    assert column(tabs["tab:y_icp_rte_rre"], "synthetic RTE")[1] == ("0.100", "best")

    floor = row("my_floor", "street_sim@10", gt__rte_m=0.001, gt__rre_deg=0.001, gt__rr=100.0)
    floor["kind"] = "learned"  # as it logs it; its description wins
    base = row("my_baseline", "street_sim@10", gt__rte_m=0.2, gt__rre_deg=0.3, gt__rr=99.0, time__s_per_pair=0.05,
               model__params=1e4)
    base["kind"] = "learned"
    bench = by_id(paper_tables({"benchmarks": benchmark_rows() + [floor, base]}))
    t = bench["tab:benchmarks"]
    assert labels(t) == ["identity", "my_floor", "P2P-ICP", "GeoTransformer (lite)", "Mine (learned)",
                         "Predator (lite)", "DiffICP", "DGR", "DCP", "NAR-P2Pv2+", "NAR-GICP+"]
    assert t["table"]["sections"] == [2, 3, 9]
    assert column(t, "street_sim @ 10 m RTE")[1] == ("0.001", False)  # a floor: never marked, though lowest
    r = bench["tab:learned_runtime_params_transposed"]
    assert r["table"]["groups"] == [("", 1), ("Learned baselines", 6), ("NAR-*ICP", 2)]
    assert r["table"]["header"][2] == "Mine (learned)" and r["table"]["body"][1][2] == ("10,000", "best")
    md = "\n".join(markdown_table(t["table"]))
    assert "| my_floor | 0.001 |" in md and "| Mine (learned) | 0.200 |" in md
    assert "**" not in md.split("\n")[2 + 1] and "**" not in "".join(s for s, _ in column(t, "street_sim @ 10 m RTE"))

    suite = next(e for e in suite_tables([floor, base, row("p2p_icp", "street_sim@10", gt__rte_m=0.5)])
                 if e["title"].startswith("Registration against"))
    assert [parts[0][0] for parts in suite["table"]["body"]] == ["my_floor", "p2p_icp", "my_baseline"]
    assert suite["table"]["body"][0][1] == ("0.001", False)  # the suite page's floor rule is the same one
    assert suite["table"]["body"][2][1] == ("0.200", False)  # and the floor wins: nothing is best


def test_a_cell_that_did_not_finish_says_why_in_whole_words():
    """Issue 29 item 10: a killed cell showed "KILLED: " and nothing; its reason (the ``bench.error`` tag) is shown,
    cut at a word, never mid-word; a run from before reasons were logged says so."""
    reason = "killed by signal 15 (SIGTERM) while it ran; `bench run resume=<suite_run_id>` redoes it"
    long = "RuntimeError: " + "the processor ran out of memory " * 8
    rows = [row("identity", gt__rte_m=7.5), {**row("p2p_icp"), "status": "KILLED", "error": reason},
            {**row("g_icp"), "status": "FAILED", "error": long}, {**row("p2l_icp"), "status": "KILLED", "error": ""}]
    body = {parts[0][0]: parts[2][0] for parts in dataset_tables(rows)[0]["table"]["body"]}
    assert body["p2p_icp"] == f"KILLED: {reason}"
    assert body["g_icp"].endswith(" the \u2026") and len(body["g_icp"]) < 140  # cut at a word
    assert body["p2l_icp"] == "KILLED: no reason logged"


def contrastive_rows() -> dict[str, list[dict[str, Any]]]:
    """The two integration experiments' rows: the synthetic set and the simulator, and the real semantic pairs;
    a contrastive model's RTE^T is better than its coordinate twin's on synthetic only."""
    rows: dict[str, list[dict[str, Any]]] = {"contrastive": [], "contrastive_semantic": []}
    for table, datasets in (("contrastive", ("synthetic", "street_sim@10")),
                            ("contrastive_semantic", ("kitti_objects@1.6",))):
        for ds in datasets:
            for i, m in enumerate(("naricp_p2pv2", "naricp_gicp", "naricp_p2pv2_plus", "naricp_gicp_plus")):
                for twin in (m, f"{m}_contrastive"):
                    c = twin != m
                    v = 0.1 * (i + 1) + (0.05 if c else 0.0)
                    rows[table].append(row(twin, ds, cfg=dict(zip(("algorithm", "hints", "plus", "termination"),
                                                                  NAR_CFG[m])),
                                           teacher__rte_m=v - (0.1 if c and ds == "synthetic" else 0.0),
                                           teacher__rre_deg=2 * v, gt__rte_m=3 * v, gt__rre_deg=4 * v, gt__mse_x=v,
                                           gt__mse_y=2 * v, gt__mse_z=3 * v, gt__f1=1 - v, gt__balanced_acc=1 - v / 2))
                    rows[table][-1]["teacher"] = NAR_CFG[m][0]
    return rows


def test_contrastive_tables_pair_each_model_with_its_coordinate_twin():
    tabs = by_id(paper_tables(contrastive_rows()))
    t, p = tabs["tab:contrastive_rte_rre"], tabs["tab:contrastive_mse_f1"]
    assert labels(t) == ["NAR-P2Pv2", "NAR-P2Pv2 (contrastive)", "NAR-GICP", "NAR-GICP (contrastive)"]
    assert labels(p) == ["NAR-P2Pv2+", "NAR-P2Pv2+ (contrastive)", "NAR-GICP+", "NAR-GICP+ (contrastive)"]
    assert t["table"]["sections"] == [2] and p["table"]["sections"] == [2]
    # the real pairs (the other experiment) are a block of the same table
    assert [g for g, _ in t["table"]["groups"]] == ["", "synthetic", "kitti_objects @ 1.6 m", "street_sim @ 10 m"]
    assert t["table"]["header"][1:5] == ["RTE^T", "RRE^T", "RTE^GT", "RRE^GT"]
    assert p["table"]["header"][1:6] == ["RTE", "RRE", "MSE", "F1", "A"]
    # marks within each pair: the contrastive model wins RTE^T on synthetic only, the coordinate model elsewhere
    assert [m for _, m in column(t, "synthetic RTE^T")] == [False, "best", False, "best"]
    assert [m for _, m in column(t, "kitti_objects @ 1.6 m RTE^T")] == ["best", False, "best", False]
    assert [s for s, _ in column(t, "street_sim @ 10 m RTE^GT")] == [fmt_value(v) for v in (0.3, 0.45, 0.6, 0.75)]
    # MSE: the mean of the three axes (not x100, as the paper's table); F1 and A: higher is better
    assert column(p, "synthetic MSE")[0] == (fmt_value(0.6), "best")
    assert column(p, "synthetic F1")[0] == (fmt_value(0.7), "best") and column(p, "synthetic A")[1][1] is False
    assert t["experiment"] == "contrastive, contrastive_semantic"
    assert "SemanticKITTI" in t["caption"] and "trained elsewhere" in t["caption"]


def test_contrastive_tables_need_a_contrastive_model_and_come_last():
    coordinate_only = {k: [r for r in v if not r["method"].endswith("_contrastive")]
                       for k, v in contrastive_rows().items()}
    assert paper_tables(coordinate_only) == []
    only_real = {"contrastive_semantic": contrastive_rows()["contrastive_semantic"]}
    assert [g for g, _ in by_id(paper_tables(only_real))["tab:contrastive_rte_rre"]["table"]["groups"]] == [
        "", "kitti_objects @ 1.6 m"]
    tabs = paper_tables({"algorithms": algorithms(), **contrastive_rows()})
    assert [t["id"] for t in tabs][-2:] == ["tab:contrastive_rte_rre", "tab:contrastive_mse_f1"]
    for t in tabs[-2:]:
        latex_table(t["table"]), markdown_table(t["table"]), _table(t["table"])
