#!/usr/bin/env bash
# The paper preset of the NAR-*ICP "+" models against their teachers, for one GPU
# (hidden 256, 10,000 steps, batch 8). Not run yet: no GPU has been lent to this project.
#   scripts/gpu_paper.sh [OUT]     writes OUT/mlflow.db and the rendered report to OUT/reports
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-reports/gpu_paper}"
mkdir -p "$OUT"
TORCH_SPEC="${TORCH_SPEC:-skip}" scripts/install.sh
python -c "import torch; assert torch.cuda.is_available(), 'no CUDA device'; print(torch.cuda.get_device_name(0))"
.venv/bin/bench run experiment=ground_truth_step preset=paper device=cuda workdir="$OUT" progress=false \
  > "$OUT/result.json" 2> >(tee "$OUT/run.log" >&2)
.venv/bin/bench report --workdir "$OUT" --out "$OUT/reports"
