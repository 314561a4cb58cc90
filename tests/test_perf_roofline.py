"""bench.perf.roofline counts a NAR-*ICP step's FLOPs as torch's own counter does, and the message
layers' as their shapes say; the fast step does the reference step's FLOPs; each product timed alone
runs on operands of the recorded shapes and strides."""
from __future__ import annotations

import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode

from bench.perf.reference_step import reference_step
from bench.perf.roofline import _operand, record, setup, step_loss, time_matmuls

torch.set_num_threads(1)
FAST = {"fast": lambda m, *a: m._step(*a), "reference": reference_step}


@pytest.fixture(scope="module")
def quick():
    return setup("naricp_p2pv2_plus", "quick", 12, 2)


def _forward(model, ctx, state, hidden, step, train):
    model.zero_grad(set_to_none=True)
    if train:
        return step_loss(*step(model, ctx, state, hidden, False))
    with torch.no_grad():
        step(model, ctx, state, hidden, True)


@pytest.mark.parametrize("train", [True, False])
def test_the_flops_are_torchs_count_and_the_fast_step_does_the_same_work(quick, train):
    model, ctx, state, hidden = quick
    total = {}
    for name, step in FAST.items():
        calls = record(model, lambda: _forward(model, ctx, state, hidden, step, train), train)
        with FlopCounterMode(display=False) as fc:
            loss = _forward(model, ctx, state, hidden, step, train)
            if train:
                loss.backward()
        # torch's counter has no in-place product (the fast decoders accumulate their edge blocks with addmm_)
        in_place = sum(c.flops for c in calls if c.op.endswith("_"))
        assert sum(c.flops for c in calls) == fc.get_total_flops() + in_place
        assert (in_place > 0) == (name == "fast")
        total[name] = sum(c.flops for c in calls)
        assert {c.phase for c in calls} == ({"forward", "backward"} if train else {"forward"})
    assert total["fast"] == total["reference"]


def test_the_message_layers_flops_are_their_shapes(quick):
    model, ctx, state, hidden = quick
    B, N, M, H = ctx.src_s.shape[0], ctx.src_s.shape[1], ctx.tgt_s.shape[1], model.cfg.hidden
    L = N + M
    calls = record(model, lambda: _forward(model, ctx, state, hidden, FAST["fast"], False), False)
    got = sum(c.flops for c in calls if c.part == "processor.messages")
    mlp = 2 * (2 * B * L * L * H * H)  # two H x H layers on the (B, L, L, H) messages
    ends = 2 * (2 * B * L * (2 * H) * H)  # m_recv and m_send on z = [nodes, hidden]
    cross = 2 * B * N * M * H * H  # m_e on the source-target edges
    graph = 2 * B * H * H + 2 * H * H  # m_g, and m_e on the absent edge (its bias)
    assert got == mlp + ends + cross + graph
    assert sum(c.flops for c in calls if c.part == "encoders") > 0
    assert sum(c.flops for c in calls if c.part == "decoders") > 0


def test_operands_have_the_recorded_strides_and_timing_is_positive():
    a = _operand((5, 3), (1, 5))  # a transposed (3, 5) matrix
    b = _operand((7,), (0,))  # a broadcast bias
    assert a.shape == (5, 3) and a.stride() == (1, 5) and b.stride() == (0,)
    x = torch.randn(6, 4)
    model = torch.nn.ModuleDict({"decoders": torch.nn.Linear(4, 3)})
    calls = record(model, lambda: model["decoders"](x).sum(), True)
    fwd = [c for c in calls if c.phase == "forward"]
    assert [(c.op, c.part, c.flops) for c in fwd] == [("addmm", "decoders", 2 * 6 * 4 * 3)]
    assert fwd[0].args == (((3,), (1,)), ((6, 4), (4, 1)), ((4, 3), (1, 4)))  # bias, x, the weight transposed
    assert [c.op for c in calls if c.phase == "backward"] == ["mm"]  # the weight's gradient (x needs none)
    assert all(t > 0 for t in (time_matmuls(calls, 1), time_matmuls(calls, 1, out=True)))
