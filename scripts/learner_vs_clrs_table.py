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



def order() -> list[str]:
    """Rows in the order the experiment lists its methods (``methods:`` of experiment=learner_vs_clrs: the floors,
    the teacher, ours four ways, CLRS's learner); a method it does not list comes last."""
    from bench.config import compose

    return list(compose(["experiment=learner_vs_clrs"])["methods"])


def cell(row: pd.Series, col: str, digits: int) -> str:
    if col not in row or pd.isna(row[col]):
        return "-"
    sd = row.get(f"{col}#std")
    return f"{row[col]:.{digits}f}" + (f" ± {sd:.{digits}f}" if sd is not None and pd.notna(sd) else "")


def main(paths: list[str]) -> str:
    lines = ["| points | method | seeds | " + " | ".join(c for c, _, _ in COLUMNS) + " |",
             "|---|---|---|" + "---|" * len(COLUMNS)]
    at = order()
    for path in paths:
        df = pd.read_csv(path).copy()  # suite.csv is wide: a copy, not a fragmented frame
        df = df.assign(_at=[at.index(m) if m in at else len(at) for m in df["method"]]).sort_values(
            "_at", kind="stable")
        for _, r in df.iterrows():
            n = Path(path).parent.name  # the page's folder: the size
            lines.append(f"| {n} | `{r['method']}` | {int(r.get('n_seeds', 1))} | "
                         + " | ".join(cell(r, c, d) for _, c, d in COLUMNS) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(main(sys.argv[1:]))
