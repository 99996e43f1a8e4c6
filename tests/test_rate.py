"""Frame-rate matching (selfimitate_jax.rate): the plan, the scaled counts, grouping and the way back to
the input's frames, the segment command's --fps / --native-rate, and exactness against 30 fps."""

import dataclasses
import json

import numpy as np
import pytest

from selfimitate_jax import boundaries, ksfa, rate
from selfimitate_jax.errors import InputError


@pytest.mark.parametrize("fps, group, seen", [
    (10, 1, 10), (15, 1, 15), (25, 1, 25), (29.97, 1, 29.97), (30, 1, 30), (44, 1, 44),
    (45, 2, 22.5), (50, 2, 25), (60, 2, 30), (90, 3, 30), (120, 4, 30), (240, 8, 30),
])
def test_plan_groups_fast_cameras_to_about_30_fps(fps, group, seen):
    p = rate.plan(fps)
    assert (p.group, p.native) == (group, False)
    assert p.seen_fps == pytest.approx(seen)
    assert p.scale == pytest.approx(seen / 30)
    native = rate.plan(fps, native=True)
    assert (native.group, native.scale, native.seen_fps) == (1, 1.0, float(fps))


@pytest.mark.parametrize("bad", [0, -30, float("nan"), float("inf"), "fast", None])
def test_plan_names_a_bad_rate(bad):
    with pytest.raises(InputError, match="frame rate must be a positive number.*got " + repr(bad)[:3]):
        rate.plan(bad)


def test_counts_are_unchanged_where_frames_are_seen_at_30_fps():
    """30, 60 and 120 fps (grouped to 30) keep the very objects: the defaults' results are untouched."""
    cfg, bp = ksfa.default_config(), boundaries.default_params()
    for fps in (30, 60, 120):
        p = rate.plan(fps)
        assert rate.match_config(cfg, p) is cfg
        assert rate.match_rule(bp, p) is bp
    assert rate.match_rule(bp, rate.plan(7, native=True)) is bp


def test_the_scaled_rule_counts_are_the_rules_integer_fields():
    assert set(rate.RULE_COUNTS) == set(boundaries.INT_FIELDS)


def test_counts_scale_with_the_seen_rate():
    cfg = ksfa.default_config()
    bp = boundaries.make_params(min_duration=6, min_gap=1, smooth=2, join_gap=12, start_lead=3)
    at15 = rate.match_rule(bp, rate.plan(15))
    assert (rate.match_config(cfg, rate.plan(15)).lag, int(at15.min_duration), int(at15.min_gap),
            int(at15.smooth), int(at15.join_gap), int(at15.start_lead)) == (1, 3, 1, 1, 6, 2)
    at40 = rate.match_rule(bp, rate.plan(40))
    assert (rate.match_config(cfg, rate.plan(40)).lag, int(at40.min_duration), int(at40.smooth),
            int(at40.join_gap), int(at40.start_lead)) == (3, 8, 3, 16, 4)
    at50 = rate.match_rule(bp, rate.plan(50))  # seen at 25 fps
    assert (int(at50.min_duration), int(at50.join_gap)) == (5, 10)
    # a join gap of 0 stays 0, every other count stays ≥ 1; what is not a count is untouched
    low = rate.match_rule(boundaries.make_params(join_gap=0, min_duration=1, min_gap=1, start_lead=0),
                          rate.plan(5))
    assert (int(low.join_gap), int(low.min_duration), int(low.min_gap), int(low.start_lead)) == (0, 1, 1, 0)
    assert float(at15.tau) == float(bp.tau) and float(at15.noise_rate) == float(bp.noise_rate)
    # the bridge's motion energy spans the same time: 8 frames at 30 fps
    assert [rate.match_energy_lag(rate.plan(f)) for f in (15, 20, 30, 40, 50, 60)] == [4, 5, 8, 11, 7, 8]
    assert rate.match_energy_lag(rate.plan(15, native=True)) == boundaries.BRIDGE_LAG == 8


def test_given_counts_are_in_the_input_frames():
    bp = boundaries.default_params()
    got = rate.match_rule(bp, rate.plan(60), {"min_duration": 12, "join_gap": 0, "smooth": 1, "tau": 0.3})
    assert (int(got.min_duration), int(got.join_gap), int(got.smooth)) == (6, 0, 1)
    assert float(got.tau) == pytest.approx(0.3)
    # at 15 fps (group 1) a given count is taken as it is, the others scaled
    got = rate.match_rule(bp, rate.plan(15), {"min_duration": 6})
    assert (int(got.min_duration), int(got.join_gap)) == (6, 6)


def test_group_frames_means_and_keeps_the_last_part_group():
    xs = np.arange(14, dtype=np.float32).reshape(7, 2)
    got = rate.group_frames(xs, 3)
    np.testing.assert_array_equal(got, [[2, 3], [8, 9], [12, 13]])
    assert got.dtype == np.float32
    assert rate.group_frames(xs, 1) is xs
    np.testing.assert_array_equal(rate.group_frames(np.array([[1], [2]], np.uint8), 2), [[1.5]])


def test_to_input_frames_maps_groups_back():
    p = rate.plan(60)
    segs, dec = rate.to_input_frames(p, 9, [[0, 1], [3, 4]], [[2, 3], [4, 4]])
    assert segs == [[0, 3], [6, 8]]  # start: first frame of its group; end: last (clipped to the input)
    assert dec == [[5, 7], [8, 8]]   # decided once the group is complete
    assert rate.to_input_frames(rate.plan(15), 9, [(1, 2)], [(3, 4)]) == ([[1, 2]], [[3, 4]])
    assert rate.to_input_frames(p, 9, [[0, 1]], [[2, -1]])[1] == [[5, -1]]  # no decision stays none


@pytest.fixture(scope="module")
def two_actions():
    from selfimitate_jax.sim import EpisodeSpec, simulate

    return simulate(EpisodeSpec(("RAR90", "RAL90"), 4.0, "fluid", noise=0.01), progress=False)


