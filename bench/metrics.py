"""Metrics of the paper (Section "Metrics"), batched, pure.

Per pair (:func:`per_pair`): RTE (m), RRE (deg), MSE per axis of the moved source
against a reference, correspondence precision / recall / F1 / balanced accuracy.
Per suite cell (:func:`summarize`): means over all pairs, over the pairs within the failure bound
(:data:`FAIL_RTE_M`, what the tables show) and over registered pairs, registration recall under the
configured thresholds, and per-step MSE^t statistics.

The same functions serve both references of the paper: ``gt/`` (ground truth from
the dataset, superscript GT) and ``teacher/`` (the output of the algorithm a model
was trained on, superscript T). Metric names are stable API: tables depend on them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
import torch

from . import geometry as G

Tensor = torch.Tensor

#: RR thresholds: the paper's benchmark table and GeoTransformer's KITTI protocol.
RR_PROTOCOLS: dict[str, tuple[float, float]] = {
    "paper": (2.0, 0.6),
    "geotransformer": (2.0, 5.0),
}


#: a pair whose RTE (m) is beyond this bound has diverged and counts as failed, as does a pair the method did not
#: return: the tables show the mean over the other pairs (``*_bounded``) with the count beside it
#: (``failed_bounded``); the means over all pairs (``rte_m``, ...) stay as they are
FAIL_RTE_M = 100.0


@dataclass(frozen=True)
class RRThresholds:
    rte_m: float = 2.0
    rre_deg: float = 0.6
    name: str = "paper"


def rte_m(T_est: Tensor, T_ref: Tensor) -> Tensor:
    """Relative translation error ``||t - t_hat||`` in metres: ``(B, 4, 4)`` x2 -> ``(B,)``."""
    return (T_est[..., :3, 3] - T_ref[..., :3, 3]).norm(dim=-1)


def rre_deg(T_est: Tensor, T_ref: Tensor) -> Tensor:
    """Relative rotation error ``arccos((tr(R_hat^T R) - 1) / 2)`` in degrees, ``(B,)``.
    Computed in float64 so that tiny errors are not swallowed by the arccos."""
    Re = T_est[..., :3, :3].double()
    Rr = T_ref[..., :3, :3].double()
    return G.rotation_angle_deg(Re.transpose(-1, -2) @ Rr)


def mse_per_axis(x: Tensor, ref: Tensor, mask: Tensor | None = None) -> Tensor:
    """Mean squared error per axis over real points: ``(B, N, 3)`` x2, ``(B, N)`` -> ``(B, 3)``."""
    d = (x - ref).square()
    if mask is None:
        return d.mean(-2)
    m = mask.to(d.dtype)[..., None]
    return (d * m).sum(-2) / m.sum(-2).clamp_min(1.0)


def correspondence_scores(
    adj: Tensor, adj_ref: Tensor, src_mask: Tensor | None = None, tgt_mask: Tensor | None = None
) -> dict[str, Tensor]:
    """Precision, recall, F1 and balanced accuracy of predicted correspondences
    ``adj (B, N, M)`` (bool, or probabilities thresholded at 0.5) against
    ``adj_ref (B, N, M)``, over the real (source, target) entries only. ``(B,)`` each.
    Undefined ratios (no positives) count as 0, as scikit-learn's ``zero_division=0``."""
    pred = adj if adj.dtype == torch.bool else adj > 0.5
    ref = adj_ref.bool()
    B, N, M = pred.shape
    valid = torch.ones(B, N, M, dtype=torch.bool, device=pred.device)
    if src_mask is not None:
        valid &= src_mask[:, :, None]
    if tgt_mask is not None:
        valid &= tgt_mask[:, None, :]
    f = lambda t: (t & valid).flatten(1).sum(-1).double()  # noqa: E731
    tp, fp, fn, tn = f(pred & ref), f(pred & ~ref), f(~pred & ref), f(~pred & ~ref)
    div = lambda a, b: torch.where(b > 0, a / b.clamp_min(1e-300), torch.zeros_like(a))  # noqa: E731
    precision = div(tp, tp + fp)
    recall = div(tp, tp + fn)
    f1 = div(2 * precision * recall, precision + recall)
    tnr = div(tn, tn + fp)
    return {"precision": precision, "recall": recall, "f1": f1, "balanced_acc": (recall + tnr) / 2}


