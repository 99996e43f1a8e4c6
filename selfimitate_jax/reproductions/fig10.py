"""Fig. 10: compression ratio and MSE against vigilance ρ (the README's main job).

Runs sweeps/fig10.toml end to end (simulate → render → Inc-KSFA → TGAR-HMM over the ρ × γ grid) into
results/fig10_sweep/, then writes results/fig10_compression.png and results/fig10_compression.csv.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

from selfimitate_jax.io import atomic_path
from selfimitate_jax.runtime import package_file

NAME = "fig10"
HELP = "compression ratio and MSE against vigilance ρ (paper Fig. 10); the README's main job"


def run(args) -> list[Path]:
    from selfimitate_jax.figures import plot_fig10, read_results
    from selfimitate_jax.sweep import run_sweep
    from selfimitate_jax.sweep_config import load_config

    cfg_path = package_file("sweeps", "fig10.toml")
    cfg = load_config(cfg_path)
    if getattr(args, "quick", False):
        import dataclasses

        cfg = dataclasses.replace(cfg, rho=cfg.rho[::3], gamma=cfg.gamma[:1])
    out: Path = args.out
    sweep_dir = out / "fig10_sweep"
    t0 = time.perf_counter()
    results = run_sweep(cfg, sweep_dir, restart=True)
    csv_path = out / "fig10_compression.csv"
    with atomic_path(csv_path) as tmp:
        shutil.copyfile(results, tmp)
    png = plot_fig10(read_results(results), out / "fig10_compression.png")
    print(f"fig10: {time.perf_counter() - t0:.1f} s")
    return [csv_path, png, sweep_dir / "meta.json"]
