"""Held-out repeats (``selfimitate reproduce repeats``): which pass a segment belongs to, the report
writer, and the committed report against its CSV."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from selfimitate_jax.io import read_rows_csv
from selfimitate_jax.reproductions import repeats

RESULTS = Path(__file__).resolve().parents[1] / "results"
INTS, TEXTS = ("pass", "segments", "actions", "admitted", "replaced", "capacity", "frames"), ("group",)


def test_a_segment_belongs_to_the_pass_its_start_falls_in():
    np.testing.assert_array_equal(repeats.pass_of([[3, 9], [10, 20], [21, 40], [41, 50]], 20), [1, 1, 2, 2])
    assert repeats.pass_of([], 20).shape == (0,)


def test_report_table_per_pass(tmp_path):
    base = dict(group="fixed", speed=2.5, err_start=1.0, err_end=2.0, actions=30, capacity=256, frames=2000)
    rows = [dict(base, **{"pass": 1}, acc_start=90.0, acc_end=92.0, f1=0.8, segments=32, admitted=250, replaced=0),
            dict(base, **{"pass": 2}, acc_start=91.0, acc_end=93.0, f1=0.9, segments=31, admitted=260, replaced=10)]
    csv_path, md_path = repeats.write(rows, tmp_path, "cmd")
    assert csv_path.read_text().splitlines()[0] == ",".join(repeats.FIELDS)
    md = md_path.read_text()
    assert "| 1 | 90.00 | 92.00 | 0.800 | 1.7100 | 32 | 250 | 0 |" in md
    assert "| 2 | 91.00 | 93.00 | 0.900 | 1.8200 | 31 | 260 | 10 |" in md


def _committed_rows():
    return read_rows_csv(RESULTS / "repeats.csv", TEXTS, INTS)


def test_committed_repeats_report_is_made_from_its_csv(tmp_path):
    rows = _committed_rows()
    assert len(rows) == len(repeats.GROUPS) * len(repeats.SPEEDS) * repeats.PASSES
    repeats.write(rows, tmp_path, "selfimitate reproduce repeats")
    assert (tmp_path / "repeats.md").read_text() == (RESULTS / "repeats.md").read_text()
    assert (tmp_path / "repeats.csv").read_text() == (RESULTS / "repeats.csv").read_text()


def test_committed_repeats_dictionary_is_full_and_replacing_in_the_second_pass():
    """What the report says of the state: after the second pass the dictionary holds its capacity and has
    replaced atoms (the stream is longer than the dictionary), and the count only grows."""
    rows = _committed_rows()
    for first, second in zip(rows[::2], rows[1::2]):
        assert (first["pass"], second["pass"]) == (1, 2)
        assert second["admitted"] > first["admitted"] and second["replaced"] >= first["replaced"]
        assert second["admitted"] - second["replaced"] == second["capacity"]
        assert second["frames"] > first["frames"]