def argmax_accuracy(adj: Tensor, adj_ref: Tensor, src_mask: Tensor, tgt_mask: Tensor,
                    direction: str = "tgt_to_src") -> Tensor:
    """``(B,)`` the fraction of real queries (targets for ``tgt_to_src``, else sources) whose most likely
    counterpart under ``adj (B, N, M)`` is the reference's, over the queries the reference matches (issue 25's
    "correct final correspondences"; NaN for a pair where it matches none)."""
    a = adj.to(torch.float64) if adj.dtype == torch.bool else adj.double()
    r = adj_ref.to(torch.float64)
    if direction != "tgt_to_src":  # queries on dim 2 -> dim 1
        a, r, src_mask, tgt_mask = a.transpose(1, 2), r.transpose(1, 2), tgt_mask, src_mask
    cand = src_mask[:, :, None]
    pred = a.masked_fill(~cand, -1.0).argmax(1)
    ref = r.masked_fill(~cand, -1.0).argmax(1)
    has = tgt_mask & (r.masked_fill(~cand, 0.0).amax(1) > 0)
    hits = ((pred == ref) & has).sum(-1).double()
    n = has.sum(-1).double()
    return torch.where(n > 0, hits / n.clamp_min(1), torch.full_like(n, float("nan")))


def per_pair(
    src: Tensor,
    tgt: Tensor,
    src_mask: Tensor,
    tgt_mask: Tensor,
    T_est: Tensor,
    T_ref: Tensor,
    src_final: Tensor | None = None,
    adj: Tensor | None = None,
    src_ref: Tensor | None = None,
    adj_ref: Tensor | None = None,
    direction: str = "tgt_to_src",
) -> dict[str, Tensor]:
    """Every per-pair metric of one method against one reference.

    The predicted moved source is ``src_final`` when the method gives one (NAR
    models), else ``T_est(src)``; predicted correspondences are ``adj`` when given,
    else the nearest neighbours of the moved source (``direction`` as the data).
    The reference moved source / correspondences default to ``T_ref(src)`` and its
    nearest neighbours. Returns ``(B,)`` tensors keyed ``rte_m``, ``rre_deg``,
    ``mse_x``, ``mse_y``, ``mse_z``, ``precision``, ``recall``, ``f1``, ``balanced_acc``, and ``corr_acc``
    (:func:`argmax_accuracy`: each query's most likely counterpart against the reference's).
    """
    T_est = T_est.to(src.dtype)
    T_ref = T_ref.to(src.dtype)
    moved = src_final if src_final is not None else G.apply_transform(T_est, src)
    ref_moved = src_ref if src_ref is not None else G.apply_transform(T_ref, src)
    if adj is None:
        _, _, adj = G.correspondences(moved, tgt, src_mask, tgt_mask, direction)
    if adj_ref is None:
        _, _, adj_ref = G.correspondences(ref_moved, tgt, src_mask, tgt_mask, direction)
    mse = mse_per_axis(moved, ref_moved, src_mask)
    out = {
        "rte_m": rte_m(T_est, T_ref).double(),
        "rre_deg": rre_deg(T_est, T_ref),
        "mse_x": mse[:, 0].double(),
        "mse_y": mse[:, 1].double(),
        "mse_z": mse[:, 2].double(),
    }
    out.update(correspondence_scores(adj, adj_ref, src_mask, tgt_mask))
    out["corr_acc"] = argmax_accuracy(adj, adj_ref, src_mask, tgt_mask, direction)
    return out


def registered(rte: np.ndarray, rre: np.ndarray, ok: np.ndarray, thresholds: tuple[float, float]) -> np.ndarray:
    """A pair is registered when the method returned it (``ok``) and both errors are
    under the thresholds ``(rte_m, rre_deg)``."""
    rte_max, rre_max = thresholds
    finite = np.isfinite(rte) & np.isfinite(rre)
    return ok & finite & (rte < rte_max) & (rre < rre_max)


