"""Figures drawn from sweep results (matplotlib, headless)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from selfimitate_jax.errors import InputError
from selfimitate_jax.io import atomic_path

PAPER_RHO = 0.85  # the paper's chosen vigilance (§6), marked on Fig. 10


def results_path(path: str | Path) -> Path:
    """A sweep's ``results.csv``: ``path`` itself, or inside ``path`` where it is the sweep's folder."""
    path = Path(path)
    return path / "results.csv" if path.is_dir() else path


def read_results(path: str | Path) -> dict[str, np.ndarray]:
    path = results_path(path)
    if not path.exists():
        raise InputError(f"{path} does not exist (run `selfimitate sweep CONFIG --out DIR` first)")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise InputError(f"{path} has no rows")
    missing = {"rho", "gamma", "compression_ratio", "mse"} - set(rows[0])
    if missing:
        raise InputError(f"{path} is not a sweep result (missing columns {sorted(missing)})")
    return {k: np.asarray([float(r[k]) for r in rows]) for k in rows[0]}


def axis_values(results: dict[str, np.ndarray], key: str) -> list[float]:
    """The distinct finite values of column ``key`` in the results' order (the config's); [] if none."""
    if key not in results:
        return []
    out: list[float] = []
    for v in results[key]:
        if np.isfinite(v) and not any(np.isclose(v, u) for u in out):
            out.append(float(v))
    return out


def select_tau_sigma(results: dict[str, np.ndarray], tau: float | None = None,
                     sigma: float | None = None) -> tuple[np.ndarray, dict[str, float]]:
    """The rows of one (τ, σ): the given values, else each axis' first (the config's order). Returns the
    row mask and the values drawn (only the axes the results hold).

    Raises:
      InputError: a τ or σ the results do not hold (the message lists those they do).
    """
    sel = np.ones(len(results["rho"]), bool)
    chosen = {}
    for key, want in (("tau", tau), ("sigma", sigma)):
        values = axis_values(results, key)
        if not values:
            if want is not None:
                raise InputError(f"--{key} {want:g}: these results have no {key} axis (segments from the "
                                 "ground truth)")
            continue
        pick = values[0] if want is None else next((v for v in values if np.isclose(v, want)), None)
        if pick is None:
            raise InputError(f"--{key} {want:g} is not in the results ({key}: "
                             f"{', '.join(f'{v:g}' for v in values)})")
        sel &= np.isclose(results[key], pick)
        chosen[key] = pick
    return sel, chosen


def plot_fig10(results: dict[str, np.ndarray], out: str | Path, *, title: str | None = None,
               tau: float | None = None, sigma: float | None = None) -> Path:
    """Compression ratio (eq. 29) and MSE against vigilance ρ, one line per γ (the paper's Fig. 10).

    Left: the compression ratio. Right: the map MSE (each learned frame against the node that learned it,
    solid; column ``mse_nodes``) and the DESIGN.md MSE along the Viterbi path (dashed; column ``mse``),
    on a log scale. Results without ``mse_nodes`` (older sweeps) draw the Viterbi MSE alone. Where the
    results hold several τ or σ, the given ``tau`` / ``sigma`` are drawn, else the first of each (the
    config's order; :func:`select_tau_sigma`), and the others are left to the CSV.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sel, chosen = select_tau_sigma(results, tau, sigma)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10.0, 4.6), dpi=120)
    gammas = np.unique(results["gamma"][sel])
    colors = plt.cm.viridis(np.linspace(0.0, 0.8, len(gammas)))
    for g, c in zip(gammas, colors):
        m = sel & np.isclose(results["gamma"], g)
        order = np.argsort(results["rho"][m])
        rho = results["rho"][m][order]
        ax1.plot(rho, results["compression_ratio"][m][order], "-o", color=c, ms=4, label=f"γ = {g:g} rad²")
        if "mse_nodes" in results:
            ax2.plot(rho, results["mse_nodes"][m][order], "-o", color=c, ms=4,
                     label=f"map (learning node), γ = {g:g}")
        ax2.plot(rho, results["mse"][m][order], "--s", color=c, ms=3, alpha=0.7,
                 label=f"Viterbi path, γ = {g:g}")
    for ax in (ax1, ax2):
        ax.axvline(PAPER_RHO, color="0.4", ls=":", lw=1)
        ax.set_xlabel("vigilance ρ")
        ax.grid(alpha=0.25)
    ax1.text(PAPER_RHO, ax1.get_ylim()[1], " ρ = 0.85", va="top", ha="left", fontsize=8, color="0.3")
    ax1.set_ylabel("compression ratio (samples / nodes, eq. 29)")
    ax1.legend(fontsize=7, frameon=False)
    ax2.set_ylabel("mean squared error (rad²)")
    ax2.set_yscale("log")
    ax2.legend(fontsize=6.5, frameon=False, ncol=1 if len(gammas) < 4 else 2)
    extra = [f"{key}={value:g}" for key, value in chosen.items()]
    fig.suptitle(title or "Compression ratio and MSE against vigilance (cf. paper Fig. 10)"
                 + (f" — {', '.join(extra)}" if extra else ""), fontsize=9)
    fig.tight_layout()
    out = Path(out)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return out
