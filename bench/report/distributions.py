"""The suite's per-pair figures, from each cell's logged ``pairs.csv`` (every seed's pairs pooled):

* box plots of RTE^GT and RRE^GT per method, one row of panels per dataset. A pair that counts as failed
  (:func:`bench.metrics.within_bound`: not returned, or its RTE beyond the bound) is left out of the box and
  counted under the method's name, as the tables count it; the axis ends past the whiskers and the
  outliers beyond it are drawn at its edge with their count (:func:`bench.report.figures.draw_boxes`), so a
  diverged method cannot stretch it.
* the registration-recall curves: RR against the RTE threshold (the RRE threshold held at the protocol's)
  and against the RRE threshold (the RTE threshold held), one line per method, as registration papers draw
  them; at the protocol's thresholds (the dashed lines) a curve passes through the logged RR.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .. import metrics as M
from .figures import draw_boxes, save_png, wrapped
from .robustness import PairCache

Row = dict[str, Any]
BOX_CAPTION = ("RTE^GT (m, left) and RRE^GT (deg, right) of every test pair, per method (box: IQR, line: median, "
               "whiskers: 1.5 IQR; every seed's pairs pooled), one row per dataset. The failed pairs (not returned, "
               "or RTE beyond the failure bound) are left out of the boxes and counted under the method's name; "
               "outliers beyond the axis are drawn at its edge as triangles with their count.")
RECALL_CAPTION = ("Registration recall (% of all test pairs) against the RTE threshold, the RRE threshold held at the "
                  "protocol's (left), and against the RRE threshold, the RTE threshold held (right), one line per "
                  "method and one row per dataset; the dashed line is the protocol's threshold, where each curve "
                  "passes through the table's RR.")


def pooled(pairs: PairCache, row: Row) -> dict[str, np.ndarray] | None:
    """``{"rte", "rre", "ok"}`` of every pair of every seed of a cell (None: no seed logged its pairs)."""
    parts = [t for t in (pairs(rid) for rid in row.get("run_ids", [row["run_id"]])) if t is not None
             and {"gt/rte_m", "gt/rre_deg", "ok"} <= set(t.columns)]
    if not parts:
        return None
    ok = [t["ok"].astype(str).str.lower().isin(["true", "1", "1.0"]).to_numpy() for t in parts]
    return {"rte": np.concatenate([t["gt/rte_m"].to_numpy(float) for t in parts]),
            "rre": np.concatenate([t["gt/rre_deg"].to_numpy(float) for t in parts]), "ok": np.concatenate(ok)}


def _cells(pairs: PairCache, rows: Sequence[Row]) -> tuple[dict[str, list[tuple[Row, dict[str, np.ndarray]]]], list[Row]]:
    """dataset -> [(row, its pooled pairs)] in the rows' order, and the rows drawn."""
    out: dict[str, list[tuple[Row, dict[str, np.ndarray]]]] = {}
    drawn = []
    for r in rows:
        if r["status"] != "FINISHED":
            continue
        p = pooled(pairs, r)
        if p is not None and len(p["rte"]):
            out.setdefault(r["dataset"], []).append((r, p))
            drawn.append(r)
    return out, drawn


def _bound(row: Row) -> float:
    try:
        return float(row.get("fail_rte_m") or M.FAIL_RTE_M)
    except ValueError:
        return M.FAIL_RTE_M


