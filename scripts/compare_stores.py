"""Two MLflow stores of the same suite config, finished cell for finished cell, metric for metric (time/* aside):
the before/after check behind issue 24's benchmarks_cpu comparison (a suite too long to finish on both sides).

    python scripts/compare_stores.py BEFORE/mlflow.db AFTER/mlflow.db
"""
import sqlite3, sys, math
def cells(db):
    c = sqlite3.connect(db)
    q = """select r.run_uuid, r.status,
           (select value from tags t where t.run_uuid=r.run_uuid and t.key='bench.method'),
           (select value from tags t where t.run_uuid=r.run_uuid and t.key='bench.dataset')
           from runs r"""
    out = {}
    for rid, st, m, d in c.execute(q):
        if m is None or st != "FINISHED":
            continue
        ms = dict(c.execute("select key, value from latest_metrics where run_uuid=?", (rid,)).fetchall())
        out[(m, d)] = {k: v for k, v in ms.items() if not k.startswith("time/")}
    return out
a, b = cells(sys.argv[1]), cells(sys.argv[2])
common = sorted(set(a) & set(b))
bad = 0
for k in common:
    for key in sorted(set(a[k]) | set(b[k])):
        x, y = a[k].get(key), b[k].get(key)
        if x != y and not (x is not None and y is not None and math.isnan(x) and math.isnan(y)):
            bad += 1
            print(k, key, x, y)
print(f"{len(common)} common finished cells, {bad} differing metrics; only before: {sorted(set(a)-set(b))}; only after: {sorted(set(b)-set(a))}")
