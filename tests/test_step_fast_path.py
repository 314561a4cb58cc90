"""The NAR-*ICP step's fast paths (issue 28) change no number beyond 1e-6: the model's step against the
step as it was computed before them (bench/perf/reference_step.py, that code kept), in outputs and in
the gradients of every parameter and every input, over the model's code paths (padded and unpadded,
both graphs, every processor family, both pointer heads and both position decoders).

In float32 every output and gradient is held to 1e-6 except one: the moved source that
``hint_positions="procrustes"`` fits through the decoded correspondences. An untrained model's
correspondences are near uniform, so the weighted fit is near degenerate and turns their float32
rounding (held to 1e-6 here) into ~1e-5 in its rotation; it is held to 2e-5. In float64 the two steps
agree to 1e-10 everywhere, the fit included: they compute the same function, and in float32 differ only
in rounding."""
from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from bench.data.synthetic import DEFAULTS, make_split
from bench.methods.naricp.graph import HintState, initial_state
from bench.methods.naricp.model import NARConfig, NARModel
from bench.perf.reference_step import reference_step
from bench.perf.roofline import step_loss

torch.set_num_threads(1)

#: the paper's configuration (bench/conf/base/naricp.yaml) and the options that take other code paths
PAPER = dict(pointer_head="clrs", pdist_unit="nn", hint_positions="procrustes", out_positions="pointer",
             stop_loss="categorical", use_pos=False, plus=True)
CASES = {
    "paper": PAPER,
    "paper_unpadded": dict(PAPER, _padded=False),
    "additive_regressed": dict(plus=True),
    "src_to_tgt_two_rounds_descriptors": dict(PAPER, direction="src_to_tgt", msg_passing_steps=2, descriptor_k=3,
                                              descriptor_edges=True),
    "mean_aggregation": dict(PAPER, aggregation="mean"),
    "pgn": dict(PAPER, processor="pgn"),
    "mpnn_mask_decoder": dict(processor="mpnn", adj_decoder="mask", use_pos=True),
    "bipartite": dict(PAPER, graph="bipartite"),
    "gatv2": dict(PAPER, processor="gatv2", heads=2),
}


def _inputs(cfg: NARConfig, padded: bool, dtype=torch.float32):
    mode = {"mode": "mask"} if padded else {"mode": "repeat"}
    b = make_split(dict(DEFAULTS, num_points=10, rotation_max_deg=30.0, translation_max_m=5.0, overlap=0.7,
                        fixed_nodes=mode), 3, 1, "t").batch(slice(0, 3))
    b = b.replace(src=b.src.to(dtype), tgt=b.tgt.to(dtype))
    assert bool((~b.src_mask).any()) == padded
    torch.manual_seed(0)
    model = NARModel(cfg).to(dtype)
    ctx = model._context(b)
    leaf = lambda t: None if t is None else t.detach().requires_grad_()  # noqa: E731
    ctx = replace(ctx, static=leaf(ctx.static), static_edges=leaf(ctx.static_edges))
    g = torch.Generator().manual_seed(3)
    state = initial_state(b, ctx.scale, cfg.direction)
    # a fed-back state (soft hint_repred_mode: gradients through every hint), not the one-hot initial one
    state = HintState(**{f: (getattr(state, f) + 0.1 * torch.rand(getattr(state, f).shape, generator=g))
                         .requires_grad_() for f in state.__dataclass_fields__})
    hidden = torch.randn(b.batch_size, b.src.shape[1] + b.tgt.shape[1], cfg.hidden, generator=g, dtype=dtype)
    hidden.requires_grad_()
    return model, ctx, state, hidden


