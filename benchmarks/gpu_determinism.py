#!/usr/bin/env python
"""Is the sweep's front end the same bits from one process to the next? (run it twice and compare)

Loads the episodes of a sweep config as ``sweep.run_sweep`` does (``sweep.load_episodes``: simulation
and rendering, or the episode cache) and runs its Inc-KSFA stage (``sweep.compute_zeta``) and boundary
stage (``sweep.detect_segments``), then writes one JSON of SHA-256 digests — per episode of the
joints, of the frames, of ζ, of the motion cue, and of the segments per τ — plus the segment counts,
and whether the cue of the jitted, vmapped sweep path equals the eager one-episode-at-a-time
``boundaries.motion_turn`` bit for bit (``turn_jit_equals_eager``). Two runs with empty,
separate caches (``SELFIMITATE_CACHE``) on one machine say whether simulation, rendering or ζ vary
between processes; ``XLA_FLAGS=--xla_gpu_autotune_level=0`` in one of them says whether XLA's
autotuning is the cause.

    python benchmarks/gpu_determinism.py --config sweeps/vigilance.toml --out run_a.json
    python benchmarks/gpu_determinism.py --compare run_a.json run_b.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _digest(a) -> str:
    a = np.ascontiguousarray(np.asarray(a))
    return hashlib.sha256(a.dtype.str.encode() + str(a.shape).encode() + a.tobytes()).hexdigest()[:16]


def fingerprint(config: Path) -> dict:
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import boundaries, ksfa, sweep
    from selfimitate_jax import frames as frames_mod
    from selfimitate_jax.sweep_config import load_config

    cfg = load_config(config)
    t0 = time.perf_counter()
    episodes = sweep.load_episodes(cfg, False)
    t1 = time.perf_counter()
    sigmas, taus = sweep.sigma_tau_axes(cfg)  # as run_sweep
    zetas, turns = sweep.compute_zeta(episodes, sigmas, False)
    t2 = time.perf_counter()
    kcfg = ksfa.default_config()
    eager = [np.asarray(boundaries.motion_turn(jnp.asarray(frames_mod.preprocess(ep.frames, size=kcfg.frame_size)),
                                               kcfg.lag)) for ep in episodes]
    t3 = time.perf_counter()
    out = {"device": str(jax.devices()[0]), "xla_flags": os.environ.get("XLA_FLAGS", ""),
           "episodes_s": t1 - t0, "zeta_s": t2 - t1, "eager_turn_s": t3 - t2,
           "turn_jit_equals_eager": all(np.array_equal(a, b) for a, b in zip(turns, eager)),
           "turn_max_abs_diff": float(max(np.max(np.abs(a - b)) for a, b in zip(turns, eager))),
           "episodes": []}
    for e, ep in enumerate(episodes):
        row = {"spec": f"{ep.spec.group} {ep.spec.speed} rad/s seed {ep.spec.seed}",
               "joints": _digest(ep.joints), "frames": _digest(ep.frames), "turn": _digest(turns[e])}
        for s, z in zip(sigmas, zetas):
            row[f"zeta_sigma{s:g}"] = _digest(z[e])
        out["episodes"].append(row)
    for s, z in zip(sigmas, zetas):
        for t, segs in zip(taus, sweep.detect_segments(z, turns, taus, cfg.rule)):
            key = f"sigma{s:g}_tau{t:g}"
            out[f"segments_{key}"] = _digest(np.asarray([x for ep in segs for x in ep], np.int64).ravel())
            out[f"num_segments_{key}"] = int(sum(len(ep) for ep in segs))
    return out


def compare(a: dict, b: dict) -> list[str]:
    lines = []
    for i, (x, y) in enumerate(zip(a["episodes"], b["episodes"])):
        diff = [k for k in x if k != "spec" and x[k] != y.get(k)]
        lines.append(f"episode {i} ({x['spec']}): " + ("same" if not diff else "differs in " + ", ".join(diff)))
    for k in sorted(k for k in a if k.startswith(("segments_", "num_segments_", "turn_jit"))):
        lines.append(f"{k}: {a[k]} / {b.get(k)}" + ("" if a[k] == b.get(k) else "  DIFFERS"))
    return lines


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", type=Path, default=ROOT / "sweeps" / "vigilance.toml")
    p.add_argument("--out", type=Path)
    p.add_argument("--compare", nargs=2, type=Path, metavar=("A.json", "B.json"))
    args = p.parse_args()
    if args.compare:
        a, b = (json.loads(f.read_text()) for f in args.compare)
        print("\n".join(compare(a, b)))
        return 0
    res = fingerprint(args.config)
    text = json.dumps(res, indent=1)
    if args.out:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
