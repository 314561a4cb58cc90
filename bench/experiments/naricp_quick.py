"""The NAR-*ICP quick experiment: train variants on the synthetic set on this CPU and
compare them with their teachers on the same test pairs.

    python -m bench.experiments.naricp_quick --variants naricp_p2pv2_plus naricp_p2pv1_plus naricp_p2pv2 \
        --out reports/naricp_quick.json

Measures (test split): RTE^GT / RRE^GT of every variant and of its teacher, MSE^T of the
final moved source against the teacher's, processor steps, and the per-step MSE^t
distribution (median, IQR, Tukey outliers) of the predicted moved source against the
teacher's after every ICP iteration. ``naricp_p2pv2`` is also evaluated as ``nar_clrs``
(the same trained weights run for the teacher's trajectory length, "last").
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from .. import metrics as M
from ..config import method_config
from ..data.synthetic import DEFAULTS, make_split
from ..geometry import apply_transform
from ..icp import TeacherConfig, run_icp
from ..registry import create

DATA = dict(DEFAULTS, num_points=32, rotation_max_deg=90.0, translation_max_m=10.0,
            sizes={"train": 512, "val": 32, "test": 64})


def shuffle_targets(ps, seed: int = 0):
    """The same pairs with every target cloud's point order permuted (the synthetic
    builder keeps target j = T_gt(source j); this removes that index alignment)."""
    from ..data.pairset import PairSet

    g = torch.Generator().manual_seed(seed)
    perm = torch.stack([torch.randperm(ps.num_tgt, generator=g) for _ in range(len(ps))])
    take = lambda x: torch.gather(x, 1, perm.reshape(*perm.shape, *([1] * (x.dim() - 2))).expand_as(x))  # noqa: E731
    adj = None if ps.adj_gt is None else torch.gather(ps.adj_gt, 2, perm[:, None, :].expand_as(ps.adj_gt))
    return PairSet(src=ps.src, tgt=take(ps.tgt), src_mask=ps.src_mask, tgt_mask=take(ps.tgt_mask), T_gt=ps.T_gt,
                   adj_gt=adj, src_feat=ps.src_feat, tgt_feat=None if ps.tgt_feat is None else take(ps.tgt_feat),
                   ids=ps.ids, meta=dict(ps.meta, targets_shuffled=True))


def teacher_eval(test, algorithm: str, max_iterations: int):
    tr = run_icp(test.batch(slice(0, len(test))), TeacherConfig(algorithm=algorithm, max_iterations=max_iterations))
    keep = tr.phase == 1  # the moved source after every iteration (step 0 = input excluded below)
    keep[:, 0] = False
    valid = torch.arange(tr.num_steps)[None] < tr.lengths[:, None]
    keep &= valid
    traces = [tr.src_h[b, keep[b]] for b in range(len(test))]
    T = max(t.shape[0] for t in traces)
    trace = torch.stack([torch.cat([t, t[-1:].expand(T - t.shape[0], *t.shape[1:])]) for t in traces])
    counts = keep.sum(1)
    return tr, trace, counts


def evaluate(method, test, teacher, name: str) -> dict:
    tr, t_trace, t_counts = teacher
    t0 = time.perf_counter()
    reg = method.register(test.batch(slice(0, len(test))))
    secs = time.perf_counter() - t0
    gt = test.T_gt
    m = test.src_mask[..., None].double()
    mse_t = float((((reg.src_final - tr.src_final).double() ** 2) * m).sum() / (3 * m.sum()))
    mse_gt = float((((reg.src_final - apply_transform(gt, test.src)).double() ** 2) * m).sum() / (3 * m.sum()))
    per = M.step_mse(reg.trace, reg.info["trace_steps"], t_trace, t_counts, test.src_mask)
    vals = np.concatenate([p for p in per if p.size]) if per else np.zeros(0)
    return {
        "method": name,
        "rte_gt_m": float(M.rte_m(reg.T_tgt_src, gt).mean()),
        "rre_gt_deg": float(M.rre_deg(reg.T_tgt_src, gt).mean()),
        "rte_t_m": float(M.rte_m(reg.T_tgt_src, tr.T_final).mean()),
        "rre_t_deg": float(M.rre_deg(reg.T_tgt_src, tr.T_final).mean()),
        "mse_T_m2": mse_t, "mse_gt_m2": mse_gt,
        "steps_mean": float(reg.steps.double().mean()),
        "hint_steps_mean": float(reg.info["hint_steps"].double().mean()),
        "step_mse_t": M.box_stats(vals),
        "ok": int(reg.ok.sum()), "seconds_per_pair": secs / len(test),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--variants", nargs="+", default=["naricp_p2pv2_plus", "naricp_p2pv1_plus", "naricp_p2pv2"])
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--steps", type=int, default=None, help="override training steps")
    ap.add_argument("--set", nargs="*", default=[], help="extra method overrides key=value (yaml values)")
    ap.add_argument("--workdir", default=".bench/naricp_quick")
    ap.add_argument("--out", default="reports/naricp_quick.json")
    ap.add_argument("--rotation-max-deg", type=float, default=DATA["rotation_max_deg"])
    ap.add_argument("--translation-max-m", type=float, default=DATA["translation_max_m"])
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    import yaml

    over = {k: yaml.safe_load(v) for k, v in (s.split("=", 1) for s in a.set)}
    if a.steps:
        over["steps"] = a.steps
    data = dict(DATA, rotation_max_deg=a.rotation_max_deg, translation_max_m=a.translation_max_m)
    train, val, test = (make_split(data, data["sizes"][s], 1000 * i + a.seed, s) for i, s in
                        enumerate(("train", "val", "test")))
    out_path = Path(a.out)
    results = json.loads(out_path.read_text()) if out_path.exists() else {}
    results["data"] = dict(data)
    teachers = {}
    test_sh = shuffle_targets(test, 17)
    teachers_sh = {}
    for name in a.variants:
        cfg = method_config(name, a.preset, over)
        method = create(name, **cfg)
        alg, iters = method.teacher_cfg["algorithm"], method.teacher_cfg["max_iterations"]
        if (alg, iters) not in teachers:
            teachers[(alg, iters)] = teacher_eval(test, alg, iters)
            tr = teachers[(alg, iters)][0]
            trs = teacher_eval(test_sh, alg, iters)[0]
            results.setdefault("teachers_targets_shuffled", {})[alg] = {
                "rte_gt_m": float(M.rte_m(trs.T_final, test.T_gt).mean()),
                "rre_gt_deg": float(M.rre_deg(trs.T_final, test.T_gt).mean())}
            results.setdefault("teachers", {})[alg] = {
                "rte_gt_m": float(M.rte_m(tr.T_final, test.T_gt).mean()),
                "rre_gt_deg": float(M.rre_deg(tr.T_final, test.T_gt).mean()),
                "iterations_mean": float(tr.iterations.double().mean()),
                "hint_steps_mean": float(tr.lengths.double().mean()),
            }
        t0 = time.perf_counter()
        fig = method.fit(train, val, {"seed": a.seed, "progress": False}, None,
                         str(Path(a.workdir) / "ckpt" / f"{name}-{method.config_key()}"))
        fit_s = time.perf_counter() - t0
        res = evaluate(method, test, teachers[(alg, iters)], name)
        if (alg, iters) not in teachers_sh:
            teachers_sh[(alg, iters)] = teacher_eval(test_sh, alg, iters)
        res["targets_shuffled"] = evaluate(method, test_sh, teachers_sh[(alg, iters)], name)
        res.update(fit_seconds=fit_s, train_steps=cfg.get("steps"), params=method.num_parameters(),
                   final_train_loss=fig.get("loss"), config=cfg)
        results.setdefault("variants", {})[name] = res
        print(json.dumps({k: v for k, v in res.items() if k != "config"}), flush=True)
        if name == "naricp_p2pv2":
            clrs = create("nar_clrs", **method_config("nar_clrs", a.preset, over))
            clrs.load_state_dict(method.state_dict())
            res = evaluate(clrs, test, teachers[(alg, iters)], "nar_clrs")
            res["targets_shuffled"] = evaluate(clrs, test_sh, teachers_sh[(alg, iters)], "nar_clrs")
            results["variants"]["nar_clrs"] = res
            print(json.dumps(res), flush=True)
        out_path.parent.mkdir(parents=True, exist_ok=True)
        out_path.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
