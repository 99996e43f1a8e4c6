# The A/B of results/gpu/ab_nonfinite_h200_2026-12-25.log (results/benchmarks.md): the package before the
# non-finite guard of tgarm / library (56fbd24^) against 56fbd24, alternating, on one warm GPU. Made with
#   git archive 56fbd24^ selfimitate_jax | tar -x -C abtest/old && cp -r assets sweeps abtest/old/
# and run from the checkout as GPU_DETERMINISTIC=1 bash abtest/ab.sh (wheels/ and .gl/ carried).
# A/B on one warm GPU: the sweep's learning stage before and after the non-finite guard (56fbd24).
set -u
OUT=${OUT:-/tmp/ab}; mkdir -p "$OUT"; LOG="$OUT/ab.log"; : > "$LOG"
say() { echo "== $*" | tee -a "$LOG"; }
source benchmarks/device_env.sh
ROOT="$PWD"
for i in 1 2 3; do  # the first of each compiles
  for v in old new; do
    # stdin scripts put the working folder first on sys.path: run the old one from its own copy
    if [ $v = old ]; then cd abtest/old; else cd "$ROOT"; fi
    python3 - "$v" "$i" <<'PY' 2>>"$LOG" | tee -a "$LOG"
import json, sys
import selfimitate_jax
from selfimitate_jax.runtime import enable_compilation_cache
from selfimitate_jax.sweep import run_sweep
from selfimitate_jax.sweep_config import load_config
enable_compilation_cache()
v, i = sys.argv[1], sys.argv[2]
out = f"/tmp/ab_{v}_{i}"
run_sweep(load_config("sweeps/vigilance.toml"), out, restart=True, show_progress=False)
m = json.load(open(f"{out}/meta.json"))
print(v, i, selfimitate_jax.__file__, "learn_s %.2f zeta_s %.2f episodes_s %.2f wall %.2f"
      % (m["learn_s"], m["zeta_s"], m["episodes_s"], m["wall_time_s"]))
PY
  done
done
cd "$ROOT"
python3 - <<'PY' | tee -a "$LOG"
import csv
rows = {v: list(csv.DictReader(open(f"/tmp/ab_{v}_3/results.csv"))) for v in ("old", "new")}
diff = {k for a, b in zip(rows["old"], rows["new"]) for k in a if a[k] != b[k]}
print("rows", len(rows["old"]), len(rows["new"]), "columns differing:", sorted(diff))
PY
cp /tmp/ab_new_3/results.csv "$OUT/new_results.csv"
