"""The joint_streams report: Inc-KSFA on the demonstrator's joint angles as a stream."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from selfimitate_jax.reproductions import joint_streams as js

RESULTS = Path(__file__).resolve().parents[1] / "results"


def _rows():
    rows = []
    for which, group in (("Table 3", "fixed"), ("Table 3", "fluid"), ("held out", "fixed")):
        for reading in js.READINGS:
            for rule, f1 in ((js.default_rule(), 0.2), ((0.02, 0.0667, 1), 0.8), ((0.1, 0.1, 1), 0.7)):
                rows.append(dict(set=which, group=group, speed=2.5, reading=reading, tau=rule[0],
                                 min_gap_s=rule[1], lags=rule[2], acc_start=90.0, acc_end=80.0, f1=f1,
                                 err_start=1.0, err_end=2.0, segments=30, actions=30))
    return rows


def test_grid_holds_the_stream_defaults_and_the_rule_is_chosen_on_table3_only():
    assert js.default_rule() in js.grid()
    rows = _rows()
    assert js.choose(rows) == (0.02, 0.0667, 1)
    assert js.by_rule(rows, "Table 3")[(0.02, 0.0667, 1)] == pytest.approx(0.85 + 0.8)
    # the held-out rows take no part: making them favour another rule changes nothing
    for r in rows:
        if r["set"] == "held out" and r["tau"] == 0.1:
            r["f1"] = 1.0
    assert js.choose(rows) == (0.02, 0.0667, 1)
    # both readings count: a rule best on the clean one but worse on the two together is not chosen
    for r in rows:
        if r["set"] == "Table 3" and r["tau"] == 0.1:
            r["f1"] = 0.85 if r["reading"] == "clean" else 0.5
    assert js.by_rule(rows, "Table 3", "clean")[(0.1, 0.1, 1)] > js.by_rule(rows, "Table 3", "clean")[
        (0.02, 0.0667, 1)]
    assert js.choose(rows) == (0.02, 0.0667, 1)


def test_jitter_moves_a_few_samples_by_one_step_and_repeats():
    class Ep:
        joints = np.zeros((400, 20), np.float32)
        fps = 30.0

        class spec:
            group, speed, seed = "fixed", 2.5, 0

    clean = js.joint_stream(Ep)
    a, b = js.jittered(clean, Ep.spec), js.jittered(clean, Ep.spec)
    steps = (a.data - clean.data) / js.RESOLUTION
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    assert set(np.unique(np.round(steps))) == {-1.0, 0.0, 1.0}
    assert abs(np.mean(steps != 0) - js.JITTER) < 0.01  # 8,000 samples
    np.testing.assert_array_equal(a.data, b.data)  # seeded by the episode


def test_joint_stream_reads_the_joints_as_the_servos_do():
    class Ep:
        joints = np.random.default_rng(0).uniform(-1.5, 1.5, (40, 20)).astype(np.float32)
        fps = 30.0

        class spec:
            group, speed = "fixed", 2.5

    s = js.joint_stream(Ep)
    steps = s.data.astype(np.float64) / js.RESOLUTION
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-3)  # whole steps of 2π / 4096
    assert np.max(np.abs(s.data - Ep.joints)) <= js.RESOLUTION / 2 + 1e-6
    assert s.fps == 30.0 and s.data.shape == (40, 20) and s.units == ("rad",) * 20


def test_report_made_from_its_csv_is_the_same(tmp_path):
    a = js.write(_rows(), tmp_path / "a", "cmd")
    b = js.write(js.read_rows(a[0]), tmp_path / "b", "cmd")
    assert a[1].read_text() == b[1].read_text()
    assert "| τ 0.02, gap 0.0667 s, lags 1 (chosen) |" in a[1].read_text()


def test_the_hint_segment_gives_is_the_committed_choice():
    """``segment``'s joint-log hint (streams.JOINT_LOG_RULE) names the rule this report chose."""
    from selfimitate_jax import streams

    tau, gap_s, lags = streams.JOINT_LOG_RULE
    assert js.choose(js.read_rows(RESULTS / "joint_streams.csv")) == (tau, round(gap_s, 4), lags)


def test_committed_report_is_its_csv(tmp_path):
    rows = js.read_rows(RESULTS / "joint_streams.csv")
    assert len(rows) == 12 * len(js.READINGS) * len(js.grid())
    out = js.write(rows, tmp_path, "selfimitate reproduce joint_streams")
    assert out[1].read_text() == (RESULTS / "joint_streams.md").read_text()


@pytest.mark.lenient_promotion
def test_the_chosen_rule_on_a_joint_log_through_the_cli(tmp_path):
    """A two-action episode's joints (not among the report's) as a robot's log with its times: with the
    rule the report chose, ``segment`` finds both actions at their starts and ends (±3 frames)."""
    import json

    from selfimitate_jax import sim
    from selfimitate_jax.cli import main

    ep = sim.simulate(sim.EpisodeSpec(("RAR90", "RAL90"), 2.5, "fixed", noise=0.01), progress=False)
    q = js.joint_stream(ep).data
    path = tmp_path / "joints.csv"
    header = ",".join(["time [ms]"] + [f"{n} [rad]" for n in sim.JOINT_NAMES])
    rows = [",".join([f"{1000.0 * i / ep.fps:.3f}"] + [repr(float(v)) for v in x]) for i, x in enumerate(q)]
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    out = tmp_path / "seg.json"
    tau, gap_s, lags = js.choose(js.read_rows(RESULTS / "joint_streams.csv"))  # the committed report's
    flags = ["--tau", f"{tau:g}", "--min-gap", str(round(gap_s * ep.fps)), "--lags", str(lags)]
    assert main(["segment", str(path), *flags, "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["fps"] == pytest.approx(30.0) and d["stream"]["time_column"] == "time"
    segs = np.array(d["segments"])
    assert segs.shape == (2, 2), segs
    assert np.all(np.abs(segs[:, 0] - ep.starts) <= 3) and np.all(np.abs(segs[:, 1] - ep.ends) <= 3), segs
