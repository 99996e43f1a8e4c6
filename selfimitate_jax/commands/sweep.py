"""Run a grid of ρ × γ × τ × σ over simulated episodes as batched, compiled programs.

The grid is a TOML file (see sweeps/vigilance.toml and sweeps/fig10.toml; keys are documented in
selfimitate_jax/sweep_config.py). Results go to DIR/results.csv (one row per grid point) and
DIR/meta.json (versions, device, config, wall time). Each finished chunk is saved atomically: rerunning
a killed sweep with the same command resumes it; a changed config is refused unless --restart is given.
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "sweep"
HELP = "run a ρ×γ×τ×σ grid (TOML) as batched, sharded programs; resumable"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", type=Path, help="grid config (TOML), e.g. sweeps/vigilance.toml")
    p.add_argument("--out", type=Path, required=True, help="output folder (results.csv, meta.json, chunks/)")
    p.add_argument("--restart", action="store_true",
                   help="discard results already in --out (needed when the config changed)")
    p.add_argument("--devices", type=int, default=None,
                   help="shard the grid over the first N of jax.devices() (default: all)")
    p.add_argument("--chunk-size", type=int, default=None, help="grid points per compiled call (overrides the config)")


def run(args: argparse.Namespace) -> int:
    import dataclasses

    import jax

    from selfimitate_jax.errors import InputError
    from selfimitate_jax.sweep import run_sweep
    from selfimitate_jax.sweep_config import load_config

    cfg = load_config(args.config)
    _say_bridge_gaps(cfg.rule)
    if args.chunk_size is not None:
        if args.chunk_size < 1:
            raise InputError(f"--chunk-size must be >= 1, got {args.chunk_size}")
        cfg = dataclasses.replace(cfg, chunk_size=args.chunk_size)
    if args.devices is not None and not 1 <= args.devices <= len(jax.devices()):
        raise InputError(f"--devices {args.devices} must be in [1, {len(jax.devices())}]: this machine has "
                         f"{len(jax.devices())} device(s)")
    if args.out.exists() and not args.out.is_dir():
        raise InputError(f"--out {args.out} exists and is not a folder")
    path = run_sweep(cfg, args.out, restart=args.restart, num_devices=args.devices)
    print(f"wrote {path}")
    return 0


def _say_bridge_gaps(rule: tuple) -> None:
    """One stderr line where the config's [segmentation] turns the bridge on with a join gap too short for
    every gap it bridges to show a rest (:func:`~selfimitate_jax.boundaries.short_join_gap`; simulated
    episodes are 30 fps, so the energy's lag is the stated one)."""
    import sys

    from selfimitate_jax import boundaries

    p = boundaries.to_python(boundaries.replace_params(boundaries.default_params(), **dict(rule)))  # as the sweep
    why = boundaries.short_join_gap(p["bridge"], p["bridge_rest"], p["join_gap"])
    if why:
        print(f"selfimitate sweep: warning: {why}", file=sys.stderr)
