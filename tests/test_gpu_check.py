"""scripts/gpu_check.sh, the GPU check of issue 28, on its CPU path (CI has no GPU): the script runs the module,
which trains and times both cells at a small size and writes its JSON and Markdown."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow  # two trainings and a subprocess: about a minute on a loaded 2-core machine
def test_the_gpu_check_runs_on_its_cpu_path_and_writes_its_figures(tmp_path):
    env = {**os.environ, "SKIP_INSTALL": "1", "PYTHON": sys.executable, "DEVICES": "cpu", "PRESET": "quick",
           "STEPS": "2", "OMP_NUM_THREADS": "1"}
    out = tmp_path / "gpu"
    p = subprocess.run([str(ROOT / "scripts" / "gpu_check.sh"), str(out), "--pairs", "2", "--repeats", "1",
                        "--points", "16"], env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    last = json.loads(p.stdout.strip().splitlines()[-1])
    assert last == json.loads((out / "gpu_check.json").read_text())
    assert last["devices"] == ["cpu"] and set(last["methods"]) == {"naricp_p2pv2_plus", "dcp"}
    for per in last["methods"].values():
        c = per["cpu"]
        assert c["fit_s_per_step"] > 0 and c["s_per_pair"] > 0 and c["params"] > 0
    nar = last["methods"]["naricp_p2pv2_plus"]["cpu"]
    assert nar["steps"] > 2  # its stop head never fires: the full max_steps
    assert "| `dcp` |" in (out / "gpu_check.md").read_text()


def test_asking_for_cuda_where_there_is_none_says_what_to_do():
    torch = pytest.importorskip("torch")
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    from bench.api import BenchError
    from bench.perf.gpu_check import main

    with pytest.raises(BenchError, match="no CUDA device.*--devices cpu"):
        main(["--devices", "cuda", "--out", "/nonexistent"])
