#!/usr/bin/env bash
# Is the sweep's front end (simulation, rendering, Inc-KSFA ζ, segments) the same bits from one process
# to the next on this machine? Three runs of benchmarks/gpu_determinism.py, each with its own empty
# episode cache: A and B with the XLA flags device_env.sh sets, C also with XLA's autotuning off.
# Writes $OUT/determinism.log and $OUT/run_{a,b,c}.json. Extra arguments go to gpu_determinism.py.
#
#   bash benchmarks/device_determinism.sh --config sweeps/vigilance.toml
set -u
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/gpu_determinism_out}
mkdir -p "$OUT"
LOG="$OUT/determinism.log"
: > "$LOG"
say() { echo "== $*" | tee -a "$LOG"; }
say "host: $(nproc) CPUs; $(nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>&1 | head -1)"
source benchmarks/device_env.sh
BASE_FLAGS=${XLA_FLAGS:-}
for run in a b c; do
  flags=$BASE_FLAGS
  [ "$run" = c ] && flags="$BASE_FLAGS --xla_gpu_autotune_level=0"
  say "run $run: XLA_FLAGS=$flags"
  SELFIMITATE_CACHE="/tmp/determinism_cache_$run" XLA_FLAGS="$flags" \
    python3 benchmarks/gpu_determinism.py --out "$OUT/run_$run.json" "$@" >>"$LOG" 2>&1 || say "run $run FAILED"
  grep -h '"episodes_s"\|"zeta_s"' "$OUT/run_$run.json" 2>/dev/null | tr -d '\n' | tee -a "$LOG"; echo | tee -a "$LOG"
done
say "A against B (same flags)"; python3 benchmarks/gpu_determinism.py --compare "$OUT/run_a.json" "$OUT/run_b.json" | tee -a "$LOG"
say "A against C (autotuning off)"; python3 benchmarks/gpu_determinism.py --compare "$OUT/run_a.json" "$OUT/run_c.json" | tee -a "$LOG"
