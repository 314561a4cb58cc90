"""``bench report --experiment calibration``: the teachers' regime against the paper's Table I teacher rows
(issue 12, ``reports/calibration.md``), from the logged runs of ``experiment=calibration`` only.

Each suite of it is one candidate (a dataset built with some settings) at one seed, each of its cells one teacher
setting on one column (a distance band, or the synthetic set). A cell's per-pair RTE^GT / RRE^GT are read back from
its ``pairs.csv`` and pooled over the seeds found (:mod:`bench.report.calibration_stats`). A *teacher set* is the
suite's methods of one name suffix: ``p2p_icp``, ``p2l_icp``, ``g_icp`` are the plain set, ``p2p_icp_cut2`` ... the
set ``cut2`` (the teacher is the cell's ``bench.method_base``); what a set changes is read off the logged configs.

Written under ``out``: ``calibration.md`` (per dataset every candidate and set with its distance to the paper's rows
and each cell's verdict; the paper regime's cells with their intervals; point-to-plane's failed pairs),
``calibration.csv`` (every cell) and ``report.json``.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from io import StringIO
from pathlib import Path
from typing import Any

import numpy as np

from ..api import BenchError
from ..cache import atomic_write_text
from ..config import experiment_tables
from ..tracking import SUITE_TAG, Tracker, identity, resolve_uri
from . import calibration_stats as S
from .index import manifest
from .runs import require_store

#: the tables experiment whose suites this page reports
NAME = "calibration"
#: every tables experiment reported on this page: the sweep, and the chosen regime on the four labelled sequences
NAMES = (NAME, "calibration_semantic")


@dataclass
class Candidate:
    """One dataset built with one setting (the suite's ``data_overrides.<dataset>``), over every seed run."""

    dataset: str
    setting: dict[str, str]
    #: ``errors[set][column][teacher]``: one ``{"rte", "rre", "failed"}`` per seed, in seed order
    errors: dict[str, dict[str, dict[str, list[dict[str, np.ndarray]]]]] = field(default_factory=dict)
    #: ``methods[set][teacher]``: the method name; ``configs[method]``: its logged ``method_cfg``
    methods: dict[str, dict[str, str]] = field(default_factory=dict)
    configs: dict[str, dict[str, str]] = field(default_factory=dict)
    seeds: set[int] = field(default_factory=set)
    suites: list = field(default_factory=list)
    label: str = ""

    @property
    def paper_regime(self) -> bool:
        """Built with the named paper protocol (``bench/conf/protocol/``)."""
        return "paper" in (self.setting.get("frame_protocol"), self.setting.get("protocol"))


def suites(tracker, names: list[str]) -> list:
    """The finished suites that ran the experiments ``names``: the newest of each config and seed."""
    latest: dict[tuple, Any] = {}
    for name in names:
        for r in tracker.client.search_runs([tracker.experiment_id], order_by=["attributes.start_time DESC"],
                                            filter_string=f"tags.`{SUITE_TAG}` = 'suite' and params.name = '{name}' "
                                                          "and attributes.status = 'FINISHED'", max_results=10000):
            latest.setdefault((identity(r.data.params), r.data.params.get("seed")), r)
    return sorted(latest.values(), key=lambda r: int(r.data.params.get("seed", 0)))


def _cells(tracker, suite_id: str) -> list:
    """A suite's finished cell runs in the order they ran, the newest of each cell (a resumed suite may hold several)."""
    runs = tracker.client.search_runs([tracker.experiment_id], order_by=["attributes.start_time DESC"],
                                      filter_string=f"tags.`mlflow.parentRunId` = '{suite_id}'", max_results=10000)
    out: dict[str, Any] = {}
    for r in runs:
        if r.info.status == "FINISHED" and r.data.tags.get("bench.superseded") != "true":
            out.setdefault(r.data.tags.get("bench.cell", r.info.run_id), r)
    return sorted(out.values(), key=lambda r: r.info.start_time)


def load(tracker, names: list[str]) -> list[Candidate]:
    """Every candidate of the suites of ``names``, each cell's pairs read back."""
    found: dict[tuple, Candidate] = {}
    for suite in suites(tracker, names):
        params, seed = suite.data.params, int(suite.data.params.get("seed", 0))
        for cell in _cells(tracker, suite.info.run_id):
            tags = cell.data.tags
            method, teacher, variant = tags["bench.method"], tags.get("bench.method_base", ""), tags["bench.dataset"]
            if teacher not in S.TEACHERS:
                continue
            dataset = variant.partition("@")[0].split("-")[0]
            prefix = f"data_overrides.{dataset}."
            setting = {k[len(prefix):]: v for k, v in params.items() if k.startswith(prefix)}
            key = (dataset, tuple(sorted(setting.items())), params.get("kitti_root"), params.get("preset.name"))
            c = found.setdefault(key, Candidate(dataset, setting))
            if suite not in c.suites:
                c.suites.append(suite)
            c.seeds.add(seed)
            suffix = method[len(teacher) + 1:] if method.startswith(teacher + "_") else ""
            c.methods.setdefault(suffix, {})[teacher] = method
            c.configs[method] = {k[len("method_cfg."):]: v for k, v in cell.data.params.items()
                                 if k.startswith("method_cfg.")}
            t = tracker.load_table(cell.info.run_id, "pairs.csv")
            column = variant.partition("@")[2] or "synthetic"
            c.errors.setdefault(suffix, {}).setdefault(column, {}).setdefault(teacher, []).append(
                {"rte": t["gt/rte_m"].to_numpy(float), "rre": t["gt/rre_deg"].to_numpy(float),
                 "failed": ~t["ok"].to_numpy(bool), "seed": seed})
    out = list(found.values())
    for c in out:  # seeds in order: the pairs of one seed line up with another's (centroids) or follow them (synthetic)
        for per in c.errors.values():
            for teachers in per.values():
                for name in teachers:
                    teachers[name].sort(key=lambda e: e["seed"])
    _label(out)
    return out


def _label(cands: list[Candidate]) -> None:
    """A candidate's label: its settings that not every candidate of its dataset shares."""
    for c in cands:
        peers = [d.setting for d in cands if d.dataset == c.dataset]
        own = {k: v for k, v in c.setting.items() if not all(p.get(k) == v for p in peers)}
        c.label = ", ".join(f"{k}={v}" for k, v in own.items()) or "as configured"


def set_settings(cands: list[Candidate], dataset: str) -> dict[str, str]:
    """What each teacher set runs: the method settings that differ between the cells of one teacher."""
    configs: dict[str, dict[str, dict[str, str]]] = {}  # teacher -> method -> config
    sets: dict[str, dict[str, str]] = {}
    for c in cands:
        if c.dataset != dataset:
            continue
        for suffix, per in c.methods.items():
            sets.setdefault(suffix, {}).update(per)
            for t, m in per.items():
                configs.setdefault(t, {})[m] = c.configs[m]
    out = {}
    for suffix, per in sets.items():
        parts: dict[str, list[str]] = {}
        for t, m in per.items():
            others = configs[t].values()
            for k, v in configs[t][m].items():
                if any(o.get(k) != v for o in others):
                    parts.setdefault(f"{k}={v}", []).append(t)
        out[suffix] = "; ".join(kv + ("" if len(ts) == len(per) else f" ({', '.join(ts)})") for kv, ts in parts.items())
    return out


# ----------------------------------------------------------------------------- the page

def _set_name(suffix: str) -> str:
    return suffix or "plain"


def candidates_table(cands: list[Candidate]) -> list[str]:
    """One row per candidate and teacher set: its distance to the paper's rows and each cell's verdict."""
    entries = []
    for c in cands:
        for suffix, per in c.errors.items():
            cells = S.spread(per)
            failed = sum(int(np.sum(e["failed"])) for teachers in per.values() for es in teachers.values() for e in es)
            pairs = sum(len(e["rte"]) for teachers in per.values() for es in teachers.values() for e in es)
            entries.append(S.entry([c.label, _set_name(suffix), f"{failed} / {pairs}"], cells))
    return S.format_entries(entries, ["candidate", "teachers", "failed / pairs"]).splitlines()


def failures_table(c: Candidate, teacher: str = "p2l_icp") -> list[str]:
    """``teacher``'s cells of every set, over the seeds' pairs pooled: failed pairs, means and medians."""
    lines = ["| column | method | failed / pairs | RTE mean (median) m | RRE mean (median) deg |", "|---|---|---|---|---|"]
    for suffix, per in c.errors.items():
        for col, teachers in per.items():
            if teacher in teachers:
                f = S.pooled(teachers[teacher])
                lines.append(f"| {col} | {c.methods[suffix][teacher]} | {f['failed']} / {f['pairs']} | {f['rte']:.3f} "
                             f"({f['rte_median']:.3f}) | {f['rre']:.3f} ({f['rre_median']:.3f}) |")
    return lines


def markdown(cands: list[Candidate], uri: str, name: str = NAME) -> str:
    runs = [s for c in cands for s in c.suites]
    commits = sorted({r.data.tags.get("bench.git_commit", "")[:12] for r in runs} - {""})
    lines = [f"# The teachers against the paper's Table I rows (experiment={name})", "",
             f"- {len(set(r.info.run_id for r in runs))} suites in `{uri}`; commits {', '.join(commits) or '?'}; "
             f"presets {', '.join(sorted({r.data.params.get('preset.name', '?') for r in runs}))}.",
             "- Each cell: our mean RTE^GT (m) or RRE^GT (deg) over every test pair of every seed (failed pairs count "
             f"with their errors), how far off the paper's it is, and a verdict: within {S.TOL:.0%} of it, noise (not, "
             "but the 95 % bootstrap interval over pairs reaches that band: this sample cannot tell) or off.",
             "- Distance: the mean and the worst |ours - paper| / paper over a row's cells. The paper's rows: "
             + "; ".join(f"{t} " + ", ".join(f"{c} {v[0]:g} / {v[1]:g}" for c, v in cols.items())
                         for t, cols in S.PAPER.items()) + ".", ""]
    for dataset in dict.fromkeys(c.dataset for c in cands):
        mine = [c for c in cands if c.dataset == dataset]
        seeds = sorted(set().union(*(c.seeds for c in mine)))
        lines += [f"## {dataset}: every candidate (seeds {', '.join(map(str, seeds))})", "",
                  "| teachers | settings |", "|---|---|"]
        lines += [f"| {_set_name(s)} | {v or 'as configured'} |" for s, v in set_settings(cands, dataset).items()]
        lines += [""] + candidates_table(mine) + [""]
        for c in (c for c in mine if c.paper_regime):
            suffix = "paper" if "paper" in c.errors else ""
            lines += [f"### {dataset}, the paper regime ({c.label}; teachers {_set_name(suffix)}), cell by cell", ""]
            lines += S.format_spread(S.spread(c.errors[suffix])).splitlines() + [""]
            lines += [f"### {dataset}, the paper regime ({c.label}): point-to-plane's failed pairs", ""]
            lines += failures_table(c) + [""]
    return "\n".join(lines)


def csv(cands: list[Candidate]) -> str:
    import pandas as pd

    rows = [{"dataset": c.dataset, "candidate": c.label, "teachers": _set_name(suffix),
             "seed_list": " ".join(map(str, sorted(c.seeds))), **cell}
            for c in cands for suffix, per in c.errors.items() for cell in S.spread(per)]
    buf = StringIO()
    pd.DataFrame(rows).to_csv(buf, index=False)
    return buf.getvalue()


def render(uri: str | None = None, out_dir: str | os.PathLike = "reports", experiment: str = "bench",
           name: str = NAME) -> list[Path]:
    """Render the calibration page of the suites of ``experiment=<name>``'s tables into ``out_dir``."""
    uri = resolve_uri(uri)
    require_store(uri)
    tracker = Tracker(uri, experiment, fallback=False)
    cands = load(tracker, experiment_tables(name))
    if not cands:
        raise BenchError(f"bench report --experiment {name}: no finished suite of {', '.join(experiment_tables(name))} "
                         f"in the store {uri} (run `bench calibrate` or `bench run experiment={name}` first)")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise BenchError(f"bench report --out {out}: that is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    paths = [atomic_write_text(out / "calibration.md", markdown(cands, uri, name)),
             atomic_write_text(out / "calibration.csv", csv(cands))]
    runs = list({s.info.run_id: s for c in cands for s in c.suites}.values())
    paths.append(manifest(out, "The teachers against the paper's Table I rows", runs, paths,
                          f"bench report --experiment {name}"))
    return paths
