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


def run(args: argparse.Namespace) -> int:
    from selfimitate_jax.figures import plot_fig10, read_results, results_path
    from selfimitate_jax.io import check_writable

    check_writable(args.out, inputs=[results_path(args.results)])
    path = plot_fig10(read_results(args.results), args.out)
    print(f"wrote {path}")
    return 0
