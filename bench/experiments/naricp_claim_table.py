"""The claim tables of reports/naricp_claim.md from ``bench run`` stores: one row per finished
cell, teacher metrics (^T, MSE^T = mean of teacher/mse_x,y,z) and per-step MSE^t stats.

    python -m bench.experiments.naricp_claim_table /tmp/claim/street_p2pv2 [more workdirs...]
"""
import sys

from mlflow.tracking import MlflowClient


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    print("| run | method | dataset | RTE^GT m | RRE^GT deg | RR paper % | RR geotr. % | RTE^GT med | RRE^GT med | MSE^T m^2 | "
          "RTE^T m | RRE^T deg | steps | MSE^t median | IQR | outliers | fit s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for wd in argv:
        c = MlflowClient(tracking_uri=f"sqlite:///{wd}/mlflow.db")
        for e in c.search_experiments():
            for r in sorted(c.search_runs([e.experiment_id]), key=lambda r: r.info.start_time):
                m = r.data.metrics
                if "gt/rte_m" not in m:
                    continue
                f = lambda k, d=3: (f"{m[k]:.{d}f}" if k in m else "")
                mse = (sum(m[f"teacher/mse_{a}"] for a in "xyz")/3) if "teacher/mse_x" in m else None
                out = m.get("step/mse_outliers"); n = m.get("step/mse_count")
                print(f"| {wd.split('/')[-1]} | {r.data.tags.get('bench.method')} | {r.data.tags.get('bench.dataset')} | {f('gt/rte_m')} | {f('gt/rre_deg')} | {f('gt/rr_paper')} | {f('gt/rr_geotransformer')} | {f('gt/rte_m_median')} | {f('gt/rre_deg_median')} | {'' if mse is None else f'{mse:.3f}'} | {f('teacher/rte_m')} | {f('teacher/rre_deg')} | {f('steps/mean',1)} | {f('step/mse_median')} | {f('step/mse_iqr')} | {'' if out is None else int(out)}{'' if n is None else '/'+str(int(n))} | {f('time/fit_s',0)} |")


if __name__ == "__main__":
    main()
