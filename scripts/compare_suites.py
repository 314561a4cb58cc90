"""Cell-for-cell comparison of two `suite.csv` files (a refactor must not change a number).

    python scripts/compare_suites.py BEFORE/suite.csv AFTER/suite.csv

Rows are matched on (method, dataset, seed); every metric column except the wall-clock ones
(`time/*`) and the bookkeeping ones (run ids, suite id, commit, dirty) must be equal. Prints the
differences and exits 1 if there are any."""
from __future__ import annotations

import math
import sys

import pandas as pd

SKIP_PREFIX = ("time/",)
SKIP = {"run_id", "run_ids", "suite", "commit", "dirty", "status", "error"}
KEY = ["method", "dataset", "seed"]


def main(before: str, after: str) -> int:
    a, b = pd.read_csv(before).set_index(KEY), pd.read_csv(after).set_index(KEY)
    bad = []
    for key in sorted(set(a.index) ^ set(b.index), key=str):
        bad.append(f"{key}: only in {'before' if key in a.index else 'after'}")
    cols = [c for c in a.columns if c in b.columns and c not in SKIP and not c.startswith(SKIP_PREFIX)]
    for key in sorted(set(a.index) & set(b.index), key=str):
        for c in cols:
            x, y = a.at[key, c], b.at[key, c]
            both_nan = isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y)
            if not both_nan and x != y:
                bad.append(f"{key} {c}: {x!r} -> {y!r}")
    for c in sorted(set(a.columns) ^ set(b.columns)):
        bad.append(f"column {c}: only in {'before' if c in a.columns else 'after'}")
    print("\n".join(bad) if bad else f"equal: {len(a)} rows x {len(cols)} columns")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
