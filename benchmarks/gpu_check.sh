#!/usr/bin/env bash
# The GPU figures of docs/performance.md in one prepared run (for a session lent a device):
#
#   bash benchmarks/gpu_check.sh OUT_DIR        # about 8 minutes on one H100
#
# 1. `lcetaichi bench --arch gpu` (the parallel path: one launch a step, gather assembly) at
#    rows 4, 8, 16 in float64 and float32;
# 2. one row of the aperture diagram (8 widths at 52.9 mW/cm^2, draft preset) on the GPU as
#    one batch of 8 strips, and 2 of its points one at a time, for points per hour;
# 3. the same 2 points on the CPU, as the baseline measured on the same machine.
# Every step writes into OUT_DIR; a step that fails does not stop the others.
set -u
OUT=${1:?usage: gpu_check.sh OUT_DIR}
mkdir -p "$OUT"
PY=${PYTHON:-python3}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$OUT/gpu.txt" 2>&1
$PY -m pip install -q . > "$OUT/install.log" 2>&1 || echo "install failed" >> "$OUT/install.log"
ROW="stages.1.width_um=100,171,243,314,386,457,529,600"
FIXED=(--set stages.1.intensity_mW_cm2=52.9)
timed() {  # name, command...: wall seconds into OUT/times.txt
  local name=$1; shift
  local t0=$SECONDS
  "$@" > "$OUT/$name.log" 2>&1; local rc=$?
  echo "$name rc=$rc wall_s=$((SECONDS - t0))" | tee -a "$OUT/times.txt"
}
timed bench-gpu $PY -m lcetaichi bench --arch gpu --rows 4,8,16 --float 64,32 --repeats 3 --out "$OUT/bench-gpu"
timed sweep-gpu-batch8 $PY -m lcetaichi sweep scenes/aperture-300um-45mW.toml --preset draft --arch gpu \
  --workers 1 --batch 8 --quiet --force --out "$OUT/sweep-gpu-batch8" "${FIXED[@]}" --grid "$ROW"
timed sweep-gpu-single2 $PY -m lcetaichi sweep scenes/aperture-300um-45mW.toml --preset draft --arch gpu \
  --workers 1 --quiet --force --out "$OUT/sweep-gpu-single2" "${FIXED[@]}" --grid "stages.1.width_um=100,314"
timed sweep-cpu-single2 $PY -m lcetaichi sweep scenes/aperture-300um-45mW.toml --preset draft \
  --workers 1 --quiet --force --out "$OUT/sweep-cpu-single2" "${FIXED[@]}" --grid "stages.1.width_um=100,314"
cat "$OUT/times.txt"
