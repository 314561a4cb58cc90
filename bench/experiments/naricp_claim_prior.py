"""A constant-motion prior on the same pairs as a ``bench run`` cell: every test pair gets
the mean ground-truth transform of the training split (rotation: the projected mean of the
rotation matrices). It needs no input at all, so it says how much of a learned model's win
over ICP a dataset's motion prior alone explains (reports/naricp_claim.md).

    python -m bench.experiments.naricp_claim_prior --workdir /tmp/claim/street_v2 \
        --dataset street_sim --set 'bands={"1.6": null, "24": null}' 'fixed_nodes={n: 32, mode: repeat}'

With ``--descriptor-k K`` it also reports a registration that learns nothing and uses the
information the ``descriptor_k``/``descriptor_edges`` options give a NAR model: every source
point takes the target point nearest in shape-descriptor space
(:func:`bench.methods.naricp.graph.shape_descriptor`), then one SVD (``descriptor_match``).

Prints one JSON line per variant: mean RTE^GT (m) and RRE^GT (deg) of the prior and of the identity.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
import yaml

from .. import metrics as M
from ..config import data_config
from ..data.registry import resolve


def mean_transform(T: torch.Tensor) -> torch.Tensor:
    """``(P, 4, 4)`` -> ``(4, 4)``: mean translation, rotation = SVD projection of the mean rotation."""
    R = T[:, :3, :3].double().mean(0)
    U, _, Vh = torch.linalg.svd(R)
    d = torch.sign(torch.linalg.det(U @ Vh))
    R = U @ torch.diag(torch.stack([torch.ones_like(d), torch.ones_like(d), d])) @ Vh
    out = torch.eye(4, dtype=torch.float64)
    out[:3, :3] = R
    out[:3, 3] = T[:, :3, 3].double().mean(0)
    return out.to(T.dtype)


def descriptor_match(batch, k: int) -> torch.Tensor:
    """``(B, 4, 4)``: each real source point matched to the real target point with the
    nearest shape descriptor (centroid distance and ``k`` nearest-neighbour distances),
    then a Procrustes fit of all matches."""
    from ..geometry import procrustes
    from ..methods.naricp.graph import shape_descriptor

    sm, tm = batch.masks()
    one = torch.ones(batch.batch_size, dtype=batch.src.dtype)
    d_s, d_t = shape_descriptor(batch.src, sm, k, one), shape_descriptor(batch.tgt, tm, k, one)
    cost = torch.cdist(d_s, d_t).masked_fill(~tm[:, None, :], float("inf"))
    j = cost.argmin(2)
    matched = torch.gather(batch.tgt, 1, j[..., None].expand(-1, -1, 3))
    return procrustes(batch.src, matched, sm.to(batch.src.dtype))[0]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workdir", required=True, help="the bench run workdir (its .bench/cache holds the splits)")
    ap.add_argument("--dataset", default="street_sim")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--descriptor-k", type=int, default=0, help="> 0: also the descriptor-matching reference")
    ap.add_argument("--set", nargs="*", default=[], help="data overrides key=value (yaml values), as +data_overrides")
    a = ap.parse_args(argv)
    over = {k: yaml.safe_load(v) for k, v in (s.split("=", 1) for s in a.set)}
    cfg = data_config(a.dataset, a.preset, over)
    built = resolve(a.dataset)(cfg, a.seed, Path(a.workdir) / ".bench" / "cache", False)
    for vname, sp in built.items():
        prior = mean_transform(sp.train.T_gt).expand_as(sp.test.T_gt)
        eye = torch.eye(4, dtype=sp.test.T_gt.dtype).expand_as(sp.test.T_gt)
        out = {"variant": vname,
               "prior_rte_gt_m": float(M.rte_m(prior, sp.test.T_gt).mean()),
               "prior_rre_gt_deg": float(M.rre_deg(prior, sp.test.T_gt).mean()),
               "identity_rte_gt_m": float(M.rte_m(eye, sp.test.T_gt).mean()),
               "identity_rre_gt_deg": float(M.rre_deg(eye, sp.test.T_gt).mean())}
        if a.descriptor_k > 0:
            T = descriptor_match(sp.test.batch(slice(0, len(sp.test))), a.descriptor_k)
            out.update(descriptor_match_rte_gt_m=float(M.rte_m(T, sp.test.T_gt).mean()),
                       descriptor_match_rre_gt_deg=float(M.rre_deg(T, sp.test.T_gt).mean()))
        print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
