"""Draw a figure from sweep results.

fig10: compression ratio (eq. 29) and MSE against vigilance ρ, one line per γ, ρ = 0.85 marked
(the paper's Fig. 10).
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "figure"
HELP = "draw a figure (fig10) from a sweep's results"
FIGURES = ("fig10",)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("figure", choices=FIGURES, help="which figure")
    p.add_argument("results", type=Path, help="a sweep output folder (or its results.csv)")
    p.add_argument("--out", type=Path, required=True, help="PNG file to write")
    p.add_argument("--tau", type=float, default=None,
                   help="the τ to draw where the sweep has several (default: its first)")
    p.add_argument("--sigma", type=float, default=None,
                   help="the σ to draw where the sweep has several (default: its first)")


def run(args: argparse.Namespace) -> int:
    import sys

    from selfimitate_jax.figures import axis_values, plot_fig10, read_results, results_path, select_tau_sigma
    from selfimitate_jax.io import check_writable

    check_writable(args.out, inputs=[results_path(args.results)])
    results = read_results(args.results)
    _, chosen = select_tau_sigma(results, args.tau, args.sigma)  # a τ / σ not in the results: one line
    path = plot_fig10(results, args.out, tau=args.tau, sigma=args.sigma)
    for key, value in chosen.items():
        others = [v for v in axis_values(results, key) if v != value]
        if others:
            print(f"figure: drew {key} {value:g}; the results also hold {key} "
                  f"{', '.join(f'{v:g}' for v in others)} (--{key} draws another)", file=sys.stderr)
    print(f"wrote {path}")
    return 0
