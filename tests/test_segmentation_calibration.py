"""The package's segmentation defaults are the ones the committed calibration chose."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

RESULTS = Path(__file__).resolve().parents[1] / "results" / "segmentation_calibration.csv"


def test_package_defaults_are_the_calibrated_choice():
    """The committed calibration keeps the package's Inc-KSFA setting and its stage-1 decision point by
    its own rule (`choose`): the setting is a row of the grid whose best decision point is
    STAGE1_DECISION, and no row beats that row's score by more than the re-run margin. (The rule's
    second question, the lead with the reversal cue, is asked only past the margin; the CSV does not
    hold it, so a re-run kept by the cue alone would fail here, and its report's Chosen line names why.)"""
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    rows = cal.read_rows(RESULTS)
    assert len(rows) == len(cal.ksfa_settings())
    defaults = cal.package_defaults()
    mine = [r for r in rows if all(r[k] == pytest.approx(v, rel=1e-6) for k, v in defaults["ksfa"].items())]
    assert len(mine) == 1
    for key in cal.DECISION_GRID:
        assert mine[0][key] == pytest.approx(cal.STAGE1_DECISION[key], rel=1e-6), key
    stage1 = dict(ksfa=defaults["ksfa"], decision=cal.STAGE1_DECISION)
    chosen, _, _ = cal.choose(rows, stage1, mine[0]["objective"])
    assert cal.same_setting(chosen, stage1)


def test_package_decision_rule_is_the_start_calibrations_choice():
    """Stage 2 (results/start_calibration.csv) chose the package's decision rule, start lead included."""
    from selfimitate_jax.reproductions import segmentation_calibration as cal
    from selfimitate_jax.reproductions import start_calibration as stage2

    chosen = stage2.read_chosen(RESULTS.with_name("start_calibration.csv"))
    defaults = cal.package_defaults()["decision"]
    assert set(chosen) == set(defaults)
    for key, value in defaults.items():
        assert chosen[key] == pytest.approx(value, rel=1e-6), key


def test_signed_start_errors_leave_out_shared_boundaries():
    from selfimitate_jax.reproductions.start_calibration import signed_start_errors

    # true: [10, 20], [30, 40] after a pause, [41, 50] sharing its boundary; detected 2 late, 1 early, 0
    got = signed_start_errors([[12, 20], [29, 40], [41, 50]], [10, 30, 41], [20, 40, 50])
    assert got.tolist() == [2, -1]


def test_choose_keeps_the_defaults_within_the_margin_and_reopens_beyond_it():
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    defaults = cal.package_defaults()
    other = dict(ksfa={**defaults["ksfa"], "lag": defaults["ksfa"]["lag"] + 1}, decision=defaults["decision"])
    row = dict(**other["ksfa"], **other["decision"], objective=1.5)
    chosen, best, kept = cal.choose([row], defaults, 1.5 - cal.REOPEN_MARGIN / 2)
    assert kept and cal.same_setting(chosen, defaults) and cal.same_setting(best, other)
    chosen, _, kept = cal.choose([row], defaults, 1.5 - 2 * cal.REOPEN_MARGIN)
    assert not kept and cal.same_setting(chosen, other)



def test_a_rerun_reopens_only_when_the_point_leads_with_the_cue_too():
    """Stages 1 and 2 score their grids with the reversal cue off; the package decides with it, so a
    re-run's best replaces the defaults only if it leads by more than the margin both ways."""
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    m = cal.REOPEN_MARGIN
    assert cal.reopens(2 * m, 2 * m)
    assert not cal.reopens(2 * m, m / 2)  # a lead the cue takes away (a merge the cue splits)
    assert not cal.reopens(m / 2, 2 * m)
    assert not cal.reopens(m, 2 * m)  # "more than" the margin, as choose without the cue
    from selfimitate_jax import boundaries

    # the cue as the package decides with it: make_params' default threshold, the other values kept
    cued = cal.with_cue(dict(tau=0.2, start_lead=3))
    assert cued["reversal"] == pytest.approx(float(boundaries.default_params().reversal))
    assert cued["reversal"] > -1 and (cued["tau"], cued["start_lead"]) == (0.2, 3)


def test_stage1_choose_asks_the_cue_only_past_the_margin():
    """Stage 1's rule with the cue (``lead_with_cue``): asked for the best setting only when its lead
    without the cue is past the margin; a lead the cue takes away keeps the defaults."""
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    m = cal.REOPEN_MARGIN
    defaults = cal.package_defaults()
    other = dict(ksfa={**defaults["ksfa"], "rank": defaults["ksfa"]["rank"] + 16}, decision=defaults["decision"])
    row = dict(**other["ksfa"], **other["decision"], objective=1.5)
    asked = []

    def lead(value):
        return lambda best: asked.append(best) or value

    chosen, _, kept = cal.choose([row], defaults, 1.5 - m / 2, lead(2 * m))
    assert kept and cal.same_setting(chosen, defaults) and not asked  # within the margin: not asked
    chosen, _, kept = cal.choose([row], defaults, 1.5 - 2 * m, lead(m / 2))
    assert kept and cal.same_setting(chosen, defaults)
    assert len(asked) == 1 and cal.same_setting(asked[0], other)  # asked about the grid's best
    chosen, _, kept = cal.choose([row], defaults, 1.5 - 2 * m, lead(2 * m))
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


