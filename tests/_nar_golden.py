"""NAR-*ICP's outputs for fixed seeds, for the spec-table refactor's bit-equality test
(tests/test_probe_specs.py): initial weights, the untrained rollout, the first step's gradients, the
losses and weights of three Adam steps and the trained rollouts, and the teachers' trajectories.
`python tests/_nar_golden.py OUT.pt` writes them; the committed tests/data/nar_golden.pt was written by
the code before the probe table (commit aa999f6, with this script). ``outputs(step_fn=...)`` runs every model
with another step function in place of ``NARModel._step`` (tests/test_probe_specs.py passes the step as it
was before issue 28's fast paths, bench/perf/reference_step.py)."""
from __future__ import annotations

import sys
import types

import torch

from bench.data.synthetic import DEFAULTS, make_split
from bench.icp import TeacherConfig, run_icp
from bench.methods.naricp.model import NARConfig, NARModel

#: (name, teacher algorithm, hints, model options): every probe path the model has
CASES = [
    ("p2_defaults", "p2p_icp", "P2", dict(pointer_head="clrs", pdist_unit="nn", hint_positions="procrustes",
                                          stop_loss="categorical", out_positions="pointer")),
    ("p12_paper", "p2p_icp", "P12", dict()),
    ("p1i_plus_ce", "p2p_icp", "P1I", dict(plus=True, adj_loss="ce", hint_repred_mode="soft", graph_alpha=2.0)),
    ("p1i2_gicp_desc", "g_icp", "P1I2", dict(plus=True, descriptor_k=3, descriptor_edges=True, feat_dim=2,
                                             zero_init_offsets=True, msg_passing_steps=2)),
    ("p12_mask_mpnn", "p2l_icp", "P12", dict(adj_decoder="mask", processor="mpnn", use_pos=True,
                                             stop_loss="categorical")),
]


def _batch(seed: int, feat: bool):
    cfg = dict(DEFAULTS, num_points=10, rotation_max_deg=30.0, translation_max_m=5.0, overlap=0.8,
               fixed_nodes={"mode": "mask"})
    b = make_split(cfg, 4, seed, "t").batch(slice(0, 4))
    if feat:
        g = torch.Generator().manual_seed(seed + 1)
        b = b.replace(src_feat=torch.randn(*b.src.shape[:2], 2, generator=g),
                      tgt_feat=torch.randn(*b.tgt.shape[:2], 2, generator=g))
    return b


def outputs(step_fn=None) -> dict[str, dict[str, torch.Tensor]]:
    """``step_fn(model, ctx, state, hidden, hard)``, when given, is every model's step."""
    torch.set_num_threads(1)
    out = {}
    for name, alg, hints, opts in CASES:
        b = _batch(3, opts.get("feat_dim", 0) > 0)
        traj = run_icp(b, TeacherConfig(algorithm=alg, hints=hints, max_iterations=4, p1i_chunks=2))
        torch.manual_seed(0)
        model = NARModel(NARConfig(hidden=16, max_iterations=4, **opts))
        if step_fn is not None:
            model._step = types.MethodType(step_fn, model)
        params0 = [p.detach().clone() for p in model.parameters()]
        rec = {f"init{i}": p for i, p in enumerate(params0)}
        model.eval()
        rec.update({f"pre_roll_{k}": v for k, v in model.rollout(b, 6).items()})
        model.train()
        opt = torch.optim.Adam(model.parameters(), 1e-2)
        losses = []
        g = torch.Generator().manual_seed(7)
        for step in range(3):
            loss, metrics = model.training_loss(b, traj, tf_prob=0.5, generator=g)
            opt.zero_grad()
            loss.backward()
            if step == 0:
                rec.update({f"grad{i}": p.grad.detach().clone() for i, p in enumerate(model.parameters())
                            if p.grad is not None})
            opt.step()
            losses.append(metrics)
        model.eval()
        r = model.rollout(b, 6)
        r2 = model.rollout(b, n_steps=torch.tensor([1, 2, 3, 4]))
        rec.update({f"param{i}": p.detach().clone() for i, p in enumerate(model.parameters())})
        rec.update({f"loss{s}_{k}": torch.tensor(v, dtype=torch.float64) for s, m in enumerate(losses) for k, v in m.items()})
        rec.update({f"roll_{k}": v for k, v in r.items()})
        rec.update({f"last_{k}": v for k, v in r2.items()})
        rec.update({f"traj_{k}": v for k, v in traj.to_dict().items() if isinstance(v, torch.Tensor)})
        out[name] = rec
    return out


if __name__ == "__main__":
    torch.save(outputs(), sys.argv[1])