@pytest.fixture(scope="module")
def clean_two_actions(two_actions):
    """The same clip without sensor noise (the cache holds the clean episode: no second rollout), each
    frame stamped with its number in the top-left 8×8 pixels (as a recorder's counter), so that no frame
    repeats the one before it as the still ones of a picture without noise do."""
    from selfimitate_jax.sim import EpisodeSpec, simulate

    ep = simulate(EpisodeSpec(("RAR90", "RAL90"), 4.0, "fluid", noise=0.0), progress=False)
    frames = np.array(ep.frames)
    stamp = (np.arange(len(frames)) * 53 % 256).astype(frames.dtype)  # JPEG keeps an 8×8 block's level
    frames[:, :8, :8] = stamp.reshape((-1,) + (1,) * (frames.ndim - 1))
    return dataclasses.replace(ep, frames=frames)


@pytest.mark.lenient_promotion  # simulates the episode (MJX) when the cache is cold
def test_a_60_fps_copy_of_30_fps_frames_segments_exactly_as_the_30_fps_frames(two_actions):
    """Each frame shown twice at 60 fps: the pairs average back to the 30 fps frames exactly, so ζ is
    the same series and each segment is the 30 fps one in 60 fps frames (start 2a, end 2b + 1). With
    min gap 1, so that the clip's one-frame dip between its two fast actions splits them (the defaults'
    min gap 2 bridges it: results/start_calibration.md)."""
    from selfimitate_jax.commands.segment import segment_frames

    raw = two_actions.frames
    bp = boundaries.replace_params(boundaries.default_params(), min_gap=1)
    at30 = segment_frames(raw, bparams=bp, progress=False)
    # the copies kept as they are (by default a live camera's copies are blended first: its noise
    # would make the 60 fps file a 30 fps camera's)
    at60 = segment_frames(np.repeat(raw, 2, axis=0), fps=60, bparams=bp, progress=False, blend_held=False)
    assert at30["rate"]["group"] == 1 and at60["rate"]["group"] == 2
    np.testing.assert_array_equal(at60["zeta"], at30["zeta"])
    assert len(at30["segments"]) >= 2
    assert at60["segments"] == [[2 * a, 2 * b + 1] for a, b in at30["segments"]]
    assert at60["decided"] == [[2 * a + 1, 2 * b + 1] for a, b in at30["decided"]]
    assert at60["num_frames"] == 2 * len(raw) and at60["rate"]["num_seen"] == len(raw)
    native = segment_frames(np.repeat(raw, 2, axis=0), fps=60, native_rate=True, progress=False)
    assert native["rate"]["group"] == 1 and len(native["zeta"]) == 2 * len(raw)


