#!/usr/bin/env bash
# Build the GPU machine's environment from carried files and run benchmarks/gpu_pipeline.py, in one call.
#
# Expects, in the repository root: wheels/ (py3.12 wheels: mujoco, mujoco_core, mujoco_mjx and their
# pure-Python needs; installed with --no-index --no-deps) and .gl/ (Debian GL loader .debs for headless
# EGL). Writes everything under $OUT: gpu_pipeline.log (this whole output), benchmarks.json,
# benchmarks.md, sweep_results.csv, sweep_meta.json. Extra arguments go to gpu_pipeline.py.
#
#   bash benchmarks/device_run.sh            # full size (about 8 minutes)
#   bash benchmarks/device_run.sh --tiny     # smoke test
set -u
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/gpu_pipeline_out}
mkdir -p "$OUT"
LOG="$OUT/gpu_pipeline.log"
: > "$LOG"
say() { echo "== $*" | tee -a "$LOG"; }

say "host: $(nproc) CPUs; $(python3 -V 2>&1); $(nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>&1 | head -1)"

source benchmarks/device_env.sh

# SIGINT at the limit: the script records the stage in flight as interrupted and still prints its table.
set -o pipefail
timeout -s INT -k 20 "${GPU_PIPELINE_LIMIT_S:-530}" python3 benchmarks/gpu_pipeline.py --out "$OUT" "$@" 2>&1 | tee -a "$LOG"
rc=$?
say "gpu_pipeline.py exit status $rc; files in $OUT: $(ls "$OUT" | tr '\n' ' ')"
exit $rc
