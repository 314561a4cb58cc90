"""The protocol line under every table and figure: what the numbers are, read off the runs
behind them (their params and tags), never typed by hand."""
from __future__ import annotations

from typing import Any, Iterable, Sequence

from .. import metrics as M


#: what a table of per-pair means shows (:mod:`bench.report.grid`'s failed-pairs rule)
PAIR_MEANS = "means over the test pairs within the failure bound, the failed pairs counted beside the value"
#: the same, for a table with RR columns
PAIR_MEANS_RR = PAIR_MEANS + " (RR: percentage of all test pairs)"


def statistic(keys: Iterable[str]) -> str:
    """What a table's values are over, from its metric keys."""
    keys = list(keys)
    if any(k.endswith("_registered") for k in keys):
        return "means over registered pairs only"
    if keys and all(k.endswith("_median") for k in keys):
        return "medians over all test pairs"
    if keys and all(k.startswith("step/") for k in keys):
        return "statistics of every model step of every test pair"
    if keys and not any(k.startswith(("gt/", "teacher/")) for k in keys):
        return "means over all test pairs"
    return PAIR_MEANS_RR if any(k.endswith("/rr") or "/rr_" in k for k in keys) else PAIR_MEANS


def _values(rows: Sequence[dict[str, Any]], stat: str) -> list[tuple[str, str]]:
    """The ``values`` field, and the failure bound where the values are bounded means: read off the rows (a cell
    that logged no bound shows its mean over all pairs, and is named)."""
    if not stat.startswith(PAIR_MEANS):
        return [("values", stat)]
    bound = [r for r in rows if r.get("gt/failed_bounded") is not None or r.get("teacher/failed_bounded") is not None]
    if not bound:
        return [("values", "means over all test pairs" + stat[len(PAIR_MEANS):])]
    limits = _join(r.get("fail_rte_m") for r in bound)
    out = [("values", stat), ("failure bound", f"a pair whose RTE is beyond {limits} m, or that the method did not "
                                               "return, counts as failed; the means over all pairs are suite.csv's")]
    has = {id(r) for r in bound}
    raw = sorted({f"{r['method']} on {r['dataset']}" for r in rows if id(r) not in has})
    if raw:
        out.append(("means over all pairs", "; ".join(raw) + " (no per-pair table logged)"))
    return out


def thresholds(protocols: Iterable[str]) -> str:
    out = []
    for p in sorted(set(protocols)):
        if p in M.RR_PROTOCOLS:
            rte, rre = M.RR_PROTOCOLS[p]
            out.append(f"{p} (RTE < {rte:g} m and RRE < {rre:g} deg)")
        else:
            out.append(p or "unknown")
    return ", ".join(out) or "not logged"


def _join(values: Iterable[Any]) -> str:
    vals = [str(v) for v in dict.fromkeys(values) if v not in (None, "")]
    return ", ".join(vals) if vals else "not logged"


def _pooled(row: dict[str, Any]) -> str:
    """``, pooled over 02, 04, 06; 00: no pairs`` for a real variant that pools several sequences (params
    ``data_cfg.meta.pooled_over`` / ``sequences_without_pairs``, JSON lists), else nothing."""
    import json

    def names(v: Any) -> list[str]:
        try:
            return [str(x) for x in (json.loads(v) if isinstance(v, str) else v or [])]
        except ValueError:
            return []

    over, without = names(row.get("pooled_over")), names(row.get("without_pairs"))
    if len(over) + len(without) < 2:
        return ""
    return f", pooled over {', '.join(over)}" + (f"; {', '.join(without)}: no pairs" if without else "")


def suites(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The suite ids behind the cells ``rows``."""
    return list(dict.fromkeys(sid for r in rows for sid in (r.get("suites") or [r.get("suite")]) if sid))


def run_ids(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Every MLflow run behind the cells ``rows`` (each seed's), once each."""
    return list(dict.fromkeys(rid for r in rows for rid in r.get("run_ids", [r.get("run_id")]) if rid))


def overrides(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Every override and variant that changed one of the cells ``rows`` (:func:`bench.report.select.cell_overrides`)."""
    return list(dict.fromkeys(o for r in rows for o in r.get("overrides") or []))


def facts(rows: Sequence[dict[str, Any]], stat: str) -> list[tuple[str, str]]:
    """``[(field, value), ...]`` of the protocol of the cells ``rows`` (the run ids apart: :func:`run_ids`)."""
    if not rows:
        return [("cells", "none")]
    by_ds: dict[str, dict[str, Any]] = {}
    for r in rows:
        by_ds.setdefault(r["dataset"], r)
    datasets = "; ".join(f"{ds} ({'simulated' if r.get('simulated') else 'not simulated'}, "
                         f"{r.get('pairs', '?')} {r.get('split') or 'test'} pairs{_pooled(r)})" for ds, r in by_ds.items())
    seeds = sorted({str(s) for r in rows for s in r.get("seeds", [r.get("seed", "")]) if str(s) != ""})
    several = any(int(r.get("n_seeds", 1)) > 1 for r in rows)
    seed_text = (f"mean ± sample std over seeds {', '.join(seeds)}" if several
                 else f"one run per cell, seed {', '.join(seeds) or 'not logged'}")
    commits = [f"{r.get('commit', '')[:12]}{' (dirty)' if r.get('dirty') == 'true' else ''}" for r in rows
               if r.get("commit")]
    elsewhere = [f"{r['method']} on {r['train_dataset']}" for r in rows
                 if r.get("train_dataset") and r["train_dataset"] != r.get("dataset_name", r["dataset"])]
    trained = [("trained elsewhere", "; ".join(dict.fromkeys(elsewhere)))] if elsewhere else []
    changed = overrides(rows)
    return [*trained,
        ("dataset", datasets),
        ("preset", _join(r.get("preset") for r in rows)),
        *([("overrides", " ".join(changed))] if changed else []),
        ("RR", thresholds(r.get("rr_protocol", "") for r in rows)),
        *_values(rows, stat),
        ("seeds", seed_text),
        ("suite", _join(suites(rows))),
        ("commit", _join(commits)),
    ]


def runs_text(rows: Sequence[dict[str, Any]], csv_name: str) -> str:
    """How many MLflow runs are behind ``rows`` and where the list is."""
    n = len(run_ids(rows))
    return f"{n} MLflow run{'' if n == 1 else 's'} (each listed in {csv_name})"


def line(rows: Sequence[dict[str, Any]], stat: str, note: str = "", csv_name: str = "runs.csv") -> str:
    """The protocol as one Markdown line; the run ids behind it go to footnote ``note`` (``[^note]``)."""
    runs = runs_text(rows, csv_name) + (f"[^{note}]" if note and run_ids(rows) else "")
    return "Protocol: " + "; ".join(f"{k}: {v}" for k, v in [*facts(rows, stat), ("runs", runs)]) + "."
