"""Table 3's first-frame visibility measure (``table3.start_visibility``) on hand-made frames."""

from __future__ import annotations

import numpy as np
import pytest

from selfimitate_jax.reproductions import table3


def _frames(num, changes):
    """uint8 frames whose frame-to-frame RMS change at frame t is ``changes[t]`` gray levels
    (one pixel block flips by the amount needed; the rest of the image is constant)."""
    frames = np.full((num, 8, 8), 100, np.uint8)
    level = 100.0
    for t in range(1, num):
        level += changes.get(t, 0.0) * 8.0 * (1 if t % 2 else -1)  # one of 64 pixels: RMS = |Δ| / 8
        frames[t, 0, 0] = np.uint8(round(level))
    return frames


def test_start_visibility_counts_frames_until_the_change_exceeds_the_pause_sway():
    # pause sway of 1 gray level RMS-equivalent before each start; action A's change exceeds it two
    # frames after its start, action B's on its first frame, action C never (capped at its length)
    num = 90
    changes = {t: 1.0 for t in range(5, 90)}
    changes.update({25: 0.5, 26: 0.9, 27: 3.0, 28: 4.0})           # A starts at 25: visible at s + 2
    changes.update({50: 2.0, 51: 5.0})                              # B starts at 50: visible at s
    frames = _frames(num, changes)
    commanded = np.zeros((num, 20))
    commanded[25:] += 1e-4
    commanded[50:] += 1e-3
    starts, ends = np.array([25, 50, 75]), np.array([35, 60, 80])
    k, moves, within = table3.start_visibility(frames, commanded, starts, ends, pre=10, ahead=3)
    # the direct computation the docstring describes
    x = frames.astype(np.float64) / 255
    d = np.concatenate([[0.0], np.sqrt(np.mean(np.diff(x, axis=0) ** 2, axis=(1, 2)))])
    expect = []
    for s, e in zip(starts, ends):
        above = np.nonzero(d[s:e + 1] > d[s - 10:s].max())[0]
        expect.append(above[0] if len(above) else e - s + 1)
    np.testing.assert_array_equal(k, expect)
    assert k[0] == 2 and k[1] == 0 and k[2] == 6
    np.testing.assert_allclose(moves, [1e-4, 1e-3, 0.0])
    np.testing.assert_allclose(within, [1 / 3, 1 / 3, 2 / 3])


def test_start_visibility_needs_a_pause_before_each_start():
    frames = np.zeros((30, 4, 4), np.uint8)
    with pytest.raises(ValueError, match="fewer than 10 frames before it"):
        table3.start_visibility(frames, np.zeros((30, 20)), [5], [10])


def _episode(group, speed, segments, starts, ends):
    from selfimitate_jax.metrics import score_segments

    starts, ends = np.asarray(starts), np.asarray(ends)
    return dict(group=group, speed=speed, labels=[f"A{i}" for i in range(len(starts))],
                scores=score_segments(segments, starts, ends, margin=3), result={"segments": segments},
                starts=starts, ends=ends, hits=table3.boundary_hits(segments, starts, ends, 3))


def test_summary_counts_spurious_segments_and_the_first_segment_offset():
    """A segment overlapping no action is spurious; the first segment's start is reported against the
    first action's (here one opens 12 frames early, in the pause)."""
    a = _episode("fixed", 1.0, [[8, 15], [20, 39], [60, 79]], [20, 60], [39, 79])
    b = _episode("fluid", 1.0, [[21, 39], [40, 59]], [20, 40], [39, 59])
    s = table3.summary(0.02, [a, b])
    assert s["spurious"] == 1 and s["first"] == [-12, 1]
    assert s["segments"] == 5 and s["true"] == 4 and s["noise"] == 0.02
    assert s["acc_start"] == pytest.approx(np.mean([a["scores"].acc_start, b["scores"].acc_start]))