def _run(step, model, ctx, state, hidden, hard):
    model.zero_grad(set_to_none=True)
    leaves = [t for t in (ctx.static, ctx.static_edges, hidden, *(getattr(state, f) for f in state.__dataclass_fields__))
              if t is not None]
    for t in leaves:
        t.grad = None
    new_hidden, dec = step(model, ctx, state, hidden, hard)
    out = {"hidden": new_hidden, "weights": dec.weights, **{f"v_{k}": v for k, v in dec.values.items()},
           **{f"l_{k}": v for k, v in dec.logits.items()}}
    step_loss(new_hidden, dec).backward()
    out.update({f"grad_{n}": p.grad for n, p in model.named_parameters() if p.grad is not None})
    out.update({f"grad_input{i}": t.grad for i, t in enumerate(leaves) if t.grad is not None})
    return {k: v.detach().clone() for k, v in out.items()}


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("hard", [False, True])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_the_step_equals_the_step_before_the_fast_paths(case, hard, dtype):
    opts = dict(CASES[case])
    padded = opts.pop("_padded", True)
    cfg = NARConfig(hidden=16, **opts)
    model, ctx, state, hidden = _inputs(cfg, padded, dtype)
    fast = _run(lambda m, *a: m._step(*a), model, ctx, state, hidden, hard)
    ref = _run(reference_step, model, ctx, state, hidden, hard)
    assert set(fast) == set(ref)
    assert any(k.startswith("grad_processor.") for k in fast) and any(k.startswith("grad_input") for k in fast)
    for k, v in ref.items():
        tol = 1e-10 if dtype == torch.float64 else 2e-5 if (k, cfg.hint_positions) == ("v_src_h", "procrustes") else 1e-6
        torch.testing.assert_close(fast[k], v, atol=tol, rtol=tol, msg=lambda m, k=k: f"{case} {k}: {m}")


@pytest.mark.parametrize("opts", [dict(PAPER, grad_checkpoint=True), dict(PAPER, hint_repred_mode="soft"),
                                  dict(plus=True, graph="bipartite")], ids=["checkpointed", "soft", "bipartite"])
def test_a_whole_sequence_trains_the_same(opts):
    """The training loss over a teacher's sequence (teacher forcing, fed-back hints, the ground-truth step, the
    per-step checkpoints of the paper preset) and its gradients, with the fast step and with the one before.
    In float64, so that the Procrustes fit's conditioning (above) does not enter: the same function."""
    from bench.icp import TeacherConfig, run_icp
    from bench.perf.reference_step import reference_step

    b = make_split(dict(DEFAULTS, num_points=10, rotation_max_deg=30.0, translation_max_m=5.0, overlap=0.7,
                        fixed_nodes={"mode": "mask"}), 3, 2, "t").batch(slice(0, 3))
    b = b.replace(src=b.src.double(), tgt=b.tgt.double(), T_gt=b.T_gt.double())
    traj = run_icp(b, TeacherConfig(algorithm="p2p_icp", hints="P12", max_iterations=4))
    res = {}
    for name in ("fast", "reference"):
        torch.manual_seed(0)
        model = NARModel(NARConfig(hidden=16, max_iterations=4, **opts)).double()
        if name == "reference":
            model._step = reference_step.__get__(model)
        loss, _ = model.training_loss(b, traj, tf_prob=0.5, generator=torch.Generator().manual_seed(7))
        loss.backward()
        res[name] = [loss.detach(), *(p.grad for p in model.parameters() if p.grad is not None)]
    assert len(res["fast"]) == len(res["reference"]) > 20
    for a, r in zip(res["fast"], res["reference"]):
        torch.testing.assert_close(a, r, atol=1e-10, rtol=1e-10)


def test_the_pointer_heads_maximum_has_torchs_gradient_ties_and_nans_included():
    from bench.methods.naricp.decoders import _Maximum

    g = torch.Generator().manual_seed(0)
    a = torch.randn(2, 1, 5, 4, generator=g)
    b = torch.randn(2, 3, 5, 4, generator=g)
    b[0, 1, 2] = a[0, 0, 2]  # ties
    b[1, 2, 3, 1] = float("nan")
    up = torch.randn(2, 3, 5, 4, generator=g)
    for fn in (torch.maximum, _Maximum.apply):
        x, y = a.clone().requires_grad_(), b.clone().requires_grad_()
        fn(x, y).backward(up)
        if fn is torch.maximum:
            ref = (fn(a, b), x.grad, y.grad)
        else:
            for got, want in zip((fn(a, b), x.grad, y.grad), ref):
                torch.testing.assert_close(got, want, atol=0, rtol=0, equal_nan=True)
