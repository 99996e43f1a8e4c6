#!/usr/bin/env bash
# Sourced by the device scripts (device_run.sh, device_determinism.sh): headless EGL from the carried
# .gl/*.deb, the Python packages from the carried wheels/, the project's environment variables and the
# XLA flags. Expects the repository root as the working directory, $OUT and $LOG set, and say() defined.
# Headless EGL: GL loaders into /, the NVIDIA EGL vendor file if it is where the image keeps it.
if ls .gl/*.deb >/dev/null 2>&1; then
  for f in .gl/*.deb; do dpkg -x "$f" / || say "dpkg -x $f failed"; done
  ldconfig || true
else
  say "no .gl/*.deb carried: EGL may be missing"
fi
export MUJOCO_GL=egl PYOPENGL_PLATFORM=egl
if [ -f /usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json ]; then
  export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
fi

# Python packages from the carried wheels only (no network there).
SITE=/tmp/site
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target "$SITE" \
  wheels/*.whl >>"$LOG" 2>&1 || say "pip install from wheels/ FAILED (see above)"
export PYTHONPATH="$SITE:$PWD${PYTHONPATH:+:$PYTHONPATH}"
export SELFIMITATE_CACHE=/tmp/selfimitate_cache SELFIMITATE_NO_PROGRESS=1 PYTHONUNBUFFERED=1
export XLA_PYTHON_CLIENT_PREALLOCATE=false

python3 - >>"$LOG" 2>&1 <<'EOF' || say "import check FAILED"
import jax, mujoco
try:
    import scipy  # mujoco.mjx imports it at module top; the image's torch stack normally has it
    print("scipy", scipy.__version__)
except ImportError:
    print("scipy MISSING: mujoco.mjx will not import (carry its wheel)")
from mujoco import mjx  # noqa: F401
print("import check: mujoco", mujoco.__version__, "jax", jax.__version__, jax.devices())
try:
    import cv2  # noqa: F401
    print("cv2 present")
except ImportError:
    print("cv2 absent: gpu_pipeline.py uses its INTER_AREA block-mean shim")
EOF
tail -3 "$LOG"

# XLA flags the MJX documentation recommends on GPU; dropped if this XLA rejects them.
FLAGS="--xla_gpu_triton_gemm_any=true"
# GPU_DETERMINISTIC=1: XLA's deterministic ops, so that a sweep repeats bit for bit from one process to
# the next (measured: MJX's simulation does not otherwise; ≈ 20 % more time to simulate). Off by default
# here, where speed is what is measured.
if [ "${GPU_DETERMINISTIC:-0}" = 1 ]; then FLAGS="$FLAGS --xla_gpu_deterministic_ops=true"; fi
if XLA_FLAGS="$FLAGS" python3 -c "import jax; jax.numpy.zeros(1).block_until_ready()" >/dev/null 2>&1; then
  export XLA_FLAGS="$FLAGS"
else
  say "XLA rejected $FLAGS: running without"
fi
say "XLA_FLAGS=${XLA_FLAGS:-}"

