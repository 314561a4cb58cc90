"""Index-leak check of a trained model from a ``bench run`` (reports/naricp_claim.md): the same
test pairs as built and with every target cloud's point order permuted.

``street_sim`` (``centroid_pairs``) keeps objects in world-object order in both clouds, so
node index partly identifies the object; a model that used node order would change here.

    python -m bench.experiments.naricp_claim_shuffle --checkpoint <workdir>/.bench/checkpoints/<suite>/<method>/<variant>/model.pt \
        --workdir /tmp/claim/street_p2pv2 --variant street_sim@11.3 --set 'bands={"1.6": null, "24": null}' 'fixed_nodes={n: 32, mode: repeat}'
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
import yaml

from .. import metrics as M
from ..checkpoint import load_checkpoint
from ..config import data_config
from ..data.registry import resolve
from ..registry import create
from .naricp_quick import shuffle_targets


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--workdir", required=True)
    ap.add_argument("--dataset", default="street_sim")
    ap.add_argument("--variant", required=True)
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", nargs="*", default=[])
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    ck = load_checkpoint(a.checkpoint)
    method = create(ck["bench_method"], **ck["method_cfg"])
    method.load_state_dict(ck["state"])
    over = {k: yaml.safe_load(v) for k, v in (s.split("=", 1) for s in a.set)}
    cfg = data_config(a.dataset, a.preset, over)
    test = resolve(a.dataset)(cfg, a.seed, Path(a.workdir) / ".bench" / "cache", False)[a.variant].test
    for name, ps in (("as_built", test), ("targets_shuffled", shuffle_targets(test, 17))):
        r = method.register(ps.batch(slice(0, len(ps))))
        print(json.dumps({"targets": name, "rte_gt_m": float(M.rte_m(r.T_tgt_src, ps.T_gt).mean()),
                          "rre_gt_deg": float(M.rre_deg(r.T_tgt_src, ps.T_gt).mean())}), flush=True)


if __name__ == "__main__":
    main()
