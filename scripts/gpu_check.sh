#!/usr/bin/env bash
# The GPU check of issue 28: the install, then one NAR-*ICP model and DCP at their paper sizes on the GPU and on
# the CPU, side by side (a short training, then the paper's timing, one pair per call), in under 8 minutes on one
# CUDA GPU. Writes OUT/gpu_check.json and OUT/gpu_check.md (default reports/gpu).
#   scripts/gpu_check.sh [OUT]            on a CUDA machine (TORCH_SPEC=skip keeps the machine's own torch build)
#   DEVICES=cpu PRESET=quick scripts/gpu_check.sh OUT --pairs 2   the CPU path alone (what CI tests)
# Arguments after OUT go to python -m bench.perf.gpu_check.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-reports/gpu}"
shift || true
mkdir -p "$OUT"
DEVICES="${DEVICES:-cuda cpu}"
PRESET="${PRESET:-paper}"
STEPS="${STEPS:-50}"
if [ "${SKIP_INSTALL:-0}" != 1 ]; then
  TORCH_SPEC="${TORCH_SPEC:-skip}" scripts/install.sh
fi
PY="${PYTHON:-.venv/bin/python}"
# shellcheck disable=SC2086
timeout "${TIMEOUT_S:-480}" "$PY" -m bench.perf.gpu_check --devices $DEVICES --preset "$PRESET" --steps "$STEPS" \
  --out "$OUT" "$@" 2> >(tee "$OUT/run.log" >&2)
