"""Held-out mixed speeds (``selfimitate reproduce mixed_speeds``): the speed bins and the committed
report against its CSVs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from selfimitate_jax.io import read_rows_csv
from selfimitate_jax.reproductions import mixed_speeds

RESULTS = Path(__file__).resolve().parents[1] / "results"


def _read(name, texts, ints):
    return read_rows_csv(RESULTS / name, texts, ints)


def test_bins_split_by_own_speed_and_the_one_before():
    rows = [dict(index=0, speed=1.5, prev_speed=-1.0, acc_start=50.0, acc_end=60.0),   # first: "all" only
            dict(index=1, speed=1.2, prev_speed=3.5, acc_start=80.0, acc_end=90.0),    # after a faster one
            dict(index=2, speed=1.9, prev_speed=1.2, acc_start=100.0, acc_end=100.0),  # within 1
            dict(index=3, speed=4.0, prev_speed=1.9, acc_start=70.0, acc_end=75.0)]    # 4.0 is in 3-4
    out = {(b["bin"], b["which"]): b for b in mixed_speeds.binned(rows)}
    assert set(out) == {("1–2", "all"), ("1–2", "after a faster one (by > 1)"), ("1–2", "after one within 1"),
                        ("3–4", "all"), ("3–4", "after a slower one (by > 1)")}
    assert out[("1–2", "all")]["n"] == 3 and out[("1–2", "all")]["acc_start"] == pytest.approx(230 / 3)
    assert out[("1–2", "after a faster one (by > 1)")]["acc_end"] == 90.0
    assert out[("3–4", "after a slower one (by > 1)")]["n"] == 1


def test_committed_mixed_speeds_report_is_made_from_its_csvs(tmp_path):
    rows = _read("mixed_speeds.csv", ("condition", "group"), ("seed", "segments", "actions", "frames"))
    actions = _read("mixed_speeds_actions.csv", ("group", "label"), ("seed", "index", "frames"))
    mixed = [r for r in rows if r["condition"] == "mixed"]
    assert len(mixed) == len(mixed_speeds.SEEDS) * len(mixed_speeds.GROUPS)
    assert len(rows) - len(mixed) == len(mixed_speeds.GROUPS) * len(mixed_speeds.TABLE3_SPEEDS)
    assert len(actions) == 30 * len(mixed)
    assert all(mixed_speeds.LO <= a["speed"] <= mixed_speeds.HI for a in actions)
    # the speeds are the spec's draw: the same seed gives the same speeds in both groups
    for seed in mixed_speeds.SEEDS:
        drawn = mixed_speeds.mixed_spec("fixed", seed).speeds()
        for group in mixed_speeds.GROUPS:
            got = [a["speed"] for a in actions if (a["group"], a["seed"]) == (group, seed)]
            assert got == pytest.approx(drawn, abs=1e-4)
    mixed_speeds.write(rows, actions, tmp_path, "selfimitate reproduce mixed_speeds")
    for name in ("mixed_speeds.md", "mixed_speeds.csv", "mixed_speeds_actions.csv"):
        assert (tmp_path / name).read_text() == (RESULTS / name).read_text(), name


def test_committed_imitation_on_mixed_speeds_covers_every_action_at_every_rho():
    """results/imitation_mixed_speeds*.csv: the imitation experiment on the same episodes, every action
    imitated by the default library (per-action rows) and at each ρ of the grid (per-ρ rows), the two
    agreeing at the default ρ."""
    from selfimitate_jax import library
    from selfimitate_jax.reproductions import imitation
    from selfimitate_jax.sim import ACTION_LABELS

    rows = _read("imitation_mixed_speeds.csv", ("label", "model_label"), ())
    per_rho = _read("imitation_mixed_speeds_rho.csv", ("fallen",), ())
    rho0 = float(library.default_params().rho)
    assert sorted(r["label"] for r in rows) == sorted(ACTION_LABELS)
    assert all(r["rho"] == pytest.approx(rho0) for r in rows)
    assert sorted(r["rho"] for r in per_rho) == pytest.approx(sorted(imitation.RHO_GRID))
    at0 = next(r for r in per_rho if r["rho"] == pytest.approx(rho0))
    assert at0["actions"] == 30 and at0["upright"] == sum(r["upright"] for r in rows)
    assert at0["joint_mse_mean"] == pytest.approx(np.mean([r["joint_mse"] for r in rows]), rel=1e-4)
