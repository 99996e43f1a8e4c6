"""The package's segmentation defaults are the ones the committed calibration chose."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

RESULTS = Path(__file__).resolve().parents[1] / "results" / "segmentation_calibration.csv"


def test_package_defaults_are_the_calibrated_choice():
    from selfimitate_jax import boundaries, ksfa
    from selfimitate_jax.reproductions.segmentation_calibration import DECISION_GRID, KSFA_GRID

    with open(RESULTS, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == int(np.prod([len(v) for v in KSFA_GRID.values()]))
    best = max(rows, key=lambda r: float(r["objective"]))
    cfg, kp, bp = ksfa.default_config(), ksfa.default_params(), boundaries.default_params()
    package = dict(sigma=float(kp.sigma), admit=float(kp.admit), num_slow=cfg.num_slow, lag=cfg.lag,
                   **{k: float(getattr(bp, k)) for k in DECISION_GRID})
    for key, value in package.items():
        assert float(best[key]) == pytest.approx(value, rel=1e-6), key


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
