"""bench.perf.learned runs and reports what it says: one-pair latency beside the batched throughput."""
import pytest


@pytest.mark.slow  # paper-size models on a CPU: tens of seconds
def test_latency_and_throughput_side_by_side(capsys):
    from bench.perf.learned import main

    out = main(["--methods", "dcp", "naricp_p2pv1_plus", "--pairs", "2", "--points", "16", "--repeats", "1",
                "--throughput", "4", "--profile", "0"])
    for name in ("dcp", "naricp_p2pv1_plus"):
        r = out["methods"][name]
        assert r["s_per_pair"] > 0 and r["pairs_per_s"] > 0
        assert r["batch_speedup"] == pytest.approx(r["s_per_pair"] * r["pairs_per_s"])
    assert out["methods"]["naricp_p2pv1_plus"]["steps"] > 2  # never stops: its full max_steps
    assert capsys.readouterr().out.strip().splitlines()[-1].startswith('{"benchmark": "learned"')
