"""The package's segmentation defaults are the ones the committed calibration chose."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

RESULTS = Path(__file__).resolve().parents[1] / "results" / "segmentation_calibration.csv"


def test_package_defaults_are_the_calibrated_choice():
    """The committed calibration keeps the package defaults by its own rule (`choose`): their Inc-KSFA
    setting is a row of the grid whose best decision point is their decision rule, and no row beats that
    row's score by more than the re-run margin."""
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    rows = cal.read_rows(RESULTS)
    assert len(rows) == len(cal.ksfa_settings())
    defaults = cal.package_defaults()
    mine = [r for r in rows if all(r[k] == pytest.approx(v, rel=1e-6) for k, v in defaults["ksfa"].items())]
    assert len(mine) == 1
    for key, value in defaults["decision"].items():
        assert mine[0][key] == pytest.approx(value, rel=1e-6), key
    chosen, _, _ = cal.choose(rows, defaults, mine[0]["objective"])
    assert cal.same_setting(chosen, defaults)


def test_choose_keeps_the_defaults_within_the_margin_and_reopens_beyond_it():
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    defaults = cal.package_defaults()
    other = dict(ksfa={**defaults["ksfa"], "lag": defaults["ksfa"]["lag"] + 1}, decision=defaults["decision"])
    row = dict(**other["ksfa"], **other["decision"], objective=1.5)
    chosen, best, kept = cal.choose([row], defaults, 1.5 - cal.REOPEN_MARGIN / 2)
    assert kept and cal.same_setting(chosen, defaults) and cal.same_setting(best, other)
    chosen, _, kept = cal.choose([row], defaults, 1.5 - 2 * cal.REOPEN_MARGIN)
    assert not kept and cal.same_setting(chosen, other)


@pytest.mark.lenient_promotion  # simulates its two-action episode in MJX when it is not cached
def test_quick_calibration_runs(tmp_path):
    """The target end to end on a two-action episode and a 2-value decision grid (files and columns)."""
    from types import SimpleNamespace

    from selfimitate_jax.reproductions import segmentation_calibration as cal

    paths = cal.run(SimpleNamespace(out=str(tmp_path), quick=True))
    assert [p.name for p in paths] == ["segmentation_calibration.csv", "segmentation_calibration.md"]
    with open(paths[0], newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1 and 0.0 <= float(rows[0]["f1"]) <= 1.0
    assert "Chosen:" in paths[1].read_text()
