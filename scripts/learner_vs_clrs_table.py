"""The learner-against-CLRS table of reports/learner.md from the rendered suite pages of
``experiment=learner_vs_clrs`` (their ``suite.csv``: every metric of every cell, the mean over seeds and its std).

    python scripts/learner_vs_clrs_table.py reports/learner_vs_clrs/16/suite.csv reports/learner_vs_clrs/32/suite.csv

One Markdown row per method and size (each page's folder names its size): correct final correspondences (each target's most likely source against the
teacher's, ``teacher/corr_acc``), their mean over the model's steps (``step/corr_acc_mean``), RTE^T / RRE^T,
RTE^GT / RRE^GT, the median MSE^t and the steps, each as mean +- std over the seeds.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

COLUMNS = [("correct final corr.", "teacher/corr_acc", 3), ("per-step corr.", "step/corr_acc_mean", 3),
           ("RTE^T (m)", "teacher/rte_m", 3), ("RRE^T (deg)", "teacher/rre_deg", 2),
           ("RTE^GT (m)", "gt/rte_m", 3), ("RRE^GT (deg)", "gt/rre_deg", 2),
           ("MSE^t median (m^2)", "step/mse_median", 3), ("steps", "steps/mean", 2)]


#: rows in the order the comparison reads: the floors, the teacher, CLRS's learner, then ours (own read-out and the
#: shared one, with the learned stop and with the teacher's step count); a method not named here comes last
ORDER = ["identity", "icp_one_step", "p2p_icp", "nar_clrs_reference", "naricp_p2pv1", "nar_p2pv1_shared",
         "nar_p2pv1_last", "nar_p2pv1_last_shared"]


def cell(row: pd.Series, col: str, digits: int) -> str:
    if col not in row or pd.isna(row[col]):
        return "-"
    sd = row.get(f"{col}#std")
    return f"{row[col]:.{digits}f}" + (f" ± {sd:.{digits}f}" if sd is not None and pd.notna(sd) else "")


def main(paths: list[str]) -> str:
    lines = ["| points | method | seeds | " + " | ".join(c for c, _, _ in COLUMNS) + " |",
             "|---|---|---|" + "---|" * len(COLUMNS)]
    for path in paths:
        df = pd.read_csv(path).copy()  # suite.csv is wide: a copy, not a fragmented frame
        df = df.assign(_at=[ORDER.index(m) if m in ORDER else len(ORDER) for m in df["method"]]).sort_values(
            "_at", kind="stable")
        for _, r in df.iterrows():
            n = Path(path).parent.name  # the page's folder: the size
            lines.append(f"| {n} | `{r['method']}` | {int(r.get('n_seeds', 1))} | "
                         + " | ".join(cell(r, c, d) for _, c, d in COLUMNS) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(main(sys.argv[1:]))
