"""`bench report`'s page (index.html), its protocol lines, seeds, experiment selection and the
robustness figures, rendered from small real suites (identity and p2p_icp on a small synthetic
set: seconds each)."""
from __future__ import annotations

import base64
import io
import re
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench.api import BenchError
from bench.config import compose
from bench.report import render
from bench.runner import run
from bench.tracking import Tracker, default_uri

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _browser import Page, find_browser  # noqa: E402
from conftest import run_cli  # noqa: E402

ROT = ["datasets=[synthetic]", "+data_overrides.synthetic.sizes={train: 4, val: 2, test: 24}",
       "+data_overrides.synthetic.num_points=24", "+data_overrides.synthetic.rotation_max_deg=180.0", "progress=false"]


def _suite(wd: Path, *extra: str) -> str:
    return run(compose([f"workdir={wd}", "methods=[identity,p2p_icp]", "name=rob_t", *ROT, *extra]))["suite_run_id"]


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """Four suites of one experiment (name rob_t): seeds 0 and 1 at noise 0, seed 0 at noise 1 m,
    and seed 0 at noise 0 once more (the latest of that config and seed)."""
    wd = tmp_path_factory.mktemp("report_store")
    ids = {
        "s0": _suite(wd, "+data_overrides.synthetic.noise_std_m=0.0"),
        "s1": _suite(wd, "+data_overrides.synthetic.noise_std_m=0.0", "seed=1"),
        "noisy": _suite(wd, "+data_overrides.synthetic.noise_std_m=1.0"),
        "s0_again": _suite(wd, "+data_overrides.synthetic.noise_std_m=0.0"),
    }
    return wd, default_uri(wd), ids


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.order: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        if tag in ("table", "img") or (tag == "dl" and dict(attrs).get("class") == "protocol"):
            self.order.append(tag)


def _parse(path: Path) -> _Tags:
    p = _Tags()
    p.feed(path.read_text())
    return p


def _cell_runs(uri: str, suite_id: str) -> dict[str, str]:
    tr = Tracker(uri, "bench", fallback=False)
    return {k.split("|")[0]: cells[0].run_id for k, cells in tr.cells(suite_id).items()}


def test_page_is_self_contained_with_every_table_and_figure(store, tmp_path):
    wd, uri, ids = store
    out = tmp_path / "rep"
    paths = render(uri, ids["s0_again"], out)
    page = out / "index.html"
    assert paths[-1] == page
    text = page.read_text()
    tags = _parse(page)
    md = (out / "suite.md").read_text()
    n_tables = len(re.findall(r"^\|---\|", md, flags=re.M))
    assert n_tables >= 5 and [t for t, _ in tags.tags].count("table") == n_tables
    # the images: every PNG the render wrote, embedded byte for byte, and nothing else
    pngs = sorted(p for p in paths if p.suffix == ".png")
    # every table and every figure is followed by its protocol, before the next one
    assert "".join({"table": "T", "img": "I"}.get(t, "P") for t in tags.order) == "TP" * n_tables + "IP" * len(pngs)
    assert {p.name for p in pngs} >= {"rte_rre_boxes.png", "recall_curves.png", "rr_vs_rotation.png"}
    assert "rte_rre.png" not in {p.name for p in pngs}  # no mean bars on a log axis: the per-pair distributions
    srcs = [a["src"] for t, a in tags.tags if t == "img"]
    assert len(srcs) == len(pngs)
    embedded = [base64.b64decode(s.split(",", 1)[1], validate=True) for s in srcs]
    assert all(s.startswith("data:image/png;base64,") for s in srcs)
    assert sorted(embedded) == sorted(p.read_bytes() for p in pngs)
    from PIL import Image

    for data in embedded:
        assert Image.open(io.BytesIO(data)).size[0] > 100
    # no network: no external URL in any attribute, no script, no stylesheet link, no CSS url()
    for t, attrs in tags.tags:
        assert t not in ("script", "link", "iframe")
        for k, v in attrs.items():
            if k in ("src", "href"):
                assert v.startswith(("data:image/png;base64,", "#")), (t, k, v[:60])
    assert "url(" not in text and "@import" not in text


