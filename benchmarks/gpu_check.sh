#!/usr/bin/env bash
# The GPU figures of docs/performance.md in one prepared run (for a session lent a device):
#
#   bash benchmarks/gpu_check.sh OUT_DIR        # about 8 minutes on one H100
#
# 1. `lcetaichi bench --arch gpu` (the parallel path: one launch a step, gather assembly) at
#    rows 4, 8, 16 in float64 and float32;
# 2. one row of the aperture diagram (8 widths at 52.9 mW/cm^2, explicit-draft preset) on the GPU as
#    one batch of 8 strips, and 2 of its points one at a time, for points per hour;
# 3. the same 2 points on the CPU, as the baseline measured on the same machine.
# A step that fails does not stop the others.  The runs go to $WORK (default /tmp/gpu_check);
# OUT_DIR gets 8 files (the device tool brings back at most 8): times.txt, gpu.txt, bench.json,
# bench.txt, the three sweeps' results as CSV, and logs.txt (the tail of every step's log).
#
# The device image (Python 3.12) has numpy, scipy, imageio, matplotlib, rich and colorama but
# not Taichi: carry it as wheels (59 MB with the 2 MB tree, under the 64 MiB limit).  Here:
#   echo /.whl/ >> .git/info/exclude
#   python3 -m pip download --no-deps --only-binary=:all: --python-version 3.12 \
#     --implementation cp --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 \
#     --platform manylinux2014_x86_64 -d .whl taichi==1.7.4 dill
# then run(command="PYTHONUNBUFFERED=1 bash benchmarks/gpu_check.sh $OUT", carry=[".whl"],
# timeout_s=600).  Without .whl the script uses whatever Taichi the machine has.
set -u
OUT=${1:?usage: gpu_check.sh OUT_DIR}
WORK=${WORK:-/tmp/gpu_check}
mkdir -p "$OUT" "$WORK"
PY=${PYTHON:-python3}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$OUT/gpu.txt" 2>&1
if ls .whl/*.whl > /dev/null 2>&1; then
  $PY -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site \
    .whl/*.whl > "$WORK/install.log" 2>&1 || echo "wheel install failed" >> "$WORK/install.log"
fi
export PYTHONPATH="$PWD:/tmp/site${PYTHONPATH:+:$PYTHONPATH}"  # the package from this tree
ROW="stages.1.width_um=100,171,243,314,386,457,529,600"
FIXED=(--set stages.1.intensity_mW_cm2=52.9)
timed() {  # name, command...: wall seconds into OUT/times.txt
  local name=$1; shift
  local t0=$SECONDS
  "$@" > "$WORK/$name.log" 2>&1; local rc=$?
  echo "$name rc=$rc wall_s=$((SECONDS - t0))" | tee -a "$OUT/times.txt"
}
timed bench-gpu $PY -m lcetaichi bench --arch gpu --rows 4,8,16 --float 64,32 --repeats 3 --out "$WORK/bench-gpu"
timed sweep-gpu-batch8 $PY -m lcetaichi sweep scenes/aperture-300um-45mW.toml --preset explicit-draft --arch gpu \
  --workers 1 --batch 8 --quiet --force --out "$WORK/sweep-gpu-batch8" "${FIXED[@]}" --grid "$ROW"
timed sweep-gpu-single2 $PY -m lcetaichi sweep scenes/aperture-300um-45mW.toml --preset explicit-draft --arch gpu \
  --workers 1 --quiet --force --out "$WORK/sweep-gpu-single2" "${FIXED[@]}" --grid "stages.1.width_um=100,314"
timed sweep-cpu-single2 $PY -m lcetaichi sweep scenes/aperture-300um-45mW.toml --preset explicit-draft \
  --workers 1 --quiet --force --out "$WORK/sweep-cpu-single2" "${FIXED[@]}" --grid "stages.1.width_um=100,314"
cp "$WORK/bench-gpu/bench.json" "$WORK/bench-gpu/bench.txt" "$OUT/" 2>/dev/null
for name in sweep-gpu-batch8 sweep-gpu-single2 sweep-cpu-single2; do
  cp "$WORK/$name/results.csv" "$OUT/$name.csv" 2>/dev/null
done
for f in "$WORK"/*.log; do echo "== $f"; tail -n 20 "$f"; done > "$OUT/logs.txt" 2>&1
cat "$OUT/times.txt"