def test_write_has_the_held_out_noise_and_speed_tables(tmp_path):
    """write() with the other-noise and other-speed rows: both sections, one row per entry, values as
    summary() gave them; the CSV keeps one row per action."""
    eps = [_episode("fixed", 2.5, [[20, 39], [60, 79]], [20, 60], [39, 79])]
    noise = [table3.summary(0.02, [_episode("fixed", 2.5, [[5, 9], [20, 39]], [20, 60], [39, 79])])]
    speeds = [dict(table3.summary(0.01, eps), group="fixed", speed=0.5, length=20.0)]
    csv_path, md_path = table3.write(eps, tmp_path, "cmd", noise=noise, speeds=speeds)
    md = md_path.read_text()
    assert "## Other sensor-noise levels (held out)" in md and "## Other speeds (held out)" in md
    assert "| 0.02 | 50.00 | 50.00 | " in md  # one of two actions found, the other missed
    assert "| fixed | 0.5 | 20 | 100.00 | 100.00 | 1.000 | 2 (2) | 0 |" in md
    assert len(csv_path.read_text().strip().splitlines()) == 1 + 2


def test_write_adds_the_noisy_camera_rule_column_when_rows_have_it(tmp_path):
    """with_alt() summarises an episode's ``alt`` decisions beside its own; write() then adds that
    column to both held-out tables (and leaves it out for rows without one)."""
    good = _episode("fixed", 2.5, [[20, 39], [60, 79]], [20, 60], [39, 79])
    worse = _episode("fixed", 2.5, [[5, 9], [20, 39]], [20, 60], [39, 79])
    eps = [{**good, "alt": {"result": worse["result"], "scores": worse["scores"]}}]
    row = table3.with_alt(0.01, eps)
    assert row["alt"]["spurious"] == 1 and row["spurious"] == 0
    assert row["alt"]["acc_start"] == pytest.approx(worse["scores"].acc_start)
    noise = [table3.with_alt(0.02, eps)]
    speeds = [dict(table3.with_alt(0.01, eps), group="fixed", speed=0.5, length=20.0)]
    md = table3.write(eps, tmp_path, "cmd", noise=noise, speeds=speeds)[1].read_text()
    cell = f"{worse['scores'].acc_start:.2f} / {worse['scores'].acc_end:.2f} / {worse['scores'].f1:.3f} (2, 1)"
    assert md.count(cell) == 3  # two noise rows (0.01, 0.02) and one speed row
    header = "noisy-camera rule: start / end / F1 (segments, spurious) |"
    assert md.count(header) == 2 and "--noise-gate 4" in md
    plain = table3.write([good], tmp_path, "cmd", noise=[table3.with_alt(0.02, [good])])[1].read_text()
    assert header not in plain and "Last column" not in plain


def test_write_states_the_opt_in_bridges_means_and_kicks_when_episodes_have_them(tmp_path):
    """An episode's ``bridge`` decisions (the same ζ under stage 4's point) give one line under the
    headline: their means, segments and the kicks' start / end beside the defaults'; none without them."""
    from selfimitate_jax.reproductions.bridge_calibration import CHOSEN

    split = _episode("fixed", 2.5, [[20, 29], [31, 39], [60, 79]], [20, 60], [39, 79])
    whole = _episode("fixed", 2.5, [[20, 39], [60, 79]], [20, 60], [39, 79])
    labels = ["RKE", "A1"]
    eps = [{**split, "labels": labels, "bridge": {k: whole[k] for k in ("result", "scores", "hits")}}]
    md = table3.write(eps, tmp_path, "cmd")[1].read_text()
    on, off = table3.per_action([{**e, **e["bridge"]} for e in eps]), table3.per_action(eps)
    assert on[0]["acc_end"] == 100.0 > off[0]["acc_end"]
    line = next(x for x in md.splitlines() if x.startswith("With the opt-in bridge"))
    assert f"--bridge {CHOSEN['bridge']:g} --bridge-rest {CHOSEN['bridge_rest']}" in line
    assert "mean start 100.00%, end 100.00%, F1@±3 1.000 (2 segments; RKE 100.0 / 100.0 %" in line
    assert f"against RKE {off[0]['acc_start']:.1f} / {off[0]['acc_end']:.1f} % without it" in line
    assert "0 actions unmatched, without it 0" in line
    assert "With the opt-in bridge" not in table3.write([split], tmp_path, "cmd")[1].read_text()