def test_protocol_names_the_runs_and_the_settings(store, tmp_path):
    wd, uri, ids = store
    render(uri, ids["s0_again"], tmp_path / "rep")
    text = (tmp_path / "rep" / "index.html").read_text()
    tr = Tracker(uri, "bench", fallback=False)
    commit = tr.client.get_run(ids["s0_again"]).data.tags["bench.git_commit"][:12]
    protocols = re.findall(r'<dl class="protocol">(.*?)</dl>', text)
    assert protocols
    runs = _cell_runs(uri, ids["s0_again"])
    for p in protocols:
        assert "synthetic (simulated, 24 test pairs)" in p and "quick" in p and commit in p
        assert "paper (RTE &lt; 2 m and RRE &lt; 0.6 deg)" in p and "seed 0" in p
        assert runs["p2p_icp"] in p  # every table and figure here shows p2p_icp (in the collapsed run list)
        assert ids["s0_again"] in p and "<details><summary>" in p
    assert "medians over all test pairs" in text and "means over all test pairs" in text


def test_a_cell_with_no_run_is_a_dash_not_a_number(store, tmp_path):
    wd, uri, ids = store
    street = run(compose([f"workdir={wd}", "methods=[identity]", "datasets=[street_sim]", "progress=false",
                          "+data_overrides.street_sim.sizes={train: 2, val: 2, test: 2}",
                          "+data_overrides.street_sim.protocol=geotransformer"]))["suite_run_id"]
    render(uri, f"{ids['s0_again']},{street}", tmp_path / "rep")
    text = (tmp_path / "rep" / "index.html").read_text()
    row = re.search(r"<tr[^>]*><td>p2p_icp</td>(.*?)</tr>", text).group(1)  # first paper table: RTE/RRE/RR ... per dataset
    cells = re.findall(r"<td[^>]*>(.*?)</td>", row)
    header = re.search(r"<thead><tr>(.*?)</tr></thead>", text).group(1)
    heads = re.findall(r"<th>(.*?)</th>", header)[1:]
    street_cells = [c for h, c in zip(heads, cells) if h.startswith("street_sim")]
    synth_cells = [c for h, c in zip(heads, cells) if h.startswith("synthetic")]
    assert street_cells and all(c == "\u2014" for c in street_cells)
    assert all(re.match(r"^[-0-9.e+]+\u2020?$", c) for c in synth_cells[:2])


def test_seeds_are_averaged_with_their_std(store, tmp_path):
    wd, uri, ids = store
    render(uri, f"{ids['s0']},{ids['s1']}", tmp_path / "rep")
    csv = pd.read_csv(tmp_path / "rep" / "suite.csv")
    row = csv[csv.method == "p2p_icp"].iloc[0]
    tr = Tracker(uri, "bench", fallback=False)
    vals = [tr.client.get_run(_cell_runs(uri, s)["p2p_icp"]).data.metrics["gt/rte_m"] for s in (ids["s0"], ids["s1"])]
    assert row["gt/rte_m"] == pytest.approx(np.mean(vals)) and row["gt/rte_m#std"] == pytest.approx(np.std(vals, ddof=1))
    assert row["n_seeds"] == 2 and len(csv) == 2
    text = (tmp_path / "rep" / "index.html").read_text()
    assert "mean ± sample std over seeds 0, 1" in text and " ± " in (tmp_path / "rep" / "suite.md").read_text()
    # the same settings and seed twice, named by id, is ambiguous: refused
    with pytest.raises(BenchError, match="same settings and seed 0"):
        render(uri, f"{ids['s0']},{ids['s0_again']}", tmp_path / "rep2")