@pytest.mark.lenient_promotion
def test_segment_cli_matches_the_rate_and_says_so(tmp_path, capsys, two_actions):
    from selfimitate_jax.cli import main

    ep = tmp_path / "ep60.npz"
    raw = np.repeat(two_actions.frames, 2, axis=0)
    starts, ends = 2 * np.asarray(two_actions.starts), 2 * np.asarray(two_actions.ends) + 1
    np.savez(ep, frames=raw, starts=starts, ends=ends, labels=np.asarray(two_actions.labels), fps=60.0)
    out = tmp_path / "seg.json"
    assert main(["segment", str(ep), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "60 fps input: frames averaged in groups of 2; seen at 30 fps (--native-rate" in err
    d = json.loads(out.read_text())
    assert d["fps"] == 60 and d["rate"]["group"] == 2 and d["zeta_fps"] == 30
    assert len(d["zeta"]) == len(raw) // 2 and d["num_frames"] == len(raw)
    assert all(0 <= a <= b < len(raw) for a, b in d["segments"])
    from selfimitate_jax.metrics import score_segments  # scored in the input's frames, ±0.1 s

    want = score_segments(d["segments"], starts, ends, margin=6, decided_at=[x[0] for x in d["decided"]])
    assert d["metrics"]["margin"] == 6
    assert (d["metrics"]["acc_start"], d["metrics"]["f1"]) == (want.acc_start, want.f1)

    # --native-rate: every frame, the counts as stated; --fps overrides the file's rate
    assert main(["segment", str(ep), "--native-rate", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["rate"] == {"input_fps": 60.0, "group": 1, "seen_fps": 60.0, "count_scale": 1.0,
                         "native": True, "num_seen": len(raw), "counts_stated": d["rate"]["counts"],
                         "counts": {"lag": 2, "min_duration": 6, "min_gap": 2, "smooth": 1, "join_gap": 12,
                                    "start_lead": 3, "bridge_rest": 3, "energy_lag": 8}}
    assert "--native-rate" in d["settings"]["given"] and "averaged" not in capsys.readouterr().err
    assert main(["segment", str(ep), "--fps", "30", "--margin", "2", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["fps"] == 30 and d["rate"]["group"] == 1 and len(d["zeta"]) == len(raw)
    assert d["metrics"]["margin"] == 2 and "fps input" not in capsys.readouterr().err
    # the 30 fps frames themselves read as 15 fps (read so, the doubled copy's pairs would be a 7.5 fps
    # camera's pictures: test_repeated_pictures_are_segmented_at_the_pictures_rate)
    ep = tmp_path / "ep30.npz"
    np.savez(ep, frames=two_actions.frames, fps=30.0)
    assert main(["segment", str(ep), "--fps", "15", "--out", str(out)]) == 0
    assert ("15 fps input: seen at 15 fps; frame counts lag 2 → 1, min duration 6 → 3, min gap 2 → 1, "
            "join gap 12 → 6, start lead 3 → 2, bridge rest 3 → 2, energy lag 8 → 4"
            in capsys.readouterr().err)
    d = json.loads(out.read_text())
    assert d["rate"]["counts"] == {"lag": 1, "min_duration": 3, "min_gap": 1, "smooth": 1, "join_gap": 6,
                                   "start_lead": 2, "bridge_rest": 2, "energy_lag": 4}
    assert d["settings"]["energy_lag"] == 4  # the bridge's energy spans the same 0.27 s at 15 fps
    # a count given at 15 fps is taken as given, so the line does not list it as changed
    assert main(["segment", str(ep), "--fps", "15", "--min-duration", "4", "--out", str(out)]) == 0
    assert ("15 fps input: seen at 15 fps; frame counts lag 2 → 1, min gap 2 → 1, join gap 12 → 6, start lead "
            "3 → 2, bridge rest 3 → 2, energy lag 8 → 4 (" in capsys.readouterr().err)
    d = json.loads(out.read_text())["rate"]
    assert d["counts"]["min_duration"] == d["counts_stated"]["min_duration"] == 4
    # 29.97 fps: every count rounds to the stated one and no frame is grouped, so nothing to say
    assert main(["segment", str(ep), "--fps", "29.97", "--out", str(out)]) == 0
    assert "fps input" not in capsys.readouterr().err
    d = json.loads(out.read_text())["rate"]
    assert d["counts"] == d["counts_stated"] and d["seen_fps"] == 29.97


def test_segment_cli_rejects_a_bad_fps_and_native_rate_on_a_stream(tmp_path, capsys):
    from selfimitate_jax.cli import main

    ep = tmp_path / "ep.npz"
    np.savez(ep, frames=np.zeros((20, 30, 40), np.uint8))
    out = tmp_path / "seg.json"
    assert main(["segment", str(ep), "--fps", "-5", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--fps must be a positive number of frames per second, got -5.0" in err and "\n" not in err
    stream = tmp_path / "s.csv"
    np.savetxt(stream, np.random.default_rng(0).normal(size=(50, 3)), delimiter=",")
    assert main(["segment", str(stream), "--fps", "10", "--native-rate", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--native-rate applies to frame inputs" in err and str(stream) in err and "\n" not in err
    assert not out.exists()


@pytest.mark.lenient_promotion
def test_simulate_at_rate_samples_one_c_engine_run_at_the_rate(two_actions, tmp_path, monkeypatch):
    """At 60 fps every second frame is the 30 fps episode of the same engine, exactly; at 30 fps the C
    engine is the MJX dataset's episode (same ground truth, joints to float32 rounding); ground truth at
    60 fps is the schedule's frame bounds at 60. A rate that does not divide the physics rate is refused."""
    from selfimitate_jax.sim import EpisodeSpec, simulate_at_rate

    monkeypatch.setenv("SELFIMITATE_CACHE", str(tmp_path))
    spec = EpisodeSpec(("RAR90", "RAL90"), 4.0, "fluid", noise=0.01)
    at30, at60 = simulate_at_rate(spec, 30), simulate_at_rate(spec, 60)
    assert (at30.fps, at60.fps) == (30.0, 60.0)
    clean30, clean60 = (simulate_at_rate(spec.clean(), f, cache=False) for f in (30, 60))
    np.testing.assert_array_equal(clean60.frames[::2], clean30.frames)
    np.testing.assert_array_equal(clean60.joints[::2], clean30.joints)
    np.testing.assert_array_equal(at30.starts, two_actions.starts)
    np.testing.assert_array_equal(at30.ends, two_actions.ends)
    np.testing.assert_allclose(at30.joints, two_actions.joints, atol=1e-3)
    s60, e60 = spec.schedule().frame_bounds(60)
    np.testing.assert_array_equal(at60.starts, s60)
    np.testing.assert_array_equal(at60.ends, e60)
    assert len(at60.frames) == 2 * len(at30.frames)
    assert not np.array_equal(at60.frames, clean60.frames)  # sensor noise on every recorded frame
    assert any(p.name.endswith("_60fps_c.npz") for p in tmp_path.rglob("*.npz"))  # cached, clean
    with pytest.raises(InputError, match="fps must divide the physics rate.*got 7"):
        simulate_at_rate(spec, 7)


def test_frame_rates_report_writes_one_row_per_rate_and_mode(tmp_path):
    from selfimitate_jax.reproductions import frame_rates

    base = dict(group="fixed", speed=2.5, err_start=1.0, err_end=2.0, latency_s=0.3, actions=30)
    rows = [dict(base, fps=60, mode="native", group_of_frames=1, seen_fps=60.0, acc_start=80.0, acc_end=90.0,
                 f1=0.7, segments=40),
            dict(base, fps=60, mode="matched", group_of_frames=2, seen_fps=30.0, acc_start=90.0, acc_end=92.0,
                 f1=0.8, segments=31)]
    summ = frame_rates.summary(rows)
    assert [(s["fps"], s["mode"]) for s in summ] == [(60, "native"), (60, "matched")]
    assert summ[1]["score"] == pytest.approx(0.91 + 0.8)
    csv_path, md_path = frame_rates.write(rows, tmp_path, "cmd")
    assert len(csv_path.read_text().strip().splitlines()) == 3
    md = md_path.read_text()
    assert "| 60 | matched | 30 | 90.00 | 92.00 | 0.800 | 1.7100 | 0.30 | 31 |" in md
    assert [rate.margin_frames(f) for f in (10, 15, 20, 30, 50, 60)] == [1, 1, 2, 3, 5, 6]


def test_a_60_fps_video_is_matched_by_the_rate_its_container_gives(tmp_path, capsys, two_actions,
                                                                     write_video):
    """The rate comes from the file (OpenCV's CAP_PROP_FPS): the same frames written at 60 fps are
    averaged in pairs, at 30 fps they are not; --fps overrides the container."""
    from selfimitate_jax.cli import main

    frames = two_actions.frames[:60]
    out = tmp_path / "seg.json"
    zetas = {}
    for fps in (30, 60):
        video = tmp_path / f"clip{fps}.avi"
        write_video(video, frames, fps)
        assert main(["segment", str(video), "--out", str(out)]) == 0
        d = json.loads(out.read_text())
        assert d["fps"] == pytest.approx(fps) and d["num_frames"] == 60
        assert d["rate"]["group"] == fps // 30 and len(d["zeta"]) == 60 // (fps // 30)
        zetas[fps] = d["zeta"]
    assert "60 fps input: frames averaged in groups of 2" in capsys.readouterr().err
    assert main(["segment", str(tmp_path / "clip60.avi"), "--fps", "30", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["rate"]["group"] == 1 and d["zeta"] == zetas[30]  # the same decoded frames, every one


def test_a_video_that_reports_no_frame_rate_is_taken_at_30_fps_and_said(tmp_path, capsys, monkeypatch):
    cv2 = pytest.importorskip("cv2")
    from selfimitate_jax.cli import main

    rng = np.random.default_rng(0)

    class Capture:  # a decoder whose container gives no frame rate (CAP_PROP_FPS 0)
        def __init__(self, _path):
            self.frames = [rng.integers(0, 255, (60, 80), dtype=np.uint8) for _ in range(40)]

        def isOpened(self):  # noqa: N802 - OpenCV's name
            return True

        def read(self):
            return (True, self.frames.pop(0)) if self.frames else (False, None)

        def get(self, prop):
            return 40.0 if prop == cv2.CAP_PROP_FRAME_COUNT else 0.0

        def release(self):
            pass

    monkeypatch.setattr(cv2, "VideoCapture", Capture)
    video = tmp_path / "norate.avi"
    video.write_bytes(b"")
    out = tmp_path / "seg.json"
    assert main(["segment", str(video), "--out", str(out)]) == 0
    assert f"{video} reports no frame rate; taking 30 fps (--fps sets it)" in capsys.readouterr().err
    d = json.loads(out.read_text())
    assert d["fps"] == 30 and d["video"]["fps_reported"] is False and d["rate"]["group"] == 1
    assert main(["segment", str(video), "--fps", "60", "--out", str(out)]) == 0
    assert "reports no frame rate" not in capsys.readouterr().err
    assert json.loads(out.read_text())["rate"]["group"] == 2


def _pictures(n, rng=None):
    """``n`` distinct noisy 4×3 frames: a live camera's, every value changes from one to the next."""
    rng = rng or np.random.default_rng(0)
    return rng.random((n, 12)).astype(np.float32)


def _clean_pictures(n):
    """``n`` distinct 4×3 frames without noise: only one value of twelve changes (something moving)."""
    xs = np.full((n, 12), 0.5, np.float32)
    xs[:, 0] = np.arange(n) / n
    return xs


def test_find_repeats_reads_the_cameras_pace():
    pics = _clean_pictures(40)
    fresh = rate.find_repeats(pics, span=2)
    assert (fresh.repeated, fresh.runs, fresh.every, fresh.slow, fresh.kept) == (0, 40, 1.0, False, None)
    assert fresh.changed == pytest.approx(1 / 12) and not fresh.live and fresh.filled == 0
    # a 10 fps camera in a 30 fps file: runs of 3, its copies blended; without the blend one frame of
    # each picture kept
    blended = rate.find_repeats(np.repeat(pics, 3, axis=0), span=2)
    assert blended.slow and not blended.live and blended.kept is None and blended.filled == 78
    tri = rate.find_repeats(np.repeat(pics, 3, axis=0), span=2, blend=False)
    assert (tri.repeated, tri.runs, tri.every, tri.slow) == (80, 40, 3.0, True)
    np.testing.assert_array_equal(tri.kept, np.arange(0, 120, 3))
    assert tri.to_json() == {"repeated": 80, "runs": 40, "every": 3.0, "span": 2, "slow": True, "kept": 40,
                             "changed": 0.0833, "live": False, "filled": 0, "near": 0}
    # 15 fps in 30: δ over 2 frames still compares distinct pictures; over 1 it would not
    assert not rate.find_repeats(np.repeat(pics, 2, axis=0), span=2).slow
    assert rate.find_repeats(np.repeat(pics, 2, axis=0), span=1).slow
    # 12 fps in 30: runs of 2 and 3, every 2.5 frames, the first frame of each run kept
    idx = (np.floor(np.arange(100) * 12 / 30) * 30 / 12 + 1e-9).astype(int)
    twelve = rate.find_repeats(_clean_pictures(100)[idx], span=2, blend=False)
    assert twelve.every == pytest.approx(2.5) and twelve.slow
    np.testing.assert_array_equal(twelve.kept, np.flatnonzero(np.diff(idx, prepend=-1)))
    # a pause seen without noise is one long run: it neither makes a 30 fps stream slow nor, in a slow
    # one, shrinks to one frame (a 30-frame pause at every 3 keeps 10)
    paused = np.concatenate([pics[:20], np.repeat(pics[20:21], 40, axis=0), pics[21:]])
    p = rate.find_repeats(paused, span=2)
    assert (p.repeated, p.every, p.slow) == (39, 1.0, False)
    slow = rate.find_repeats(np.concatenate([np.repeat(pics[:20], 3, axis=0), np.repeat(pics[20:21], 30, axis=0),
                                             np.repeat(pics[21:], 3, axis=0)]), span=2, blend=False)
    assert slow.every == 3.0 and len(slow.kept) == 20 + 10 + 19
    np.testing.assert_array_equal(slow.kept[20:30], 60 + np.arange(0, 30, 3))
    # too few runs to read a pace from: a still picture, a short clip
    for xs in (np.repeat(pics[:1], 50, axis=0), np.repeat(pics[:5], 4, axis=0), pics[:0]):
        r = rate.find_repeats(xs, span=2)
        assert not r.slow and r.kept is None


def test_a_live_cameras_copies_are_counted_to_be_blended_whatever_the_pace():
    """In a noisy picture an exact copy is a held frame: none is kept out, each held copy is counted to
    be filled, at 10 fps in 30 as for a recorder's padding; a long run (a stall) and the last run are
    not; with ``blend`` off the slow camera is read as a picture without noise is."""
    pics = _pictures(40)
    tri = rate.find_repeats(np.repeat(pics, 3, axis=0), span=2)
    assert tri.live and tri.changed == 1.0 and tri.slow and tri.kept is None
    assert tri.filled == 78  # 2 copies in each of 39 runs; the last has no picture after it
    assert tri.to_json()["filled"] == 78 and tri.to_json()["live"] is True
    kept = rate.find_repeats(np.repeat(pics, 3, axis=0), span=2, blend=False)
    assert kept.filled == 0 and len(kept.kept) == 40
    dropped = pics[[0, 1, 1, 2, 3, 3, 3, 4, 5] + list(range(6, 40))]
    d = rate.find_repeats(dropped, span=2)
    assert (d.repeated, d.filled, d.slow, d.kept) == (3, 3, False, None)
    stalled = np.concatenate([pics[:20], np.repeat(pics[20:21], 30, axis=0), pics[21:]])
    s = rate.find_repeats(stalled, span=2)
    assert (s.repeated, s.filled) == (29, 0)


def test_fill_held_blends_each_copy_from_the_pictures_either_side():
    pics = _pictures(6).astype(np.float64)
    xs = pics[[0, 0, 0, 1, 2, 2, 3, 4, 4]]
    out = rate.fill_held(xs)
    assert out.dtype == np.float64
    want = np.stack([pics[0], 2 / 3 * pics[0] + 1 / 3 * pics[1], 1 / 3 * pics[0] + 2 / 3 * pics[1], pics[1],
                     pics[2], (pics[2] + pics[3]) / 2, pics[3], pics[4], pics[4]])  # the last run stays
    np.testing.assert_allclose(out, want, rtol=0, atol=1e-15)
    # a run longer than twice the median run and one stays: a picture that stood still
    still = pics[[0, 1, 2] + [3] * 6 + [4, 5]]
    np.testing.assert_array_equal(rate.fill_held(still), still)
    # frames (T, H, W) and uint8 in, float32 out; nothing to fill leaves the frames as they are
    img = (np.repeat(_pictures(8).reshape(8, 3, 4), 2, axis=0) * 255).astype(np.uint8)
    got = rate.fill_held(img)
    assert got.dtype == np.float32 and got.shape == img.shape
    np.testing.assert_allclose(got[1], (img[0].astype(np.float32) + img[2]) / 2)
    np.testing.assert_array_equal(rate.fill_held(pics), pics.astype(np.float64))
    assert rate.fill_held(pics[:1]).shape == (1, 12)


@pytest.mark.lenient_promotion
def test_blending_a_recorders_padding_brings_the_frames_it_dropped_back_nearer(two_actions):
    """Every 4th frame dropped from a 30 fps recording and padded with the frame before: the blended
    copies are nearer the frames that were dropped than the copies were, over the frames of the clip's
    actions."""
    from selfimitate_jax import frames as fr

    xs = fr.preprocess(two_actions.frames, ksfa.default_config().frame_size)
    t = np.arange(len(xs))
    idx = np.where(t % 4 == 2, t - 1, t)
    padded = xs[idx]
    filled = rate.fill_held(padded)
    held = np.flatnonzero(idx != t)
    assert rate.find_repeats(padded, span=2).filled == len(held) > 20
    moving = held[np.any([(held >= a) & (held <= b) for a, b in zip(two_actions.starts, two_actions.ends)], axis=0)]
    assert len(moving) > 5
    err_pad = np.sqrt(np.mean((padded[moving] - xs[moving]) ** 2))
    err_fill = np.sqrt(np.mean((filled[moving] - xs[moving]) ** 2))
    assert err_fill < err_pad


def _moving_clip(seed=0):
    """``(110, 12)`` frames: 40 still, one value ramping over 30 frames, 40 still; an encoder's jitter
    of 1e-4 on every value (a lossy file's picture: a still step is about a seventh of a moving one)."""
    xs = np.full((110, 12), 0.5)
    xs[40:70, 0] = 0.5 + 0.01 * np.arange(1, 31)
    xs[70:, 0] = 0.8
    return xs + np.random.default_rng(seed).normal(0, 1e-4, xs.shape)


def test_find_near_copies_reads_a_lossy_files_copies_in_motion():
    """A padded frame re-coded (the frame before and the encoder's jitter), an exact copy, and two in a
    row, each in the ramp, are near copies; a copy at the ramp's onset and the still frames are not; a
    live camera's frames have none. fill_near blends each as fill_held blends an exact copy."""
    clean = _moving_clip()
    xs = clean.copy()
    jitter = np.random.default_rng(1).normal(0, 1e-4, (4, 12))
    xs[50] = xs[49] + jitter[0]            # a padded frame, re-coded
    xs[58] = xs[57]                         # an exact copy
    xs[64:66] = xs[63] + jitter[1:3]        # two dropped in a row
    xs[40] = xs[39] + jitter[3]             # the onset's first moving frame padded: the scene was still
    firsts, lengths = rate.find_near_copies(xs)
    assert list(zip(firsts.tolist(), lengths.tolist())) == [(49, 2), (57, 2), (63, 3)]
    assert rate.find_near_copies(clean)[0].size == 0
    # 40 clips end to end (4,400 frames: the steps are measured in chunks of 4,096): each clip's runs
    firsts40, lengths40 = rate.find_near_copies(np.concatenate([xs] * 40))
    assert firsts40.tolist() == [a + 110 * k for k in range(40) for a in (49, 57, 63)]
    assert lengths40.tolist() == [2, 2, 3] * 40
    out = rate.fill_near(xs)
    assert out.dtype == np.float64
    np.testing.assert_allclose(out[50], (xs[49] + xs[51]) / 2)
    np.testing.assert_allclose(out[64:66], [(2 * xs[63] + xs[66]) / 3, (xs[63] + 2 * xs[66]) / 3])
    np.testing.assert_array_equal(np.delete(out, [50, 58, 64, 65], axis=0), np.delete(xs, [50, 58, 64, 65], axis=0))
    moved = [50, 58, 64, 65]
    assert np.abs(out[moved, 0] - clean[moved, 0]).max() < 2e-3 < np.abs(xs[moved, 0] - clean[moved, 0]).min()
    # the longest run blended: more copies than NEAR_HOLD − 1 are a stall, not a recorder's padding
    assert rate.find_near_copies(xs, max_hold=2)[1].tolist() == [2, 2]
    # a live camera's frames (sensor noise on every value): its steps never fall under a ninth of the next
    live = xs + np.random.default_rng(2).normal(0, 0.01, xs.shape)
    live[58] = live[57]
    assert rate.find_near_copies(live)[0].size == 0
    assert rate.find_near_copies(xs[:3])[0].size == 0 and rate.fill_near(xs[:3].astype(np.float32)).dtype == np.float32


@pytest.mark.lenient_promotion
def test_a_video_files_near_copies_are_blended_and_said(tmp_path, capsys, clean_two_actions, write_video):
    """The clip without noise, every 4th frame padded with the one before, in an MJPG file (its decoder
    repeats a copy exactly) and in an .npz: segment blends the copies in motion of the video
    (rate.fill_near), says so and counts them; the .npz's frames, which no encoder re-coded, and
    --native-rate are segmented as they are."""
    from selfimitate_jax import frames as fr
    from selfimitate_jax.cli import main
    from selfimitate_jax.commands.segment import segment_at_rate

    t = np.arange(len(clean_two_actions.frames))
    raw = clean_two_actions.frames[np.where(t % 4 == 2, t - 1, t)]
    video = write_video(tmp_path / "padded.avi", raw, 30)
    xs = fr.preprocess_video(video)
    runs = rate.find_near_copies(xs)
    n = int(np.sum(runs[1] - 1))
    assert n > 5
    out = tmp_path / "seg.json"
    assert main(["segment", str(video), "--out", str(out)]) == 0
    assert f"{n} frames of {video} nearly repeat the picture before them" in capsys.readouterr().err
    d = json.loads(out.read_text())
    assert d["repeats"]["near"] == n and not d["repeats"]["live"] and d["repeats"]["filled"] == 0
    want = segment_at_rate(rate.fill_near(xs, runs), 30.0, progress=False)
    assert d["zeta"] == [float(z) for z in want["zeta"]] and d["segments"] == want["segments"]
    assert main(["segment", str(video), "--native-rate", "--out", str(out)]) == 0
    assert "nearly repeat" not in capsys.readouterr().err and json.loads(out.read_text())["repeats"]["near"] == 0
    ep = tmp_path / "padded.npz"
    np.savez(ep, frames=raw)
    assert main(["segment", str(ep), "--out", str(out)]) == 0
    assert "nearly repeat" not in capsys.readouterr().err and json.loads(out.read_text())["repeats"]["near"] == 0


def test_from_kept_maps_the_kept_frames_back():
    segs, dec = rate.from_kept(np.array([0, 3, 6, 9]), 12, [[1, 2], [3, 3]], [[2, -1], [3, 3]])
    assert segs == [[3, 8], [9, 11]]  # a start at its frame, an end at the last frame of its picture
    assert dec == [[6, -1], [9, 9]]   # a decision at the frame it was made on; none stays none


@pytest.mark.lenient_promotion
def test_repeated_pictures_are_segmented_at_the_pictures_rate(tmp_path, capsys, clean_two_actions):
    """Each picture without noise shown three times (a 10 fps camera in a 30 fps file). Without the
    blend: segmented as the pictures themselves at 10 fps, mapped to the file's frames, the counts given
    in the file's frames. By default (and in the CLI) its copies are blended, and said; with
    --native-rate every frame is kept, and said."""
    from selfimitate_jax import frames as fr
    from selfimitate_jax.cli import main
    from selfimitate_jax.commands.segment import segment_at_rate, segment_frames

    two_actions = clean_two_actions
    raw = two_actions.frames
    n = len(raw)
    at10 = segment_frames(raw, fps=10, progress=False)
    tri = segment_frames(np.repeat(raw, 3, axis=0), fps=30, progress=False, blend_held=False)
    np.testing.assert_array_equal(tri["zeta"], at10["zeta"])
    assert len(at10["segments"]) >= 1
    assert tri["segments"] == [[3 * a, 3 * b + 2] for a, b in at10["segments"]]
    assert tri["decided"] == [[3 * a if a >= 0 else a, 3 * b if b >= 0 else b] for a, b in at10["decided"]]
    rep = {k: v for k, v in tri["repeats"].items() if k != "changed"}
    assert rep == {"repeated": 2 * n, "runs": n, "every": 3.0, "span": 2, "slow": True, "kept": n,
                   "live": False, "filled": 0, "near": 0}
    assert tri["repeats"]["changed"] <= rate.LIVE_CHANGE
    assert tri["num_frames"] == 3 * n
    assert (tri["rate"]["input_fps"], tri["rate"]["picture_fps"], tri["rate"]["seen_fps"]) == (30, 10, 10)
    assert tri["rate"]["counts_stated"]["min_duration"] == 6 and tri["rate"]["counts"]["min_duration"] == 2
    assert at10["repeats"]["repeated"] == 0 and at10["repeats"]["kept"] is None
    # a count given is in the file's frames: 9 of them are 3 pictures
    xs = np.repeat(fr.preprocess(raw), 3, axis=0)
    r9 = segment_at_rate(xs, 30.0, rule={"min_duration": 9}, progress=False, blend_held=False)["rate"]
    assert (r9["counts_stated"]["min_duration"], r9["counts"]["min_duration"]) == (9, 3)

    ep = tmp_path / "ep.npz"
    np.savez(ep, frames=np.repeat(raw, 3, axis=0), starts=3 * np.asarray(two_actions.starts),
             ends=3 * np.asarray(two_actions.ends) + 2, fps=30.0)
    out = tmp_path / "seg.json"
    assert main(["segment", str(ep), "--out", str(out)]) == 0
    assert (f"{2 * n} of {3 * n} frames of {ep} repeat the frame before them (the picture changes every 3 "
            f"frames, a slower camera's): {2 * n - 2} held copies are blended from the pictures either side"
            in capsys.readouterr().err)
    d = json.loads(out.read_text())
    blended = segment_at_rate(rate.fill_held(xs), 30.0, progress=False)
    assert d["segments"] == blended["segments"] and d["zeta"] == [float(z) for z in blended["zeta"]]
    assert d["repeats"]["filled"] == 2 * n - 2 and d["repeats"]["kept"] is None and len(d["zeta"]) == 3 * n
    assert d["rate"]["counts"] == d["rate"]["counts_stated"]  # every frame, at the file's rate
    assert main(["segment", str(ep), "--native-rate", "--out", str(out)]) == 0
    assert ("more than the 2 Inc-KSFA's temporal difference spans): with --native-rate every frame is kept"
            in capsys.readouterr().err)
    d = json.loads(out.read_text())
    assert d["repeats"]["kept"] is None and d["repeats"]["slow"] and len(d["zeta"]) == 3 * n
    assert d["repeats"]["filled"] == 0


def test_repeated_frames_report_shows_what_each_slow_camera_films(tmp_path):
    from selfimitate_jax.reproductions import repeated_frames as rf

    assert rf.shown(6, 30.0).tolist() == list(range(6))
    assert rf.shown(9, 10.0).tolist() == [0, 0, 0, 3, 3, 3, 6, 6, 6]
    assert rf.shown(10, 12.0).tolist() == [0, 0, 0, 3, 3, 5, 5, 5, 8, 8]  # runs of 3 and 2, 2.5 frames a picture
    dropped = rf.shown(2000, None)
    assert dropped[0] == 0 and np.all(dropped <= np.arange(2000))
    assert np.mean(dropped != np.arange(2000)) == pytest.approx(rf.DROPPED, abs=0.02)
    assert np.mean(rf.shown(4000, None, seed=3, dropped=0.2) != np.arange(4000)) == pytest.approx(0.2, abs=0.02)
    base = dict(set="Table 3", group="fixed", speed=2.5, err_start=1.0, err_end=2.0, actions=30)
    rows = [dict(base, pace="10 fps: runs of 3", mode="native", every=3.0, kept=300, filled=0, acc_start=60.0,
                 acc_end=62.0, f1=0.5, segments=20),
            dict(base, pace="10 fps: runs of 3", mode="one per picture", every=3.0, kept=100, filled=0,
                 acc_start=85.0, acc_end=87.0, f1=0.75, segments=33),
            dict(base, pace="10 fps: runs of 3", mode="default", every=3.0, kept=300, filled=198,
                 acc_start=90.0, acc_end=91.0, f1=0.9, segments=31)]
    csv_path, md_path = rf.write(rows, tmp_path, "cmd")
    assert len(csv_path.read_text().strip().splitlines()) == 4
    md = md_path.read_text()
    assert "| Table 3 | 10 fps: runs of 3 | one per picture | 3 | 0 | 85.00 | 87.00 | 0.750 | 1.6100 | 33 |" in md
    assert "| Table 3 | 10 fps: runs of 3 | default | 3 | 198 | 90.00 | 91.00 | 0.900 | 1.8050 | 31 |" in md
    assert md.endswith(rf.NOTES)
    assert rf.read_rows(csv_path) == rows


def test_the_committed_repeated_frames_report_is_made_from_its_csv(tmp_path):
    """results/repeated_frames.md is what :func:`write` makes of results/repeated_frames.csv, to the byte."""
    from pathlib import Path

    from selfimitate_jax.reproductions import repeated_frames as rf

    results = Path(__file__).resolve().parents[1] / "results"
    rf.write(rf.read_rows(results / "repeated_frames.csv"), tmp_path, "selfimitate reproduce repeated_frames")
    assert (tmp_path / "repeated_frames.md").read_text() == (results / "repeated_frames.md").read_text()


@pytest.mark.lenient_promotion
def test_a_slow_cameras_video_is_read_as_its_pictures(tmp_path, clean_two_actions, write_video):
    """The same pictures without noise in an MJPG file at 10 fps, and each three times in one at 30 fps:
    the decoder repeats the copies exactly (each picture decodes as in the 10 fps file), so the 30 fps
    file is segmented as the 10 fps file's pictures, each copy blended, in its own frames."""
    from selfimitate_jax import frames as fr
    from selfimitate_jax.cli import main
    from selfimitate_jax.commands.segment import segment_at_rate

    two_actions = clean_two_actions
    out = tmp_path / "seg.json"
    got, xs = {}, {}
    for fps, frames in ((10, two_actions.frames), (30, np.repeat(two_actions.frames, 3, axis=0))):
        video = write_video(tmp_path / f"clip{fps}.avi", frames, fps)
        xs[fps] = fr.preprocess_video(video)
        assert main(["segment", str(video), "--out", str(out)]) == 0
        got[fps] = json.loads(out.read_text())
    n = len(two_actions.frames)
    np.testing.assert_array_equal(xs[30], np.repeat(xs[10], 3, axis=0))
    assert got[30]["repeats"]["filled"] == 2 * n - 2 and got[30]["repeats"]["every"] == 3.0
    assert got[10]["repeats"]["filled"] == 0 and not got[10]["repeats"]["slow"]
    want = segment_at_rate(rate.fill_held(np.repeat(xs[10], 3, axis=0)), 30.0, progress=False)
    assert got[30]["zeta"] == [float(z) for z in want["zeta"]] and got[30]["segments"] == want["segments"]
    assert len(got[30]["segments"]) >= 1


@pytest.mark.lenient_promotion
def test_a_live_cameras_held_frames_are_blended_and_said(tmp_path, capsys, two_actions, write_video):
    """The noisy clip's pictures each three times in a 30 fps file (an .npz, and an MJPG video, whose
    decoder repeats the copies exactly): every frame is segmented, the held copies blended first, as
    :func:`rate.fill_held` blends them, and said; --native-rate keeps them as they are."""
    from selfimitate_jax import frames as fr
    from selfimitate_jax.cli import main
    from selfimitate_jax.commands.segment import segment_at_rate, segment_frames

    raw = np.repeat(two_actions.frames, 3, axis=0)
    n = len(raw)
    res = segment_frames(raw, progress=False)
    rep = res["repeats"]
    assert rep["live"] and rep["slow"] and rep["kept"] is None and rep["repeated"] == 2 * n // 3
    assert rep["filled"] == 2 * n // 3 - 2  # the last picture's copies have no picture after them
    assert len(res["zeta"]) == n and res["num_frames"] == n and len(res["segments"]) >= 1
    blended = segment_at_rate(rate.fill_held(fr.preprocess(raw)), 30.0, progress=False)
    np.testing.assert_array_equal(res["zeta"], blended["zeta"])
    assert res["segments"] == blended["segments"] and blended["repeats"]["repeated"] == 2  # the last run

    ep = tmp_path / "ep.npz"
    np.savez(ep, frames=raw, starts=3 * np.asarray(two_actions.starts), ends=3 * np.asarray(two_actions.ends) + 2)
    out = tmp_path / "seg.json"
    assert main(["segment", str(ep), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert (f"{2 * n // 3} of {n} frames of {ep} repeat the frame before them, in a live camera's picture"
            in err and f"{2 * n // 3 - 2} held copies are blended from the pictures either side" in err)
    d = json.loads(out.read_text())
    assert d["segments"] == res["segments"] and d["repeats"] == rep
    assert main(["segment", str(ep), "--native-rate", "--out", str(out)]) == 0
    assert "with --native-rate every frame is kept" in capsys.readouterr().err
    assert json.loads(out.read_text())["repeats"]["filled"] == 0

    video = write_video(tmp_path / "clip30.avi", raw, 30)
    assert main(["segment", str(video), "--out", str(out)]) == 0
    v = json.loads(out.read_text())["repeats"]
    assert v["live"] and v["filled"] == 2 * n // 3 - 2 and v["kept"] is None


def _fed(held, xs):
    out = [y for x in xs for y in held.push(x)] + held.flush()
    return np.stack(out)


def test_held_frames_online_feed_what_fill_held_makes():
    """Pushed frame by frame, a live camera's stream comes out as :func:`rate.fill_held` makes it, each
    frame once and in order: a recorder's padding, and a 10 fps camera in a 30 fps file, whose first
    picture's copies come before any change and are fed as they are."""
    pics = _pictures(30)
    padded = pics[[0, 1, 2, 2, 3, 4, 4, 4, 5] + list(range(6, 30))]
    held = rate.HeldFrames()
    np.testing.assert_array_equal(_fed(held, padded), rate.fill_held(padded))
    assert (held.filled, held.passed) == (3, 0)
    tri = pics[np.repeat(np.arange(30), 3)]
    held = rate.HeldFrames()
    fed = _fed(held, tri)
    assert len(fed) == len(tri)
    np.testing.assert_array_equal(fed[:3], tri[:3])
    np.testing.assert_array_equal(fed[3:], rate.fill_held(tri)[3:])  # the last picture's copies as they are
    assert (held.filled, held.passed) == (2 * 28, 4)


def test_held_frames_pass_still_scenes_stalls_and_pictures_without_noise():
    pics = _pictures(20)
    # a stall of 12 frames: held back up to max_hold − 1 = 7 copies, then all fed as they are, at once
    xs = np.concatenate([pics[:10], np.repeat(pics[10:11], 12, axis=0), pics[11:]])
    held = rate.HeldFrames()
    got = [held.push(x) for x in xs]
    assert [len(g) for g in got[10:22]] == [1] + [0] * 7 + [8, 1, 1, 1]
    assert held.passed == 11 and held.filled == 0
    np.testing.assert_array_equal(_fed(rate.HeldFrames(), xs), xs)
    # a picture without noise: copies fed at once, as they are
    clean = _clean_pictures(20)[np.repeat(np.arange(20), 3)]
    held = rate.HeldFrames()
    assert all(len(held.push(x)) == 1 for x in clean)
    assert held.filled == 0 and held.passed == 40 and not held.live
    with pytest.raises(InputError, match="max_hold must be a whole number of frames ≥ 1, got 0"):
        rate.HeldFrames(0)


@pytest.mark.lenient_promotion
def test_a_live_segmenter_fed_through_held_frames_sees_what_segment_does(two_actions):
    """The noisy clip as a 10 fps camera in a 30 fps file (its first three frames its own, so that the
    picture has changed before the first copy), segmented live: frame by frame through
    :class:`rate.HeldFrames` into :func:`segmenter.update`. It is fed what ``segment`` segments, and
    gives the same ζ and the same segments."""
    import functools

    import jax

    from selfimitate_jax import frames as fr, segmenter
    from selfimitate_jax.commands.segment import segment_at_rate

    clip = fr.preprocess(two_actions.frames, ksfa.default_config().frame_size)
    xs = np.concatenate([clip[:3], np.repeat(clip[3:], 3, axis=0)])
    cfg, kp, bp = ksfa.default_config(), ksfa.default_params(), boundaries.default_params()
    off = segment_at_rate(xs, 30.0, progress=False)
    step = jax.jit(functools.partial(segmenter.update, cfg))
    state, held, fed, zeta, decisions = segmenter.init(cfg, kp, bp), rate.HeldFrames(), [], [], []
    for x in [y for x in xs for y in held.push(x)] + held.flush():
        state, info = step(kp, bp, state, x)
        fed.append(x)
        zeta.append(float(info.ksfa.zeta))
        decisions.append(info.decision)
    np.testing.assert_array_equal(np.stack(fed), rate.fill_held(xs))
    assert held.filled == off["repeats"]["filled"] > 0 and held.passed == 2  # the last picture's copies
    np.testing.assert_array_equal(np.float32(zeta), np.float32(off["zeta"]))
    decs = jax.tree.map(lambda *a: np.stack(a), *decisions)
    assert [list(s) for s in segmenter.segments(decs, segmenter.finish(state))] == off["segments"]
    assert len(off["segments"]) >= 1
