"""Render the NAR-*ICP quick-experiment tables from the JSON files that
``bench.experiments.naricp_quick`` wrote (never typed by hand).

    python -m bench.experiments.naricp_report reports/naricp_quick_pos.json ... > reports/naricp_tables.md
"""
from __future__ import annotations

import json
import sys
from pathlib import Path


def _f(x, d=3):
    return "n/a" if x is None else f"{x:.{d}f}"


def render(paths: list[str]) -> str:
    lines = []
    for p in paths:
        r = json.loads(Path(p).read_text())
        lines.append(f"### `{p}`\n")
        d = r.get("data", {})
        lines.append(f"Data: synthetic, {d.get('num_points')} points, rotation <= {d.get('rotation_max_deg')} deg, "
                     f"translation <= {d.get('translation_max_m')} m, sizes {d.get('sizes')}.\n")
        lines.append("| method | test targets | RTE^GT m | RRE^GT deg | RTE^T m | RRE^T deg | MSE^T m^2 | steps | "
                     "MSE^t median | IQR | outliers | fit s |")
        lines.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
        for alg, t in r.get("teachers", {}).items():
            sh = r.get("teachers_targets_shuffled", {}).get(alg, {})
            lines.append(f"| {alg} (teacher) | as built | {_f(t['rte_gt_m'])} | {_f(t['rre_gt_deg'])} | 0 | 0 | 0 | "
                         f"{_f(t['iterations_mean'], 1)} it | | | | |")
            if sh:
                lines.append(f"| {alg} (teacher) | shuffled | {_f(sh['rte_gt_m'])} | {_f(sh['rre_gt_deg'])} | | | | | | | | |")
        for name, v in r.get("variants", {}).items():
            for tag, row in (("as built", v), ("shuffled", v.get("targets_shuffled"))):
                if not row:
                    continue
                s = row["step_mse_t"]
                lines.append(
                    f"| {name} | {tag} | {_f(row['rte_gt_m'])} | {_f(row['rre_gt_deg'])} | {_f(row['rte_t_m'])} | "
                    f"{_f(row['rre_t_deg'])} | {_f(row['mse_T_m2'], 2)} | {_f(row['steps_mean'], 1)} | "
                    f"{_f(s['median'], 2)} | {_f(s['iqr'], 2)} | {int(s['outliers'])}/{int(s['count'])} | "
                    f"{_f(v.get('fit_seconds') if tag == 'as built' else None, 0)} |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    print(render(sys.argv[1:]))
