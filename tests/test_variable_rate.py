"""A video of a variable frame rate (a camera that dropped frames and wrote the others with their own
times): the clock its frames are placed on (rate.clock, on_clock, from_clock, segment_times), what
``selfimitate segment`` does with such a file (tests/data/variable_rate.*: tests/data/make_variable_rate.py
wrote them), and the held-out report (results/variable_rate.md)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from selfimitate_jax import rate
from selfimitate_jax.reproductions import variable_rate as vr

DATA = Path(__file__).resolve().parent / "data"
RESULTS = Path(__file__).resolve().parents[1] / "results"
PERIOD = 1000.0 / 30.0


def _kept(num, drop):
    return np.setdiff1d(np.arange(num), drop)


@pytest.mark.parametrize("rounding", ["exact", "milliseconds", "jitter"])
def test_clock_places_each_frame_of_a_camera_that_dropped_some_at_its_slot(rounding):
    """A 30 fps camera that dropped 20 % of an hour's frames (108,000, never the first), its times as
    MP4 gives them (exact), as Matroska does (whole milliseconds), or with ±4 ms of jitter: each frame
    lands on the slot it was taken at, with no drift over the hour."""
    num = 108_000
    kept = _kept(num, vr.dropped(num, 0.2, seed=2))
    t = kept * PERIOD
    if rounding == "milliseconds":
        t = np.round(t)
    elif rounding == "jitter":
        t = t + np.random.default_rng(0).uniform(-4, 4, len(t)) + 4
    clk = rate.clock(t)
    np.testing.assert_array_equal(clk.slots, kept)
    assert clk.num_slots == num and abs(clk.period_ms - PERIOD) < 1e-3 and clk.late == 0
    gaps = np.diff(kept) - 1
    assert clk.filled == gaps[gaps <= rate.CLOCK_BLEND].sum() and clk.held == gaps[gaps > rate.CLOCK_BLEND].sum()
    assert clk.filled + clk.held == num - len(kept)
    assert rate.clock(t, fps=30.0).slots.tolist() == kept.tolist()  # --fps: the period it says


def test_clock_of_evenly_spaced_or_unusable_times_changes_nothing():
    """Times a constant-rate file gives (exact, whole milliseconds over an hour, jittered) place no frame
    off its index: slots None. No times, times that stand still (a raw H.264 stream: all 0) or go back,
    and NaN are not used, and say why."""
    t = np.arange(108_000) * PERIOD
    for times in (t, np.round(t), t + np.random.default_rng(1).uniform(-4, 4, len(t))):
        clk = rate.clock(times)
        assert clk.slots is None and clk.num_slots is None and abs(clk.period_ms - PERIOD) < 1e-3
        assert clk.times == "used" and clk.to_json()["variable"] is False
    assert rate.clock([]).times == rate.clock([5.0]).times == "none"
    for bad in (np.zeros(50), [0.0, 40.0, 20.0, 60.0], [0.0, np.nan, 66.7]):
        clk = rate.clock(bad)
        assert clk.slots is None and clk.times == "not increasing" and clk.to_json()["period_ms"] is None
    assert rate.clock(np.zeros(50), fps=25.0).period_ms == 40.0


def test_clock_takes_a_burst_faster_than_the_clock_a_slot_late():
    """Two frames 5 ms apart (a burst) cannot share a slot: the second takes the next one (``late``), and
    the clock catches up at the next gap."""
    t = np.array([0, 1, 2, 3, 3.15, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19]) * PERIOD
    clk = rate.clock(t)
    assert clk.slots is None and clk.late == 1  # 3.15 takes slot 4, and no slot is left empty
    t2 = np.r_[t, 21 * PERIOD]  # a frame missing at 20: now the clock has a gap
    clk = rate.clock(t2)
    assert clk.slots.tolist() == [0, 1, 2, 3, 4, 5, *range(6, 20), 21] and clk.late == 1 and clk.filled == 1


def test_on_clock_blends_a_short_gap_and_holds_a_stall():
    """On a linear ramp the blend of a gap of 3 brings the missing frames back exactly; a gap of 10 (more
    than ``CLOCK_BLEND``) holds the frame before it; the frames themselves are unchanged."""
    ramp = np.linspace(0, 1, 40)[:, None] * np.ones((1, 6))
    kept = np.r_[0:10, 13:20, 30:40]  # 3 missing at 10–12, 10 missing at 20–29
    clk = rate.clock(kept * PERIOD)
    assert (clk.filled, clk.held) == (3, 10)
    full = rate.on_clock(ramp[kept], clk)
    assert full.shape == ramp.shape and full.dtype == np.float64
    np.testing.assert_allclose(full[10:13], ramp[10:13], atol=1e-12)
    np.testing.assert_array_equal(full[20:30], np.repeat(ramp[19:20], 10, axis=0))
    np.testing.assert_array_equal(full[kept], ramp[kept])
    assert rate.on_clock(ramp[kept].astype(np.float32), clk).dtype == np.float32
    even = rate.clock(np.arange(5) * PERIOD)
    assert rate.on_clock(ramp[:5], even) is not None and rate.on_clock(ramp[:5], even).shape == (5, 6)
    with pytest.raises(Exception, match="places 27 frames, and there are 5"):
        rate.on_clock(ramp[:5], clk)


def test_from_clock_and_segment_times_map_the_clock_back_to_the_files_frames_and_seconds():
    """A start at the first frame at or after its slot, an end at the last at or before, a decision at
    the first at or after (a blended slot is known once the next frame has come); a segment in a gap keeps
    one frame. In seconds an end is when the frame after it comes, so segments on either side of a gap
    meet."""
    kept = np.array([0, 1, 2, 5, 6, 7, 9, 10])
    clk = rate.clock(kept * PERIOD)
    segs, dec = rate.from_clock(clk, [[1, 4], [5, 8], [3, 4]], [[3, 6], [-1, 8], [4, 4]])
    assert segs == [[1, 2], [3, 5], [3, 3]] and dec == [[3, 4], [-1, 6], [3, 3]]
    times = rate.segment_times(kept * PERIOD, [[1, 2], [3, 5], [7, 7]], PERIOD)
    np.testing.assert_allclose(times, [[1 / 30, 5 / 30], [5 / 30, 9 / 30], [10 / 30, 11 / 30]], atol=1e-6)
    assert vr.in_camera_frames(times) == [[1, 4], [5, 8], [10, 10]]
    even = rate.Clock(None, PERIOD)
    assert rate.from_clock(even, [[1, 4]], [[3, 6]]) == ([[1, 4]], [[3, 6]])


def test_dropped_frames_of_the_reports_cameras():
    drop = vr.dropped(3000, 0.1, seed=1)
    assert 0 not in drop and 250 < len(drop) < 350 and np.array_equal(drop, vr.dropped(3000, 0.1, seed=1))
    slow = vr.dropped(300, None)
    assert slow.tolist() == list(range(101, 200, 3))  # every third frame of 100–199: 20 fps there


@pytest.fixture(scope="module")
def made():
    return json.loads((DATA / "variable_rate.json").read_text())


@pytest.mark.parametrize("suffix", [".mp4", ".mkv"])
def test_segment_places_a_variable_rate_file_on_its_clock(tmp_path, capsys, made, suffix):
    """``segment`` on a file of a variable frame rate (20 % of the frames of two actions dropped, the rest
    at their own times): every frame back at the slot it was taken at, the missing ones blended and said
    on stderr, no "decoding stopped early" (a Matroska file reports its duration at 30 fps as its frame
    count), the JSON's segments in the file's frames and in seconds, and both actions found within ±3
    frames of the camera's (0.1 s) at their starts and the first's end. ``--native-rate`` takes the frames
    as they come and says so."""
    from selfimitate_jax import frames as fr
    from selfimitate_jax.cli import main
    from selfimitate_jax.commands.segment import segment_on_clock

    video, out = DATA / f"variable_rate{suffix}", tmp_path / "seg.json"
    assert main(["segment", str(video), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    kept = _kept(made["frames"], made["dropped"])
    missing = made["frames"] - len(kept)
    assert (f"{video} has a variable frame rate: its {len(kept)} frames span {made['frames']} frame periods "
            f"of 33.33 ms (30 fps), {missing} frames missing") in err
    assert f"segmented on that clock, {missing} blended" in err and "decoding stopped early" not in err
    d = json.loads(out.read_text())
    clk = d["clock"]
    assert clk["placed"] and clk["slots"] == kept.tolist() and clk["filled"] == missing and clk["held"] == 0
    assert d["num_frames"] == len(kept) == d["video"]["frames_read"] and len(d["zeta"]) == made["frames"]
    assert d["fps"] == d["rate"]["input_fps"] == pytest.approx(30.0, abs=0.01)  # Matroska: whole ms
    got = np.array(vr.in_camera_frames(d["segment_times"]))
    assert got.shape == (2, 2)
    assert np.all(np.abs(got[:, 0] - made["starts"]) <= 3) and abs(got[0, 1] - made["ends"][0]) <= 3
    # the second action's settle lacks its frames 129–131 (three in a row, after its true end 127): blended
    # across, it ends as late as 131 here (every frame of the clip, segment ends it at 127)
    assert made["ends"][1] <= got[1, 1] <= 132 and {129, 130, 131} <= set(made["dropped"])
    stats: dict = {}
    xs = fr.preprocess_video(video, stats=stats)
    want = segment_on_clock(xs, stats["times_ms"], fr.video_fps(video), progress=False, near_copies=True)
    assert d["segments"] == want["segments"] and d["segment_times"] == want["segment_times"]
    assert kept[np.array(d["segments"])].tolist() == [[kept[a], kept[b]] for a, b in d["segments"]]

    assert main(["segment", str(video), "--native-rate", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "with --native-rate its frames are segmented as they come" in err
    d = json.loads(out.read_text())
    assert not d["clock"]["placed"] and d["clock"]["variable"] and len(d["zeta"]) == len(kept)


def test_segment_places_an_episode_npz_with_frame_times_on_its_clock(tmp_path, capsys, made):
    """An episode .npz of the frames a camera kept, with their times (``times_ms``) and the truth in its
    own frames: placed on the clock as the video is (no near copies looked for: no encoder wrote it), the
    rate from the times where the .npz gives none, scored in its frames; bad times are one line, exit 2."""
    from selfimitate_jax import frames as fr
    from selfimitate_jax.cli import main
    from selfimitate_jax.commands.segment import segment_on_clock

    video = DATA / "variable_rate.mp4"
    stats: dict = {}
    grey = np.concatenate(list(fr.iter_video(video, stats=stats)))
    times = np.asarray(stats["times_ms"])
    kept = _kept(made["frames"], made["dropped"])
    assert len(grey) == len(kept) == len(times)
    starts, ends = np.searchsorted(kept, made["starts"]), np.searchsorted(kept, made["ends"], "right") - 1
    ep, out = tmp_path / "ep.npz", tmp_path / "seg.json"
    np.savez(ep, frames=grey, times_ms=times, starts=starts, ends=ends, labels=np.array(made["labels"]))
    assert main(["segment", str(ep), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert f"{ep} has a variable frame rate: its {len(kept)} frames span {made['frames']} frame periods" in err
    d = json.loads(out.read_text())
    assert d["clock"]["placed"] and d["clock"]["slots"] == kept.tolist() and "video" not in d
    assert d["fps"] == pytest.approx(30.0, abs=0.01) and len(d["zeta"]) == made["frames"]
    want = segment_on_clock(fr.preprocess(grey), times, 30.0, progress=False)
    assert d["segments"] == want["segments"] and d["segment_times"] == want["segment_times"]
    assert d["metrics"]["num_true"] == 2 and d["truth"]["starts"] == starts.tolist()
    for key, bad, says in (("times_ms", times[:-1], "'times_ms' must be"),
                           ("times_ms", np.r_[times[:5], times[4], times[6:]], "does not increase at frame 5"),
                           ("times_ms", np.where(np.arange(len(times)) == 3, np.nan, times), "first at frame 3")):
        np.savez(ep, frames=grey, **{key: bad})
        assert main(["segment", str(ep), "--out", str(out)]) == 2
        line = capsys.readouterr().err.strip()
        assert says in line and "\n" not in line, line


def test_segment_leaves_a_constant_rate_video_as_it_was(tmp_path, capsys, write_video):
    """An MJPEG file (OpenCV's writer, a constant rate): its times are evenly spaced, nothing is placed or
    said, and ``segment_times`` are its frames at its rate. ``--fps`` 10 is said to be slower
    than the frames' times."""
    from selfimitate_jax.cli import main

    rng = np.random.default_rng(0)
    frames = (rng.random((40, 120, 160)) * 255).astype(np.uint8)
    video, out = write_video(tmp_path / "even.avi", frames, fps=25), tmp_path / "seg.json"
    assert main(["segment", str(video), "--out", str(out)]) == 0
    assert "variable frame rate" not in capsys.readouterr().err
    d = json.loads(out.read_text())
    assert d["clock"] == {"variable": False, "times": "used", "period_ms": 40.0, "fps": 25.0, "num_slots": None,
                          "filled": 0, "held": 0, "late": 0, "slots": None, "placed": False}
    assert d["fps"] == 25 and "fps_file" not in d["video"]
    for (a, b), (s, e) in zip(d["segments"], d["segment_times"]):
        assert s == pytest.approx(a / 25) and e == pytest.approx((b + 1) / 25)
    # --fps slower than the times say (40 ms apart, a period of 100): every frame but the first is late
    assert main(["segment", str(video), "--fps", "10", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert f"39 of the 40 frames of {video} come less than a frame period of --fps 10" in err
    assert json.loads(out.read_text())["clock"]["late"] == 39


def test_write_vfr_leaves_the_dropped_frames_out_at_their_times(tmp_path):
    """The report's writer (needs an ffmpeg): the frames read back are those kept, each at its own
    time."""
    from selfimitate_jax import frames as fr
    from selfimitate_jax.reproductions import codecs

    ffmpeg = codecs.find_ffmpeg()
    if ffmpeg is None:
        pytest.skip("no ffmpeg ($FFMPEG, ffmpeg on the PATH, or imageio-ffmpeg)")
    frames = (np.random.default_rng(0).random((90, 48, 64)) * 255).astype(np.uint8)
    drop = vr.dropped(90, 0.2, seed=4)
    x264 = {c[0]: c for c in codecs.CODECS}["H.264 CRF 23 (x264's default)"]
    path = vr.write_vfr(frames, drop, tmp_path / "v", x264, ffmpeg)
    stats: dict = {}
    xs = fr.preprocess_video(path, stats=stats)
    assert len(xs) == 90 - len(drop)
    np.testing.assert_allclose(stats["times_ms"], _kept(90, drop) * PERIOD, atol=0.5)


def test_variable_rate_writer_gains_against_the_frames_as_they_come(tmp_path):
    base = dict(set="Table 3", encoder="H.264 CRF 23 (x264's default)", writer="ffmpeg version x",
                pace="10 % dropped (seed 1)", err_start=1.0, err_end=2.0, actions=30, missing=300,
                file_fps=27.0)
    rows = [dict(base, mode=vr.MODES[0], group="fixed", speed=1.0, filled=0, acc_start=90.0, acc_end=92.0,
                 f1=0.8, segments=32),
            dict(base, mode=vr.MODES[1], group="fixed", speed=1.0, filled=300, acc_start=92.0, acc_end=92.0,
                 f1=0.82, segments=31),
            dict(base, mode=vr.MODES[0], group="fluid", speed=1.0, filled=0, acc_start=90.0, acc_end=90.0,
                 f1=0.9, segments=30),
            dict(base, mode=vr.MODES[1], group="fluid", speed=1.0, filled=300, acc_start=90.0, acc_end=90.0,
                 f1=0.88, segments=30)]
    csv_path, md_path = vr.write(rows, tmp_path, "cmd")
    md = md_path.read_text()
    assert ("| Table 3 | H.264 CRF 23 (x264's default) | 10 % dropped (seed 1) | on the camera's clock | 300 | "
            "300 | 27.00 | 91.00 | 91.00 | 0.850 | 1.7600 | +0.0050 | 1 / 1 | 31, 30 |") in md
    assert "| as the frames come | 300 | 0 | 27.00 | 90.00 | 91.00 | 0.850 | 1.7550 | +0.0000 | 0 / 0 |" in md
    assert "Written by ffmpeg version x (H.264 CRF 23 (x264's default))." in md and md.endswith(vr.NOTES)
    assert vr.read_rows(csv_path) == rows


def test_the_committed_variable_rate_report_is_made_from_its_csv(tmp_path):
    """results/variable_rate.md is what :func:`vr.write` makes of results/variable_rate.csv, to the byte,
    with every episode, camera, encoder and mode."""
    rows = vr.read_rows(RESULTS / "variable_rate.csv")
    assert len(rows) == len(vr.episodes()) * len(vr.PACES) * len(vr.ENCODERS) * len(vr.MODES)
    vr.write(rows, tmp_path, "selfimitate reproduce variable_rate")
    assert (tmp_path / "variable_rate.md").read_text() == (RESULTS / "variable_rate.md").read_text()
    assert (tmp_path / "variable_rate.csv").read_text() == (RESULTS / "variable_rate.csv").read_text()


def test_variable_rate_report_needs_an_ffmpeg():
    from selfimitate_jax.errors import InputError

    with pytest.raises(InputError, match="needs an ffmpeg program"):
        vr.evaluate([], ffmpeg=None)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_clock_frames_online_feed_what_on_clock_makes(dtype):
    """Pushed one at a time with their times, a camera's frames (gaps of 1–3 and a stall of 10, times in
    whole milliseconds, a burst) come out as :func:`rate.on_clock` makes them offline with the same fps:
    the same frames in the same order, counted the same."""
    rng = np.random.default_rng(3)
    kept = np.r_[0:10, 11, 13:20, 23:30, 40:60]
    t = np.round(kept * PERIOD)
    t[5] = t[4] + 4.0  # a burst: frame 5 came 4 ms after frame 4
    xs = rng.random((len(kept), 7)).astype(dtype)
    clk = rate.clock(t, fps=30.0)
    want = rate.on_clock(xs, clk)
    live = rate.ClockFrames(30.0)
    got = [f for x, ti in zip(xs, t) for f in live.push(x, ti)]
    assert len(got) == clk.num_slots and all(f.dtype == dtype for f in got)
    np.testing.assert_array_equal(np.stack(got), want)
    assert (live.filled, live.held, live.late) == (clk.filled, clk.held, clk.late) == (1 + 1 + 3, 10, 1)
    with pytest.raises(Exception, match="positive number of frames per second, got 0"):
        rate.ClockFrames(0)
    with pytest.raises(Exception, match="finite number of milliseconds, got nan"):
        live.push(xs[0], float("nan"))


def test_clock_frames_without_an_fps_measure_the_period_on_the_first_frames(made):
    """No fps given: the first ``warmup`` frames are held back, then released on the clock measured on
    their intervals; the frames are those :func:`rate.on_clock` makes offline, where the period is measured
    over the whole stream (the test file's times, and the burst and stall above). A stream shorter than the
    warm-up comes out at :meth:`flush`."""
    rng = np.random.default_rng(3)
    kept = np.r_[0:10, 11, 13:20, 23:30, 40:60]
    t = np.round(kept * PERIOD)
    t[5] = t[4] + 4.0
    stats: dict = {}
    from selfimitate_jax import frames as fr

    fr.preprocess_video(DATA / "variable_rate.mp4", stats=stats)
    for times in (t, np.asarray(stats["times_ms"])):
        xs = rng.random((len(times), 5)).astype(np.float32)
        clk = rate.clock(times)
        live = rate.ClockFrames()
        got = []
        for i, (x, ti) in enumerate(zip(xs, times)):
            out = live.push(x, ti)
            assert (out == []) == (i < rate.CLOCK_WARMUP - 1) and (live.fps is None) == (i < rate.CLOCK_WARMUP - 1)
            got += out
        assert live.flush() == []
        np.testing.assert_array_equal(np.stack(got), rate.on_clock(xs, clk))
        assert (live.filled, live.held, live.late) == (clk.filled, clk.held, clk.late)
        assert live.fps == pytest.approx(30.0, rel=0.01)
    short = rate.ClockFrames()
    assert [f for x, ti in zip(xs[:12], times[:12]) for f in short.push(x, ti)] == []
    np.testing.assert_array_equal(np.stack(short.flush()), rate.on_clock(xs[:12], rate.clock(times[:12])))
    one = rate.ClockFrames()
    assert one.push(xs[0], 0.0) == [] and len(one.flush()) == 1 and one.fps is None
    with pytest.raises(Exception, match="whole number >= 2, got 1"):
        rate.ClockFrames(warmup=1)


@pytest.mark.parametrize("case", ["60 % dropped", "15 fps but for a 30 fps stretch", "60 % dropped, jittered"])
def test_clock_finds_the_period_where_most_intervals_span_gaps(case):
    """The median interval is two periods where a camera drops more than half its frames, or runs at
    15 fps for most of the stream: the clock still finds the 30 fps period from the single intervals,
    and every frame lands on its slot."""
    num = 6000
    if case.startswith("60 %"):
        kept = _kept(num, vr.dropped(num, 0.6, seed=7))
    else:
        kept = np.r_[np.arange(0, 4000, 2), np.arange(4000, 5000), np.arange(5000, num, 2)]
    t = kept * PERIOD
    if case.endswith("jittered"):
        t = t + np.random.default_rng(2).uniform(-4, 4, len(t))
    assert np.median(np.diff(t)) > 1.5 * PERIOD
    clk = rate.clock(t)
    np.testing.assert_array_equal(clk.slots, kept)
    assert abs(clk.period_ms - PERIOD) < 0.01 and clk.late == 0