@pytest.mark.lenient_promotion  # simulates its two-action episode in MJX when it is not cached
def test_quick_start_calibration_runs(tmp_path):
    """Stage 2 end to end on the two-action episode and a 2-value grid: its CSV names one chosen point
    that read_chosen gives back with every decision parameter."""
    from types import SimpleNamespace

    from selfimitate_jax.reproductions import start_calibration as stage2

    paths = stage2.run(SimpleNamespace(out=str(tmp_path), quick=True))
    assert [p.name for p in paths] == ["start_calibration.csv", "start_calibration.md"]
    with open(paths[0], newline="") as f:
        rows = list(csv.DictReader(f))
    assert sum(r["chosen"] == "1" for r in rows) == 1
    assert set(stage2.read_chosen(paths[0])) == set(stage2.grid())
    assert "Chosen:" in paths[1].read_text()


def test_reversal_default_is_the_reversal_calibrations_best():
    """The package's reversal threshold (boundaries.REVERSAL_THRESHOLD, make_params' default) is the one the
    committed results/reversal_calibration.csv scored best; stages 1 and 2 keep scoring with it off."""
    from selfimitate_jax import boundaries
    from selfimitate_jax.reproductions import segmentation_calibration as cal
    from selfimitate_jax.reproductions import reversal_calibration as rc

    assert rc.read_best(RESULTS.with_name("reversal_calibration.csv")) == pytest.approx(boundaries.REVERSAL_THRESHOLD)
    assert float(boundaries.default_params().reversal) == pytest.approx(boundaries.REVERSAL_THRESHOLD)
    assert "reversal" not in cal.package_defaults()["decision"]
    assert np.all(np.asarray(cal.batched_params([cal.STAGE1_DECISION]).reversal) == -1.0)


@pytest.mark.lenient_promotion  # simulates its two-action episode in MJX when it is not cached
def test_quick_reversal_calibration_runs(tmp_path):
    """The reversal calibration end to end on the two-action episode and 4 thresholds: one best row,
    read back by read_best, the cue off among the rows."""
    from types import SimpleNamespace

    from selfimitate_jax.reproductions import reversal_calibration as rc

    paths = rc.run(SimpleNamespace(out=str(tmp_path), quick=True))
    assert [p.name for p in paths] == ["reversal_calibration.csv", "reversal_calibration.md"]
    with open(paths[0], newline="") as f:
        rows = list(csv.DictReader(f))
    assert sum(r["best"] == "1" for r in rows) == 1 and any(float(r["reversal"]) == -1 for r in rows)
    assert rc.read_best(paths[0]) in [float(r["reversal"]) for r in rows]
    assert "Best: reversal" in paths[1].read_text()


@pytest.mark.lenient_promotion  # simulates its two-action episode in MJX when it is not cached
def test_quick_bridge_calibration_runs(tmp_path):
    """The bridge calibration end to end on the two-action episode and 4 grid points: the bridge off
    first, one best row, read back by read_best; a bridge point scored without the motion energy is
    refused rather than scored as off."""
    from types import SimpleNamespace

    from selfimitate_jax.reproductions import bridge_calibration as bc
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    paths = bc.run(SimpleNamespace(out=str(tmp_path), quick=True))
    assert [p.name for p in paths] == ["bridge_calibration.csv", "bridge_calibration.md"]
    with open(paths[0], newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 5 and float(rows[0]["bridge"]) == 0 and sum(r["best"] == "1" for r in rows) == 1
    best = bc.read_best(paths[0])
    assert any((float(r["bridge"]), int(r["bridge_rest"])) == (best["bridge"], best["bridge_rest"]) for r in rows)
    assert "Best: bridge" in paths[1].read_text()
    series = cal.zeta_series(cal.calibration_specs(True), **cal.package_defaults()["ksfa"], turn=True)
    with pytest.raises(ValueError, match="need series with the motion energy"):
        cal.score_grid(series, cal.batched_params(bc.points()[1:2]), 1)


def test_bridge_calibrations_off_row_is_stage_3s_choice():
    """The committed stage 4 scores, with the bridge off, exactly what stage 3 chose on the same series
    (results/reversal_calibration.csv's best row): the bridge off leaves the rule as it was. Its best
    point is a bridge, which stays off by default until the reports are made with it (its notes)."""
    from selfimitate_jax import boundaries
    from selfimitate_jax.reproductions import bridge_calibration as bc

    with open(RESULTS.with_name("bridge_calibration.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    with open(RESULTS.with_name("reversal_calibration.csv"), newline="") as f:
        stage3 = next(r for r in csv.DictReader(f) if r["best"] == "1")
    off = rows[0]
    assert float(off["bridge"]) == 0
    for key in ("acc_start", "acc_end", "f1", "objective", "missed", "segments"):
        assert float(off[key]) == pytest.approx(float(stage3[key]), abs=1e-4), key
    assert bc.read_best(RESULTS.with_name("bridge_calibration.csv")) == bc.CHOSEN and bc.CHOSEN["bridge"] > 0
    assert float(boundaries.default_params().bridge) == 0
