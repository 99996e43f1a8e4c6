"""Sweep throughput: the batched, compiled grid against the sequential NumPy references, same grid.

    python benchmarks/sweep.py [--config sweeps/fig10.toml] [--numpy-points 3] [--repeats 3] [--json OUT]

Both sides learn the same segments (Inc-KSFA segments of the config's episodes at each (σ, τ)):

- **batched**: :func:`selfimitate_jax.sweep.learn_program` — one jit-compiled program, the grid points
  a vmapped (and, with several devices, sharded) batch axis; timed after a warm-up call (compilation
  excluded and reported separately), median of ``--repeats``;
- **NumPy**: :func:`selfimitate_jax.reference.library.learn_segments` + ``summarize`` for one grid point
  after the other, as a sequential implementation would run them. It is slow, so only
  ``--numpy-points`` points are timed (spread over the grid) and the per-point median is multiplied by
  the grid size; the printed ratio says so.

The shared ζ stage is not part of either number (it is computed once per (episode, σ) in both designs).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", type=Path, default=ROOT / "sweeps" / "fig10.toml")
    ap.add_argument("--numpy-points", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = ap.parse_args(argv)

    import jax
    import jax.numpy as jnp

    from selfimitate_jax import library
    from selfimitate_jax.reference import library as ref
    from selfimitate_jax.runtime import enable_compilation_cache
    from selfimitate_jax.sweep import (build_tables, compute_zeta, detect_segments, learn_program, load_episodes,
                                       sigma_tau_axes)
    from selfimitate_jax.sweep_config import grid_points, load_config

    enable_compilation_cache()
    cfg = load_config(args.config)
    episodes = load_episodes(cfg, show_progress=False)
    sigmas, taus = sigma_tau_axes(cfg)
    zetas, turns = compute_zeta(episodes, sigmas, show_progress=False)
    tables = build_tables(episodes, [seg for z in zetas for seg in detect_segments(z, turns, taus)])
    grid = grid_points(cfg.rho, cfg.gamma, taus, sigmas)
    n = len(grid["rho"])
    key = np.repeat(np.arange(len(tables)), len(cfg.gamma) * len(cfg.rho))

    lib_cfg = library.default_config(dim=tables[0].segs.shape[-1])
    program, num_dev, (grid_sh, rep_sh) = learn_program(lib_cfg)
    pad = int(np.ceil(n / num_dev) * num_dev)
    idx = np.concatenate([np.arange(n), np.full(pad - n, n - 1)])
    put = lambda x, dt, sh: jax.device_put(jnp.asarray(x, dt), sh)  # noqa: E731
    inputs = (put(grid["rho"][idx], jnp.float32, grid_sh), put(grid["gamma"][idx], jnp.float32, grid_sh),
              put(key[idx], jnp.int32, grid_sh),
              put(np.stack([t.segs for t in tables]), jnp.float32, rep_sh),
              put(np.stack([t.valid for t in tables]), bool, rep_sh),
              put(np.stack([t.mask for t in tables]), bool, rep_sh))
    t0 = time.perf_counter()
    jax.block_until_ready(program(*inputs))
    first_call = time.perf_counter() - t0
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(program(*inputs))
        times.append(time.perf_counter() - t0)
    batched = statistics.median(times)

    picks = np.unique(np.linspace(0, n - 1, min(args.numpy_points, n)).round().astype(int))
    np_times, checks = [], []
    for g in picks:
        t = tables[key[g]]
        segs = [t.segs[i][t.valid[i]] for i in range(len(t.mask)) if t.mask[i]]
        t0 = time.perf_counter()
        models, assignment, _ = ref.learn_segments(segs, rho=float(grid["rho"][g]), gamma=float(grid["gamma"][g]),
                                                   num_models=lib_cfg.num_models, capacity=lib_cfg.tgarm.capacity,
                                                   cov_floor=lib_cfg.tgarm.cov_floor)
        summary = ref.summarize(models, assignment, segs)
        np_times.append(time.perf_counter() - t0)
        checks.append((int(summary["num_nodes"]), int(np.asarray(out.num_nodes)[g])))
    per_point = statistics.median(np_times)
    numpy_total = per_point * n
    result = {
        "config": str(args.config.relative_to(ROOT) if args.config.is_relative_to(ROOT) else args.config),
        "platform": jax.devices()[0].platform, "device": str(jax.devices()[0]), "num_devices": num_dev,
        "host": platform.processor() or platform.machine(), "cpu_count": os.cpu_count(),
        "grid_points": n, "segment_table_shape": list(tables[0].segs.shape),
        "batched_s": batched, "batched_first_call_s": first_call,
        "batched_points_per_s": n / batched,
        "numpy_points_timed": len(picks), "numpy_per_point_s": per_point, "numpy_grid_s_extrapolated": numpy_total,
        "ratio_vs_numpy": numpy_total / batched,
        "num_nodes_numpy_vs_batched": checks,
    }
    print(f"grid: {n} points ({args.config.name}), segments table {tuple(tables[0].segs.shape)}, "
          f"{num_dev} {result['platform']} device(s)")
    print(f"batched JAX : {batched:8.3f} s for the grid  ({n / batched:8.2f} points/s; first call incl. "
          f"compile {first_call:.1f} s; median of {args.repeats})")
    print(f"NumPy ref   : {per_point:8.3f} s per point (median of {len(picks)} points) -> "
          f"{numpy_total:8.1f} s for the grid (extrapolated)")
    print(f"ratio       : {numpy_total / batched:8.1f}x   (nodes numpy vs batched at the timed points: {checks})")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
