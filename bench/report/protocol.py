"""The protocol line under every table and figure: what the numbers are, read off the runs
behind them (their params and tags), never typed by hand."""
from __future__ import annotations

from typing import Any, Iterable, Sequence

from .. import metrics as M


def statistic(keys: Iterable[str]) -> str:
    """What a table's values are over, from its metric keys."""
    keys = list(keys)
    if any(k.endswith("_registered") for k in keys):
        return "means over registered pairs only"
    if keys and all(k.endswith("_median") for k in keys):
        return "medians over all test pairs"
    if keys and all(k.startswith("step/") for k in keys):
        return "statistics of every model step of every test pair"
    return "means over all test pairs (RR: percentage of all test pairs)"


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


def facts(rows: Sequence[dict[str, Any]], stat: str) -> list[tuple[str, str]]:
    """``[(field, value), ...]`` of the protocol of the cells ``rows``."""
    if not rows:
        return [("runs", "none")]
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
    run_ids = [rid for r in rows for rid in r.get("run_ids", [r.get("run_id")]) if rid]
    elsewhere = [f"{r['method']} on {r['train_dataset']}" for r in rows
                 if r.get("train_dataset") and r["train_dataset"] != r.get("dataset_name", r["dataset"])]
    trained = [("trained elsewhere", "; ".join(dict.fromkeys(elsewhere)))] if elsewhere else []
    return [*trained,
        ("dataset", datasets),
        ("preset", _join(r.get("preset") for r in rows)),
        ("RR", thresholds(r.get("rr_protocol", "") for r in rows)),
        ("values", stat),
        ("seeds", seed_text),
        ("commit", _join(commits)),
        ("MLflow runs", ", ".join(dict.fromkeys(run_ids))),
    ]


def line(rows: Sequence[dict[str, Any]], stat: str) -> str:
    """The protocol as one Markdown line."""
    return "Protocol: " + "; ".join(f"{k}: {v}" for k, v in facts(rows, stat)) + "."
