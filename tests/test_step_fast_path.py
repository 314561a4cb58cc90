"""The NAR-*ICP step's fast paths (issue 28: split decoder weights instead of the concatenation, the
fused message layers, the one-product edge encoder) change no number beyond 1e-6: the model's step
against the step as it was computed before them (bench/perf/reference_step.py, that code kept), in
outputs and in the gradients of every parameter and every input, over the model's code paths (padded
and unpadded, both graphs, every processor family, both pointer heads and both position decoders)."""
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


def _inputs(cfg: NARConfig, padded: bool):
    mode = {"mode": "mask"} if padded else {"mode": "repeat"}
    b = make_split(dict(DEFAULTS, num_points=10, rotation_max_deg=30.0, translation_max_m=5.0, overlap=0.7,
                        fixed_nodes=mode), 3, 1, "t").batch(slice(0, 3))
    assert bool((~b.src_mask).any()) == padded
    torch.manual_seed(0)
    model = NARModel(cfg)
    ctx = model._context(b)
    leaf = lambda t: None if t is None else t.detach().requires_grad_()  # noqa: E731
    ctx = replace(ctx, static=leaf(ctx.static), static_edges=leaf(ctx.static_edges))
    g = torch.Generator().manual_seed(3)
    state = initial_state(b, ctx.scale, cfg.direction)
    # a fed-back state (soft hint_repred_mode: gradients through every hint), not the one-hot initial one
    state = HintState(**{f: (getattr(state, f) + 0.1 * torch.rand(getattr(state, f).shape, generator=g))
                         .requires_grad_() for f in state.__dataclass_fields__})
    hidden = torch.randn(b.batch_size, b.src.shape[1] + b.tgt.shape[1], cfg.hidden, generator=g).requires_grad_()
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
def test_the_step_equals_the_step_before_the_fast_paths(case, hard):
    opts = dict(CASES[case])
    padded = opts.pop("_padded", True)
    model, ctx, state, hidden = _inputs(NARConfig(hidden=16, **opts), padded)
    fast = _run(lambda m, *a: m._step(*a), model, ctx, state, hidden, hard)
    ref = _run(reference_step, model, ctx, state, hidden, hard)
    assert set(fast) == set(ref)
    assert any(k.startswith("grad_processor.") for k in fast) and any(k.startswith("grad_input") for k in fast)
    for k, v in ref.items():
        torch.testing.assert_close(fast[k], v, atol=1e-6, rtol=1e-6, msg=lambda m, k=k: f"{case} {k}: {m}")
