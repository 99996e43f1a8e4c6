"""The fresh-episode report (results/fresh_episodes.md): its episodes, the rule that judges a point, that
the committed report is made from its CSV, and a quick run end to end (slow)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from types import SimpleNamespace

import pytest

from selfimitate_jax.reproductions import fresh_episodes as fe

RESULTS = Path(__file__).resolve().parents[1] / "results"


def test_the_episodes_are_distinct_and_fill_four_quarters():
    seeds = [e["seed"] for e in fe.EPISODES]
    assert len(seeds) == len(set(seeds)) == 24 and set(seeds) == set(range(31, 55))
    assert Counter(fe.quarter(e) for e in fe.EPISODES) == {
        "fixed, slower": 6, "fixed, faster": 6, "fluid, slower": 6, "fluid, faster": 6}
    assert all("pause" not in e for e in fe.EPISODES if e["group"] == "fluid")
    assert fe.quarter(dict(group="fixed", speed=1.0, speed_max=3.0)) == "fixed, slower"  # middle 2.0
    assert fe.quarter(dict(group="fluid", speed=2.2, speed_max=None)) == "fluid, faster"


def _rows(gains: dict) -> list[dict]:
    """Two episodes per quarter; the defaults score 1.8 on each, a point the defaults plus its gain on
    the quarter (all in F1)."""
    rows = []
    for i, q in enumerate(["fixed, slower", "fixed, faster", "fluid, slower", "fluid, faster"] * 2):
        for point, g in {"defaults": {}, **gains}.items():
            rows.append(dict(episode=i, quarter=q, point=point, acc_start=90.0, acc_end=90.0,
                             f1=0.9 + g.get(q, 0.0)))
    return rows


def test_verdict_wants_the_margin_overall_and_no_quarter_lost():
    even = {q: 0.012 for q in ("fixed, slower", "fixed, faster", "fluid, slower", "fluid, faster")}
    v = fe.verdict(_rows({"even": even, "one quarter": {"fluid, slower": 0.08, "fixed, faster": -0.02},
                          "small": {q: 0.008 for q in even}}))
    assert v["defaults"]["gain"] == 0 and not v["defaults"]["replaces"]
    assert v["even"]["gain"] == pytest.approx(0.012) and v["even"]["replaces"]
    assert v["one quarter"]["gain"] == pytest.approx(0.015) and not v["one quarter"]["replaces"]
    assert v["one quarter"]["least"] == pytest.approx(-0.02)
    assert not v["small"]["replaces"]
    with pytest.raises(ValueError, match="no 'defaults' point"):
        fe.verdict([r for r in _rows({"even": even}) if r["point"] != "defaults"])


def test_the_committed_report_is_made_from_its_csv():
    rows = fe.read_rows(RESULTS / "fresh_episodes.csv")
    assert len(rows) == len(fe.EPISODES) * len(fe.POINTS)
    assert [r["point"] for r in rows[:len(fe.POINTS)]] == list(fe.POINTS)
    md = fe.markdown(rows, "selfimitate reproduce fresh_episodes")
    assert md == (RESULTS / "fresh_episodes.md").read_text()
    assert md.endswith(fe.NOTES)


@pytest.mark.slow
@pytest.mark.lenient_promotion  # it simulates its episodes where the cache has none: MJX
def test_a_quick_run_end_to_end(tmp_path):
    """Two episodes of two actions: every point scored on each, the md made from what the CSV holds."""
    csv_path, md_path = fe.run(SimpleNamespace(quick=True, out=tmp_path))
    rows = fe.read_rows(csv_path)
    assert len(rows) == 2 * len(fe.POINTS) and {r["actions"] for r in rows} == {2}
    assert md_path.read_text() == fe.markdown(rows, "selfimitate reproduce fresh_episodes --quick")