def within_bound(rte: np.ndarray, ok: np.ndarray, bound: float = FAIL_RTE_M) -> np.ndarray:
    """A pair within the failure bound: the method returned it (``ok``) and its RTE is finite and at most
    ``bound`` (m)."""
    rte = np.asarray(rte, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return np.asarray(ok, dtype=bool) & np.isfinite(rte) & (rte <= bound)


def bounded(table: Mapping[str, np.ndarray], prefix: str, bound: float = FAIL_RTE_M) -> dict[str, float]:
    """``{prefix}{metric}_bounded``: the mean of each per-pair metric of ``table`` (columns ``{prefix}{metric}``
    and ``ok``, as :func:`summarize`) over the pairs within the bound (:func:`within_bound` on
    ``{prefix}rte_m``); ``{prefix}failed_bounded``: how many pairs are not (not returned, or diverged)."""
    keep = within_bound(table[f"{prefix}rte_m"], table["ok"], bound)
    out: dict[str, float] = {}
    for m in PAIR_METRICS:
        if f"{prefix}{m}" not in table:
            continue
        col = np.asarray(table[f"{prefix}{m}"], dtype=np.float64)
        sel = keep & np.isfinite(col)
        out[f"{prefix}{m}_bounded"] = float(col[sel].mean()) if sel.any() else float("nan")
    out[f"{prefix}failed_bounded"] = float((~keep).sum())
    return out


def recall_curve(rte: np.ndarray, rre: np.ndarray, ok: np.ndarray, rte_max: np.ndarray, rre_max: np.ndarray
                 ) -> np.ndarray:
    """RR (%) of the pairs at each pair of thresholds ``(rte_max[i], rre_max[i])`` (:func:`registered`): the
    registration-recall curve, ``(K,)``; NaN where there is no pair."""
    rte_max, rre_max = np.broadcast_arrays(np.asarray(rte_max, float), np.asarray(rre_max, float))
    if len(rte) == 0:
        return np.full(rte_max.shape, np.nan)
    return np.asarray([100.0 * float(registered(rte, rre, ok, (a, b)).mean()) for a, b in zip(rte_max, rre_max)])


def step_mse(
    trace: Tensor, steps: Tensor, trace_ref: Tensor, steps_ref: Tensor, mask: Tensor | None = None
) -> list[np.ndarray]:
    """Per-step MSE^t of a predicted trajectory against the teacher's, step by step.

    ``trace (B, T, N, 3)`` with ``steps (B,)`` valid steps, the same for the
    reference. Steps are aligned by index up to the shorter of the two. Returns one
    array per pair of the mean (over real points and axes) squared error per step."""
    out = []
    for b in range(trace.shape[0]):
        n = int(min(int(steps[b]), int(steps_ref[b]), trace.shape[1], trace_ref.shape[1]))
        d = (trace[b, :n] - trace_ref[b, :n]).square().mean(-1)  # (n, N)
        if mask is not None:
            m = mask[b].to(d.dtype)
            v = (d * m).sum(-1) / m.sum().clamp_min(1.0)
        else:
            v = d.mean(-1)
        out.append(v.double().cpu().numpy())
    return out


def step_corr_acc(
    corr: Tensor, steps: Tensor, corr_ref: Tensor, steps_ref: Tensor, mask: Tensor | None = None
) -> list[np.ndarray]:
    """Per-step correspondence accuracy of a predicted trajectory against the teacher's: ``corr (B, T, K)``
    (each query's matched point at each step, -1: none) with ``steps (B,)`` valid steps, the same for the
    reference; steps aligned by index up to the shorter of the two, as :func:`step_mse`. Returns one array
    per pair of the fraction of real queries (``mask (B, K)``) matched as the teacher matched them."""
    out = []
    for b in range(corr.shape[0]):
        n = int(min(int(steps[b]), int(steps_ref[b]), corr.shape[1], corr_ref.shape[1]))
        hit = (corr[b, :n] == corr_ref[b, :n]) & (corr_ref[b, :n] >= 0)  # (n, K)
        m = mask[b][None] if mask is not None else torch.ones_like(hit)
        v = (hit & m).sum(-1).double() / m.sum(-1).clamp_min(1).double()
        out.append(v.cpu().numpy())
    return out


def step_curve(per_pair: list[np.ndarray], corr_acc: list[np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """The MSE^t curve of a test set from :func:`step_mse`'s per-pair arrays: for every step ``t`` (1-based,
    the first predicted step), the mean and median over the pairs that reach it, and how many do; with
    ``corr_acc`` (:func:`step_corr_acc`'s arrays, the same pairs and steps) also the mean correspondence
    accuracy at each step (``corr_acc``)."""
    T = max((len(v) for v in per_pair), default=0)
    mean, median, pairs = (np.full(T, np.nan) for _ in range(3))
    for t in range(T):
        at = np.asarray([v[t] for v in per_pair if len(v) > t], dtype=np.float64)
        at = at[np.isfinite(at)]
        pairs[t] = at.size
        if at.size:
            mean[t], median[t] = at.mean(), np.median(at)
    out = {"step": np.arange(1, T + 1), "mean": mean, "median": median, "pairs": pairs}
    if corr_acc is not None:
        acc = np.full(T, np.nan)
        for t in range(T):
            at = np.asarray([v[t] for v in corr_acc if len(v) > t], dtype=np.float64)
            if at.size:
                acc[t] = at.mean()
        out["corr_acc"] = acc
    return out


def box_stats(values: np.ndarray) -> dict[str, float]:
    """Median, IQR, outlier count (Tukey's 1.5 IQR rule), mean and count."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"median": float("nan"), "iqr": float("nan"), "outliers": 0.0, "mean": float("nan"), "count": 0.0}
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    iqr = q3 - q1
    outliers = int(((v < q1 - 1.5 * iqr) | (v > q3 + 1.5 * iqr)).sum())
    return {"median": float(med), "iqr": float(iqr), "outliers": float(outliers), "mean": float(v.mean()), "count": float(v.size)}


PAIR_METRICS = ("rte_m", "rre_deg", "mse_x", "mse_y", "mse_z", "precision", "recall", "f1", "balanced_acc",
                "corr_acc")


def summarize(
    table: Mapping[str, np.ndarray],
    prefix: str,
    thresholds: RRThresholds = RRThresholds(),
) -> dict[str, float]:
    """Cell-level metrics from per-pair columns ``{prefix}{metric}`` and ``ok``.

    ``{prefix}rte_m`` etc. are means over *all* pairs (pairs a method could not
    register count with their errors; a missing transform counts as NaN and is left
    out of the mean, and the count of such pairs is ``{prefix}failed``);
    ``{prefix}rte_m_registered`` etc. are means over the registered pairs only.
    ``{prefix}rte_m_median`` / ``{prefix}rre_deg_median`` are medians over all pairs;
    ``{prefix}rte_m_bounded`` etc. means over the pairs within the failure bound, and
    ``{prefix}failed_bounded`` the pairs that are not (:func:`bounded`).
    ``{prefix}rr`` uses ``thresholds``; ``{prefix}rr_paper`` and
    ``{prefix}rr_geotransformer`` are always both reported. RR is in percent.
    """
    ok = np.asarray(table["ok"], dtype=bool)
    out: dict[str, float] = {}
    rte = np.asarray(table[f"{prefix}rte_m"], dtype=np.float64)
    rre = np.asarray(table[f"{prefix}rre_deg"], dtype=np.float64)
    reg = registered(rte, rre, ok, (thresholds.rte_m, thresholds.rre_deg))
    for m in PAIR_METRICS:
        if f"{prefix}{m}" not in table:  # a table from before the metric (corr_acc)
            continue
        col = np.asarray(table[f"{prefix}{m}"], dtype=np.float64)
        fin = np.isfinite(col)
        out[f"{prefix}{m}"] = float(col[fin].mean()) if fin.any() else float("nan")
        sel = fin & reg
        out[f"{prefix}{m}_registered"] = float(col[sel].mean()) if sel.any() else float("nan")
    for m in ("rte_m", "rre_deg"):  # robust to the few pairs where an algorithm diverges
        col = np.asarray(table[f"{prefix}{m}"], dtype=np.float64)
        fin = np.isfinite(col)
        out[f"{prefix}{m}_median"] = float(np.median(col[fin])) if fin.any() else float("nan")
    out[f"{prefix}rr"] = 100.0 * float(reg.mean()) if reg.size else float("nan")
    for name, thr in RR_PROTOCOLS.items():
        out[f"{prefix}rr_{name}"] = 100.0 * float(registered(rte, rre, ok, thr).mean()) if reg.size else float("nan")
    out[f"{prefix}failed"] = float((~ok).sum())
    out.update(bounded(table, prefix))
    return out
