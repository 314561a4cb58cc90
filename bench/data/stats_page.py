"""``bench data stats`` as Markdown tables (pure: rows in, text out; :mod:`bench.data.stats_cli` builds the rows).

* :func:`pairs_table`: one row per variant (and per sequence of a pooled real variant), the statistics of
  :func:`bench.data.stats.pairset_stats`; a variant without pairs is a row that says so and why.
* :func:`sequence_table`: pairs per band and sequence, ``no pairs`` where a sequence has none, and the
  pooled count with the sequences it pools over.
* :func:`scans_table`: scan by scan: objects per scan by class, nearest-neighbour spacing, heights.
* :func:`fit_table`: a simulator against the real scans, statistic by statistic (**bold**: off by more than
  the tolerance).
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

from .stats import class_shares, compare

#: relative tolerance of a fitted statistic, and of a class's share of the objects (absolute, a fraction)
TOL = 0.2
CLASS_TOL = 0.05


def _f(v: Any, spec: str = ".2f") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


def pairs_table(rows: Mapping[str, Mapping[str, Any] | str], where: Mapping[str, str] | None = None) -> str:
    """``rows``: label -> statistics, or the reason it has no pairs; ``where``: label -> the scans it pools over."""
    where = where or {}
    lines = ["| variant | pairs | sequences | objects/scan (min-max) | NN spacing m | height m | motion m | motion deg "
             "| correspondence floor m / deg | robust floor m / deg | shared objects |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        if isinstance(r, str):
            lines.append(f"| {name} | 0 | {where.get(name, '-')} | no pairs: {r} |" + " - |" * 7)
            continue
        lines.append(f"| {name} | {r['pairs']:.0f} | {where.get(name, '-')} "
                     f"| {_f(r['objects_per_scan'], '.0f')} ({_f(r['objects_min'], '.0f')}-{_f(r['objects_max'], '.0f')}) "
                     f"| {_f(r['nn_spacing_m'])} | {_f(r['height_m'], '+.2f')} | {_f(r['motion_m'])} | {_f(r['motion_deg'])} "
                     f"| {_f(r['floor_m'], '.3f')} / {_f(r['floor_deg'], '.3f')} "
                     f"| {_f(r['robust_floor_m'], '.3f')} / {_f(r['robust_floor_deg'], '.3f')} | {_f(100 * r['shared'], '.0f')} % |")
    return "\n".join(lines)


def sequence_table(counts: Mapping[str, Mapping[str, int]], distances: Mapping[str, float | None]) -> str:
    """``counts``: band -> sequence -> pairs; ``distances``: band -> mean distance of its pairs (m)."""
    seqs = list(dict.fromkeys(s for per in counts.values() for s in per))
    lines = ["| band | " + " | ".join(seqs) + " | pooled | mean distance m |", "|---" * (len(seqs) + 3) + "|"]
    for band, per in counts.items():
        with_pairs = [s for s in seqs if per.get(s)]
        without = [s for s in seqs if not per.get(s)]
        total = sum(per.values())
        pooled = (f"{total} over {', '.join(with_pairs)}" + (f" ({', '.join(without)}: none)" if without else "")
                  if total else "no pairs")
        cells = [str(per[s]) if per.get(s) else "no pairs" for s in seqs]
        lines.append(f"| {band} m | " + " | ".join(cells) + f" | {pooled} | {_f(distances.get(band))} |")
    return "\n".join(lines)


def scans_table(rows: Mapping[str, Mapping[str, Any]]) -> str:
    """``rows``: label -> :func:`bench.data.stats.scan_stats` with ``classes``; one column per class (mean
    objects per scan), in the order the rows name them."""
    names = list(dict.fromkeys(n for r in rows.values() for n in r.get("classes", {})))
    lines = ["| scans | n | objects/scan (min-max) | " + " | ".join(names) + " | NN spacing m | height m |",
             "|---" * (len(names) + 5) + "|"]
    for label, r in rows.items():
        cls = r.get("classes", {})
        lines.append(f"| {label} | {r['scans']:.0f} | {_f(r['objects_per_scan'], '.0f')} "
                     f"({_f(r['objects_min'], '.0f')}-{_f(r['objects_max'], '.0f')}) | "
                     + " | ".join(_f(cls[n], ".1f") if n in cls else "-" for n in names)
                     + f" | {_f(r['nn_spacing_m'])} | {_f(r['height_m'], '+.2f')} |")
    return "\n".join(lines)


def fit(real_scans: Mapping[str, Any], real_bands: Mapping[str, Mapping[str, Any]], sim_scans: Mapping[str, Any],
        sim_bands: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """A simulator against the real scans: ``{statistic: {"real", "sim", "off", "ok"}}`` for the scans' density
    and heights, each class's share of the objects (``off`` absolute) and, per band both have, the pairs'
    objects per scan, motion and shared objects."""
    out: dict[str, dict[str, Any]] = {}
    for k, c in compare(sim_scans, real_scans, TOL, ("objects_per_scan", "nn_spacing_m", "height_m")).items():
        out[k] = {"real": c["real"], "sim": c["sim"], "off": c["rel"], "ok": c["ok"]}
    rs, ss = class_shares(real_scans.get("classes", {})), class_shares(sim_scans.get("classes", {}))
    for n in rs:
        if n in ss and math.isfinite(rs[n]) and math.isfinite(ss[n]):
            off = abs(ss[n] - rs[n])
            out[f"share {n}"] = {"real": rs[n], "sim": ss[n], "off": off, "ok": off <= CLASS_TOL, "absolute": True}
    for band, r in real_bands.items():
        if band not in sim_bands:
            continue
        for k, c in compare(sim_bands[band], r, TOL, ("objects_per_scan", "motion_m", "motion_deg", "shared")).items():
            out[f"{k} @{band}"] = {"real": c["real"], "sim": c["sim"], "off": c["rel"], "ok": c["ok"]}
    return out


def fit_table(fits: Mapping[str, Mapping[str, Mapping[str, Any]]], real_label: str, missing: Sequence[str] = ()) -> str:
    """``fits``: simulator label -> :func:`fit`; one column pair (value, off) per simulator. ``missing``: bands the
    real scans have no pairs in (said under the table: nothing to fit there)."""
    stats = list(dict.fromkeys(k for f in fits.values() for k in f))
    sims = list(fits)
    lines = [f"| statistic | {real_label} | " + " | ".join(f"{s} | off" for s in sims) + " |",
             "|---" * (2 + 2 * len(sims)) + "|"]
    for k in stats:
        first = next(f[k] for f in fits.values() if k in f)
        share = first.get("absolute", False)
        val = (lambda v: _f(100 * v, ".0f") + " %") if share else (lambda v: _f(v, "+.2f" if "height" in k else ".2f"))
        cells = []
        for s in sims:
            c = fits[s].get(k)
            if c is None:
                cells += ["-", "-"]
                continue
            off = (f"{100 * c['off']:.0f} pp" if share else f"{100 * c['off']:.0f} %")
            cells += [val(c["sim"]), off if c["ok"] else f"**{off}**"]
        lines.append(f"| {k} | {val(first['real'])} | " + " | ".join(cells) + " |")
    note = (f"\n\noff: |sim - real| / |real| (heights over max(|real|, 0.5 m); class shares in percentage points); "
            f"**bold**: more than {100 * TOL:.0f} % ({100 * CLASS_TOL:.0f} pp for a share) off.")
    if missing:
        note += f" No real pairs at {', '.join(b + ' m' for b in missing)}: nothing to fit there."
    return "\n".join(lines) + note


def page(title: str, command: str, sections: Sequence[tuple[str, str]]) -> str:
    """The Markdown page: a title, the command that wrote it, and one ``## heading`` per section."""
    out = [f"# {title}", "", f"Written by `{command}` (run it again to reproduce this page).", ""]
    for heading, body in sections:
        out += [f"## {heading}", "", body, ""]
    return "\n".join(out)
