"""Imitation on held-out mixed speeds: the ``imitation`` experiment on episodes whose actions each have
their own peak speed, drawn from 1.0–4.0 rad/s (``reproduce mixed_speeds``' episodes: seeds 0, 1, 2 ×
fixed / fluid, noise 0.01).

The same action is then demonstrated at three different speeds across the episodes of a group, and a
TGAR-HMM (left-to-right with self-loops) must absorb the time warp; everything else as ``selfimitate
reproduce imitation`` (Inc-KSFA segments at its defaults, libraries along the same ρ grid, the
true-segment reference, recognition, batched MJX imitation). Writes results/imitation_mixed_speeds.csv
and results/imitation_mixed_speeds_rho.csv (same columns as imitation.csv / imitation_rho.csv).
--quick: one episode.
"""

from __future__ import annotations

from pathlib import Path

NAME = "imitation_mixed_speeds"
HELP = "the imitation experiment on episodes whose actions each have their own speed (1-4 rad/s)"


def run(args) -> list[Path]:
    from selfimitate_jax.reproductions import imitation, mixed_speeds

    quick = bool(getattr(args, "quick", False))
    seeds, groups = ((0,), ("fixed",)) if quick else (mixed_speeds.SEEDS, mixed_speeds.GROUPS)
    specs = [mixed_speeds.mixed_spec(g, s) for s in seeds for g in groups]
    return imitation.run_on(args, specs, stem="imitation_mixed_speeds", preview=False, keep_library=False)
