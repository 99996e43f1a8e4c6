"""Held-out mixed speeds (``selfimitate reproduce mixed_speeds``): the speed bins and the committed
report against its CSVs."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from selfimitate_jax.reproductions import mixed_speeds

RESULTS = Path(__file__).resolve().parents[1] / "results"


def _read(name, texts, ints):
    with open(RESULTS / name, newline="") as f:
        return [{k: v if k in texts else int(v) if k in ints else float(v) for k, v in r.items()}
                for r in csv.DictReader(f)]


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
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec

    for seed in mixed_speeds.SEEDS:
        drawn = EpisodeSpec(ACTION_LABELS, mixed_speeds.LO, "fixed", seed=seed, speed_max=mixed_speeds.HI).speeds()
        for group in mixed_speeds.GROUPS:
            got = [a["speed"] for a in actions if (a["group"], a["seed"]) == (group, seed)]
            assert got == pytest.approx(drawn, abs=1e-4)
    mixed_speeds.write(rows, actions, tmp_path, "selfimitate reproduce mixed_speeds")
    for name in ("mixed_speeds.md", "mixed_speeds.csv", "mixed_speeds_actions.csv"):
        assert (tmp_path / name).read_text() == (RESULTS / name).read_text(), name
