"""Fig. 11 (results/fig11_original_vs_learned.*): a quick run end to end (slow: it learns the fixed
1.0 rad/s episode, simulated where the cache has none)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from selfimitate_jax.reproductions import fig11


@pytest.mark.slow
@pytest.mark.lenient_promotion  # it simulates its episode where the cache has none: MJX
def test_a_quick_run_draws_the_motion_the_observer_plays(tmp_path):
    png, js = fig11.run(SimpleNamespace(quick=True, out=tmp_path))
    assert png.stat().st_size > 10_000
    record = json.loads(js.read_text())
    assert set(record["panels"]) == {label for label, _ in fig11.PANELS}
    for label, p in record["panels"].items():
        assert p["model"] >= 0, label
        # the occupancy chain of a model learned from this episode's segments is no longer than they were
        assert 2 <= p["frames_generated"] <= p["segment_frames"] * p["segments_in_model"], (label, p)
        # each node held its expected occupancy follows the demonstration at least as closely as the
        # geometric stays 1 / (1 - a_ii) the figure drew before
        assert p["mse_generated"] <= p["mse_generated_geometric"], (label, p)