@pytest.mark.slow  # make test-slow (CI); the default run stays under 5 minutes
def test_experiment_picks_the_latest_suite_of_each_config_and_seed(store, tmp_path):
    wd, uri, ids = store
    out = tmp_path / "rep"
    r = run_cli("report", "--workdir", str(wd), "--experiment", "rob_t", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    text = (out / "index.html").read_text()
    for key in ("s0_again", "s1", "noisy"):
        assert ids[key] in text
    assert ids["s0"] not in text  # superseded by the later suite of the same config and seed
    csv = pd.read_csv(out / "suite.csv")
    # the noise sweep is two dataset settings, labelled by what differs
    assert set(csv.dataset) == {"synthetic[noise_std_m=0.0]", "synthetic[noise_std_m=1.0]"}
    assert (out / "rr_vs_noise_synthetic.png").exists() and "RR against the point noise" in text
    bad = run_cli("report", "--workdir", str(wd), "--experiment", "nope", cwd=tmp_path)
    assert bad.returncode == 2 and "--experiment nope" in bad.stderr and "no suite of that experiment" in bad.stderr
    both = run_cli("report", "--workdir", str(wd), "--experiment", "rob_t", "--runs", ids["s0"], cwd=tmp_path)
    assert both.returncode == 2 and "--experiment" in both.stderr and "--suite/--runs" in both.stderr


def test_rotation_bins_add_up_to_the_logged_recall(store, tmp_path):
    """RR per rotation bin, weighted by the pairs in each bin, is the cell's logged gt/rr_paper;
    the bins come from the identity floor's per-pair RRE (the pairs' initial angles)."""
    from bench.report import load_suites, robustness

    wd, uri, ids = store
    tracker, runs, rows = load_suites(uri, ids["s0_again"])
    pairs = robustness.PairCache(tracker)
    curves = robustness.rotation_curves(pairs, rows, "synthetic")
    assert set(curves) == {"identity", "p2p_icp"}
    ang = robustness.angles(pairs, rows, "synthetic")[ids["s0_again"]]
    a = np.array(list(ang.values()))
    assert a.max() > 90 and a.min() >= 0
    edges = robustness.ROTATION_BINS
    counts = [((a >= lo) & ((a <= hi) if i == len(edges) - 2 else (a < hi))).sum()
              for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:]))]
    p2p = next(r for r in rows if r["method"] == "p2p_icp")
    pooled = sum(c * rr for c, (rr, _) in zip(counts, curves["p2p_icp"]) if c)
    assert pooled / sum(counts) == pytest.approx(p2p["gt/rr_paper"])
    assert curves["p2p_icp"][0][0] > curves["p2p_icp"][-1][0]  # ICP registers small rotations, not large ones
    # a set of small rotations only is no rotation sweep: no figure
    small = run(compose([f"workdir={wd}", "methods=[identity]", *ROT[:3], "progress=false"]))["suite_run_id"]
    paths = render(uri, small, tmp_path / "small")
    assert not any(p.name.startswith("rr_vs_") for p in paths)


def test_step_boxes_clip_and_count_outliers():
    from bench.report.figures import step_boxes

    rng = np.random.default_rng(0)
    body = rng.uniform(0.0, 1.0, 200)
    stats, top = step_boxes([("a", np.concatenate([body, [50.0, 80.0]])), ("b", body)])
    assert 1.0 < top < 2.0  # the axis ends above the whiskers, not at the outliers
    assert sorted(stats[0]["fliers"]) == [50.0, 80.0] and (stats[0]["fliers"] > top).sum() == 2
    assert len(stats[1]["fliers"]) == 0


def test_bad_out_is_refused(store, tmp_path):
    wd, uri, ids = store
    f = tmp_path / "file"
    f.write_text("x")
    r = run_cli("report", "--workdir", str(wd), "--runs", ids["s1"], "--out", str(f), cwd=tmp_path)
    assert r.returncode == 2 and "--out" in r.stderr and "not a folder" in r.stderr


BROWSER = find_browser()


@pytest.mark.skipif(BROWSER is None, reason="no Chromium here (apt-get install -y chromium): the page is not opened "
                                            "in a browser")
def test_page_renders_in_headless_chromium(store, tmp_path):
    wd, uri, ids = store
    render(uri, ids["s0_again"], tmp_path / "rep")
    page = tmp_path / "rep" / "index.html"
    n_tables = page.read_text().count("<table>")
    n_imgs = page.read_text().count("<img ")
    b = Page(BROWSER)
    try:
        b.open(page)
        assert b.evaluate("document.title") == f"bench report: Suite {ids['s0_again']}"
        assert b.evaluate("document.querySelectorAll('table').length") == n_tables
        imgs = b.evaluate("Array.from(document.images).map(i => [i.complete, i.naturalWidth, i.naturalHeight])")
        assert len(imgs) == n_imgs and all(c and w > 100 and h > 100 for c, w, h in imgs)
        assert b.evaluate("document.querySelectorAll('dl.protocol').length") == n_tables + n_imgs
        assert b.console_errors() == []
        shot = b.screenshot(tmp_path / "screenshot.png")  # the page as a browser draws it, for a person to look at
        assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20_000
        # the check can fail: a page that fetches from outside logs an error
        bad = tmp_path / "bad.html"
        bad.write_text('<!DOCTYPE html><title>x</title><img src="http://bench.invalid/x.png">')
        b.open(bad)
        import time

        time.sleep(1.0)
        b.evaluate("1")
        assert b.console_errors()
    finally:
        b.close()
