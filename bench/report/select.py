"""Which suites a report shows, and how their cells become table rows.

* ``--experiment NAME``: the finished suites whose config ran ``experiment=NAME`` (their
  ``name`` param), the latest of each distinct config and seed.
* The same dataset from suites with *different* data settings (a sweep over
  ``+data_overrides``) is one column per setting, labelled by what differs:
  ``synthetic[noise_std_m=0.5]``.
* The same dataset and settings from suites with different seeds is one row per method:
  the mean over the seeds, with the standard deviation (``<metric>#std``) and the count.
"""
from __future__ import annotations

import math
from typing import Any

from ..api import BenchError
from ..tracking import SUITE_TAG, identity


def suites_of_experiment(tracker, name: str) -> list:
    """The latest finished suite of each config (less seed) and seed that ran ``experiment=name``."""
    if not name or any(c in name for c in "'\"`"):
        raise BenchError(f"bench report --experiment {name!r}: expected an experiment name "
                         "(a file stem of bench/conf/experiment/)")
    found = tracker.client.search_runs([tracker.experiment_id],
                                       filter_string=f"tags.`{SUITE_TAG}` = 'suite' and params.name = '{name}'",
                                       order_by=["attributes.start_time DESC"], max_results=10000)
    if not found:
        raise BenchError(f"bench report --experiment {name}: no suite of that experiment in the store {tracker.uri} "
                         f"(run `bench run experiment={name}` first)")
    finished = [r for r in found if r.info.status == "FINISHED"]
    if not finished:
        raise BenchError(f"bench report --experiment {name}: none of its {len(found)} suite(s) finished "
                         f"({', '.join(r.info.run_id + ' ' + r.info.status for r in found[:5])}); "
                         "finish one with `bench run resume=<suite_run_id>`")
    latest: dict[tuple, Any] = {}
    for r in finished:  # newest first: the first of each identity wins
        latest.setdefault((identity(r.data.params), r.data.tags.get("bench.seed", r.data.params.get("seed"))), r)
    return sorted(latest.values(), key=lambda r: r.info.start_time)


def data_signature(params: dict[str, str], dataset: str) -> dict[str, str]:
    """What, in a suite's params, sets how dataset ``dataset`` (a variant ``name@band``) was built."""
    base = dataset.partition("@")[0]
    out = {k[len(f"data_overrides.{base}."):]: v for k, v in params.items()
           if k.startswith(f"data_overrides.{base}.")}
    for k in ("preset.name", "train_data", "kitti_root"):
        if params.get(k) not in (None, "", "null"):
            out[k] = params[k]
    return out


#: the suite params that change a cell away from its method's and dataset's config files, as Hydra spells them
OVERRIDE_GROUPS = ("method_variants", "method_overrides", "data_overrides")


def cell_overrides(params: dict[str, str], method: str, dataset: str) -> list[str]:
    """Every override and variant of a suite's params (:func:`bench.tracking.flatten`ed) that changed the cell of
    ``method`` on ``dataset`` (a variant ``name@band``), as the command line spells it:
    ``+method_overrides.difficp.steps=300``, ``+method_variants.naricp_p2pv2_mpnn.processor=mpnn``,
    ``+data_overrides.synthetic.num_points=24``."""
    owners = {"method_variants": method, "method_overrides": method, "data_overrides": dataset.partition("@")[0]}
    out = []
    for group in OVERRIDE_GROUPS:
        head = f"{group}.{owners[group]}."
        out += [f"+{k}={v}" for k, v in sorted(params.items()) if k.startswith(head)]
    return out


def label_datasets(runs: list, rows: list[dict[str, Any]]) -> None:
    """Set each row's ``dataset`` to a label that tells apart one dataset built with different
    settings in different suites (``synthetic[noise_std_m=0.5]``); ``dataset_name`` keeps the
    name and ``data_setting`` what the label names ({key: value})."""
    params = {r.info.run_id: dict(r.data.params) for r in runs}
    sigs: dict[str, dict[str, tuple]] = {}
    for row in rows:
        sig = data_signature(params.get(row.get("suite", ""), {}), row["dataset"])
        row["dataset_name"] = row["dataset"]
        row["_sig"] = tuple(sorted(sig.items()))
        sigs.setdefault(row["dataset"], {})[row["_sig"]] = sig
    for row in rows:
        variants = list(sigs[row["dataset_name"]].values())
        row["data_setting"] = {}
        if len(variants) > 1:
            keys = sorted({k for s in variants for k in s if len({s.get(k, "default") for s in variants}) > 1})
            mine = dict(row["_sig"])
            row["data_setting"] = {k: mine.get(k, "default") for k in keys}
            row["dataset"] = f"{row['dataset_name']}[" + ", ".join(f"{k}={v}" for k, v in row["data_setting"].items()) + "]"
        del row["_sig"]


def merge_seeds(rows: list[dict[str, Any]], explicit: bool) -> list[dict[str, Any]]:
    """One row per (method, dataset label): a single run as it is; several seeds as their mean,
    with ``<metric>#std`` (sample standard deviation), ``n_seeds``, ``seeds`` and ``run_ids``.
    The same cell twice with the same seed is an error when the suites were named
    (``explicit``); from ``--experiment`` only the latest suite of each seed is here already."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["method"], r["dataset"]), []).append(r)
    out = []
    for (m, ds), group in groups.items():
        seeds = [str(g.get("seed", "")) for g in group]
        if len(set(seeds)) < len(seeds):
            dup = sorted({s for s in seeds if seeds.count(s) > 1})
            suites = ", ".join(dict.fromkeys(g.get("suite", "?") for g in group))
            if explicit:
                raise BenchError(f"bench report --suite: dataset {ds} is in suites {suites} with the same settings and "
                                 f"seed {', '.join(dup)} (method {m}); name one of them (several seeds are averaged)")
        out.append(group[0] if len(group) == 1 else _mean(group))
    for r in out:
        r.setdefault("n_seeds", 1)
        r.setdefault("seeds", [r.get("seed", "")])
        r.setdefault("run_ids", [r["run_id"]])
    return out


def _mean(group: list[dict[str, Any]]) -> dict[str, Any]:
    done = [g for g in group if g["status"] == "FINISHED"]
    first = (done or group)[0]
    row = {k: v for k, v in first.items() if not _is_metric(k, v)}
    row.update(n_seeds=len(done), seeds=[g.get("seed", "") for g in done], run_ids=[g["run_id"] for g in group],
               suites=[g.get("suite", "") for g in group])
    if not done:
        return row
    row["status"] = "FINISHED"
    keys = {k for g in done for k, v in g.items() if _is_metric(k, v)}
    for k in sorted(keys):
        vals = [float(g[k]) for g in done if _is_metric(k, g.get(k)) and math.isfinite(float(g[k]))]
        if not vals:
            continue
        mean = sum(vals) / len(vals)
        row[k] = mean
        if len(vals) > 1:
            row[f"{k}#std"] = math.sqrt(sum((v - mean) ** 2 for v in vals) / (len(vals) - 1))
    return row


def _is_metric(key: str, value: Any) -> bool:
    return "/" in key and isinstance(value, (int, float)) and not isinstance(value, bool)

