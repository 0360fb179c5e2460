#!/usr/bin/env bash
# The CUDA checks in one short run, for a GPU machine whose Python already has torch (CUDA build)
# and taichi: the `gpu` test marker (simulator, env, debug training on CUDA), the CUDA
# throughput at 4,096-65,536 envs, and one update of the `cpu` and `paper` presets on CUDA,
# eager and compiled (CUDA graphs). Logs and results go to $OUT (default bench/results).
#
#     bash bench/gpu_check.sh
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-bench/results}
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/gpu_info.txt"
python3 -m pip install -q --no-deps --no-build-isolation -e . || exit 1
python3 -m pytest -m gpu tests/test_gpu.py -q -rA 2>&1 | tee "$OUT/gpu_tests.log"
python3 bench/throughput.py --arch cuda --envs 4096 16384 65536 --no-mujoco --seconds 3 \
  2>&1 | tee "$OUT/gpu_throughput.log"
cp bench/results/throughput_cuda.json bench/results/throughput_cuda.md "$OUT/" 2>/dev/null
for case in cpu cpu-compile paper paper-compile; do
  python3 bench/train_speed.py --case "$case" --device cuda --updates 20 2>&1 | tail -1 \
    | tee -a "$OUT/gpu_train_speed.jsonl"
done
true
