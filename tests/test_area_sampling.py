"""The area-sampling report (results/area_sampling.md): how it names its points, that the committed
report is made from its CSV, and a quick run end to end."""

from __future__ import annotations

import csv
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

RESULTS = Path(__file__).resolve().parents[1] / "results"


def _gains(**columns):
    """Gains over the defaults (point 0) for the calibration series and one check set."""
    names = {"cal_area": ("cal", "area"), "cal_centre": ("cal", "centre"),
             "check_area": ("check", "area"), "check_centre": ("check", "centre")}
    return {names[k]: np.asarray(v, float) for k, v in columns.items()}


def test_choose_names_the_calibration_best_and_the_even_candidate():
    """Point 1 gains most on the calibration's area picture but costs its centre picture more than the
    margin: not the calibration best (point 2 is). Point 2 loses a check set by more than the margin: not a
    candidate. Of points 3 and 4, which both hold on every check, 4's least gain is higher."""
    from selfimitate_jax.reproductions import area_sampling as a

    g = _gains(cal_area=[0, 0.09, 0.05, 0.02, 0.015], cal_centre=[0, -0.02, 0.0, 0.0, -0.005],
               check_area=[0, 0.03, -0.02, 0.01, 0.004], check_centre=[0, 0.0, 0.01, -0.008, 0.002])
    out = a.choose(g, "cal", ["check"])
    assert out["calibration best"] == 2 and out["clear"] == 3 and out["candidates"] == 2
    assert out["candidate"] == 4
    g["check", "centre"][3:] = -0.02  # now neither holds: no candidate
    assert a.choose(g, "cal", ["check"])["candidate"] is None


def test_the_grid_holds_the_package_defaults_once():
    from selfimitate_jax.reproductions import area_sampling as a

    points = a.grid_points()
    assert len(points) == int(np.prod([len(v) for v in a.GRID.values()]))
    i = a.defaults_index(points, a.GRID)
    assert points[i]["join_gap"] == 12 and points[i]["start_lead"] == 3
    with pytest.raises(ValueError, match="found 0"):
        a.defaults_index(a.grid_points({"tau": (0.2, 0.3)}), {"tau": (0.2, 0.3)})


def test_committed_area_sampling_report_is_made_from_its_csv():
    """The md is rebuilt from the CSV byte for byte, and the rebuild checks that the rows' named points
    are the ones their scores choose; every grid point has a row."""
    from selfimitate_jax.reproductions import area_sampling as a

    rows = a.read_rows(RESULTS / "area_sampling.csv")
    assert len(rows) == len(a.grid_points())
    text = a.markdown(rows, f"selfimitate reproduce {a.NAME}")
    assert text == (RESULTS / "area_sampling.md").read_text()
    roles = {role for r in rows for role in r["role"].split(", ") if role}
    assert "defaults" in roles and "calibration best" in roles
    held = [k for k in rows[0] if k.endswith(" | area") and any(r[k] == "" for r in rows)]
    assert len(held) == 3 and all(r[k] != "" for r in rows if r["role"] for k in held)


def test_the_md_refuses_rows_whose_roles_their_scores_do_not_choose():
    from selfimitate_jax.reproductions import area_sampling as a

    rows = a.read_rows(RESULTS / "area_sampling.csv")
    best = next(r for r in rows if "calibration best" in r["role"])
    other = next(r for r in rows if not r["role"])
    best["role"] = best["role"].replace("calibration best", "").strip(", ")
    other["role"] = "calibration best"
    with pytest.raises(ValueError, match="calibration best"):
        a.markdown(rows, "x")


@pytest.mark.lenient_promotion  # simulates its two-action episode in MJX when it is not cached
def test_quick_area_sampling_runs(tmp_path):
    """End to end on the two-action episode: both pictures scored at every point, the defaults named,
    and the area-sampled frames are not the centre-sampled ones."""
    from selfimitate_jax.reproductions import area_sampling as a
    from selfimitate_jax.reproductions import segmentation_calibration as cal
    from selfimitate_jax.sim import simulate

    paths = a.run(SimpleNamespace(out=str(tmp_path), quick=True))
    assert [p.name for p in paths] == ["area_sampling.csv", "area_sampling.md"]
    with open(paths[0], newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(a.grid_points(a.QUICK_GRID))
    assert all(0 < float(r[a.column("calibration series", p)]) <= 2 for r in rows for p in a.PICTURES)
    assert sum("defaults" in r["role"] for r in rows) == 1
    assert paths[1].read_text() == a.markdown(rows, f"selfimitate reproduce {a.NAME} --quick")
    ep = simulate(cal.calibration_specs(True)[0], progress=False)
    area = a.area_frames(ep)
    assert area.shape == ep.frames.shape and area.dtype == np.uint8
    assert 0 < np.mean(area != ep.frames) and np.abs(area.astype(int) - ep.frames).mean() < 8