def plot_pair_boxes(pairs: PairCache, rows: Sequence[Row], path: Path) -> tuple[Path | None, list[Row]]:
    """The box plots (see the module's docstring) of ``rows`` (in their order) into ``path``; (None, []) where no
    cell logged its pairs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_ds, drawn = _cells(pairs, rows)
    if not by_ds:
        return None, []
    n = max(len(cells) for cells in by_ds.values())
    width = max(5.0, 1.2 + 0.55 * n)
    fig, axes = plt.subplots(len(by_ds), 2, figsize=(2 * width, 3.6 * len(by_ds)), squeeze=False)
    for i, (ds, cells) in enumerate(by_ds.items()):
        for j, (key, unit) in enumerate((("rte", "RTE$^{GT}$ (m)"), ("rre", "RRE$^{GT}$ (deg)"))):
            series, names = [], []
            for r, p in cells:
                keep = M.within_bound(p["rte"], p["ok"], _bound(r)) & np.isfinite(p[key])
                failed = int((~keep).sum())
                names.append(r["method"] + (f"\n{failed} failed" if failed else ""))
                series.append((r["method"], p[key][keep] if keep.any() else np.array([np.nan])))
            ax = axes[i, j]
            drawable = [(k, (lab, v)) for k, ((lab, v), name) in enumerate(zip(series, names)) if np.isfinite(v).any()]
            if drawable:
                draw_boxes(ax, [s for _, s in drawable])
                ax.set_xticklabels([names[k] for k, _ in drawable], rotation=45, ha="right", fontsize=7)
            lost = [r["method"] for k, (r, _) in enumerate(cells) if k not in {d for d, _ in drawable}]
            if lost:
                ax.text(0.01, 0.98, wrapped("every pair failed: " + ", ".join(lost), width - 0.5, 7), fontsize=7,
                        color="crimson", transform=ax.transAxes, va="top")
            ax.set_ylabel(unit)
            ax.set_title(wrapped(f"{ds}: {unit} per pair", width - 0.5), fontsize=9)
    fig.tight_layout()
    return save_png(fig, path), drawn


def plot_recall_curves(pairs: PairCache, rows: Sequence[Row], path: Path) -> tuple[Path | None, list[Row]]:
    """The registration-recall curves (see the module's docstring) of ``rows`` into ``path``, under each row's
    RR protocol; (None, []) where no cell logged its pairs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_ds, drawn = _cells(pairs, rows)
    if not by_ds:
        return None, []
    methods = list(dict.fromkeys(r["method"] for cells in by_ds.values() for r, _ in cells))
    cmap = plt.get_cmap("tab10" if len(methods) <= 10 else "tab20")
    fig, axes = plt.subplots(len(by_ds), 2, figsize=(11.0, 3.6 * len(by_ds)), squeeze=False)
    for i, (ds, cells) in enumerate(by_ds.items()):
        name = cells[0][0].get("rr_protocol") or "paper"
        rte_thr, rre_thr = M.RR_PROTOCOLS.get(name, M.RR_PROTOCOLS["paper"])
        grids = (np.logspace(-3, np.log10(_bound(cells[0][0])), 120), np.logspace(-3, np.log10(180.0), 120))
        for j, (xs, unit, at) in enumerate(((grids[0], "RTE threshold (m)", rte_thr),
                                            (grids[1], "RRE threshold (deg)", rre_thr))):
            ax = axes[i, j]
            for r, p in cells:
                curve = (M.recall_curve(p["rte"], p["rre"], p["ok"], xs, rre_thr) if j == 0
                         else M.recall_curve(p["rte"], p["rre"], p["ok"], rte_thr, xs))
                ax.plot(xs, curve, color=cmap(methods.index(r["method"]) % cmap.N), label=r["method"], lw=1.4)
            ax.axvline(at, color="0.3", ls="--", lw=1)
            ax.set_xscale("log")
            ax.set_ylim(-2, 102)
            ax.set_xlabel(unit)
            ax.set_ylabel("RR (%)")
            held = f"RRE < {rre_thr:g} deg" if j == 0 else f"RTE < {rte_thr:g} m"
            ax.set_title(f"{ds}: {held} ({name} protocol)", fontsize=9)
            ax.grid(alpha=0.3)
    axes[0, 1].legend(fontsize=7, loc="lower right", ncol=1 if len(methods) <= 6 else 2)
    fig.tight_layout()
    return save_png(fig, path), drawn
