"""`selfimitate segment`: .npz and video inputs, the JSON written, and bad input (one line, exit 2)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from selfimitate_jax import frames as fr
from selfimitate_jax.cli import main
from selfimitate_jax.errors import InputError


def _frames(num=180, h=60, w=80, seed=0):
    """A bright block that rests, slides right, rests, slides back (uint8)."""
    rng = np.random.default_rng(seed)
    out = np.full((num, h, w), 60, np.float32)
    pos = np.zeros(num)
    pos[40:70] = np.linspace(0, 30, 30)
    pos[70:110] = 30
    pos[110:140] = np.linspace(30, 0, 30)
    for t in range(num):
        x = int(10 + pos[t])
        out[t, 20:40, x:x + 12] = 220
    out += rng.normal(0, 2.5, out.shape)
    return np.clip(out, 0, 255).astype(np.uint8)


def test_npz_with_ground_truth(tmp_path, capsys):
    path = tmp_path / "ep.npz"
    np.savez(path, frames=_frames(), starts=np.array([40, 110]), ends=np.array([69, 139]))
    out = tmp_path / "seg.json"
    assert main(["segment", str(path), "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert len(res["zeta"]) == 180 and np.isfinite(res["zeta"]).all()
    assert res["settings"]["boundary_params"]["tau"] > 0
    assert res["settings"]["ksfa_config"]["frame_size"] == [40, 30]
    from selfimitate_jax import ksfa
    assert res["settings"]["ksfa_config"]["lag"] == ksfa.default_config().lag
    assert res["metrics"]["num_true"] == 2
    segs = res["segments"]
    assert len(segs) >= 1 and all(s <= e for s, e in segs)
    # both slides are found: some detected segment overlaps each true action
    for s, e in [(40, 69), (110, 139)]:
        assert any(ps <= e and pe >= s for ps, pe in segs)
    assert "accuracy start" in capsys.readouterr().out
    # --noise-gate reaches the rule and the JSON; ζ does not depend on it
    from selfimitate_jax import boundaries
    assert res["settings"]["boundary_params"]["noise_gate"] == \
        pytest.approx(float(boundaries.default_params().noise_gate))
    assert main(["segment", str(path), "--noise-gate", "5", "--out", str(out)]) == 0
    gated = json.loads(out.read_text())
    assert gated["settings"]["boundary_params"]["noise_gate"] == pytest.approx(5.0)
    assert gated["zeta"] == res["zeta"]


def test_out_dash_writes_the_json_to_standard_output(tmp_path, capsys, monkeypatch):
    """``--out -``: the JSON (the file's, byte for byte) on stdout for a pipe, the summary line on stderr;
    no file named "-"; a stream too."""
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "ep.npz"
    np.savez(path, frames=_frames(), starts=np.array([40, 110]), ends=np.array([69, 139]))
    assert main(["segment", str(path), "--out", "seg.json"]) == 0
    capsys.readouterr()
    assert main(["segment", str(path), "--out", "-"]) == 0
    got = capsys.readouterr()
    assert got.out == (tmp_path / "seg.json").read_text() + "\n"
    assert "-> standard output; accuracy start" in got.err and not (tmp_path / "-").exists()
    t = np.arange(200) / 20.0
    np.savetxt(tmp_path / "log.csv", np.stack([np.sin(t), np.cos(t)], 1) * (t[:, None] > 3), delimiter=",",
               header="a,b", comments="")
    assert main(["segment", "log.csv", "--fps", "20", "--out", "-"]) == 0
    got = capsys.readouterr()
    assert json.loads(got.out)["num_frames"] == 200 and "frames (10.0 s at 20 fps) -> standard output" in got.err


def test_reversal_flag_reaches_the_rule_with_the_frames_motion_cue(tmp_path):
    """--reversal: the segments are boundaries.detect's on the JSON's ζ with that value and the motion
    cue of the frames Inc-KSFA read (boundaries.motion_turn); the settings record it."""
    import jax.numpy as jnp

    from selfimitate_jax import boundaries, ksfa
    from selfimitate_jax.commands.segment import load_input

    path = tmp_path / "ep.npz"
    np.savez(path, frames=_frames(), starts=np.array([40, 110]), ends=np.array([69, 139]))
    out = tmp_path / "seg.json"
    assert main(["segment", str(path), "--reversal", "-0.8", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["settings"]["boundary_params"]["reversal"] == pytest.approx(-0.8)
    assert "--reversal" in res["settings"]["given"]
    xs = load_input(path)[0]
    turn = boundaries.motion_turn(jnp.asarray(xs), ksfa.default_config().lag)
    zeta = jnp.asarray(np.asarray(res["zeta"], np.float32))
    rule = boundaries.replace_params(boundaries.default_params(), reversal=-0.8)
    segs, _ = boundaries.segments_from_info(boundaries.detect(zeta, jnp.ones(len(zeta), bool), rule, turn))
    assert res["segments"] == [list(s) for s in segs]
    # without the flag: the package's threshold, with the same cue
    assert main(["segment", str(path), "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["settings"]["boundary_params"]["reversal"] == pytest.approx(boundaries.REVERSAL_THRESHOLD)
    segs, _ = boundaries.segments_from_info(boundaries.detect(zeta, jnp.ones(len(zeta), bool),
                                                              boundaries.default_params(), turn))
    assert res["segments"] == [list(s) for s in segs]


def test_decision_rule_flags_reach_the_rule(tmp_path):
    """--hysteresis / --min-duration / --smooth / --join-gap / --onset-gate / --start-lead (with --tau,
    --noise-gate) set the whole decision rule: the JSON's settings and segments are boundaries.detect's
    with those values."""
    import jax.numpy as jnp

    from selfimitate_jax import boundaries, ksfa
    from selfimitate_jax.commands.segment import load_input

    path = tmp_path / "ep.npz"
    np.savez(path, frames=_frames(), starts=np.array([40, 110]), ends=np.array([69, 139]))
    out = tmp_path / "seg.json"
    rule = dict(tau=0.2, noise_gate=4.0, hysteresis=0.5, min_duration=4, smooth=2, join_gap=16,
                onset_gate=2.0, start_lead=3)
    flags = [x for k, v in rule.items() for x in (f"--{k.replace('_', '-')}", f"{v:g}")]
    assert main(["segment", str(path), *flags, "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    got = res["settings"]["boundary_params"]
    assert {k: got[k] for k in rule} == pytest.approx(rule)
    assert res["settings"]["given"] == sorted(f"--{k.replace('_', '-')}" for k in rule)
    assert all(isinstance(got[k], int) for k in ("smooth", "join_gap", "start_lead"))
    zeta = jnp.asarray(np.asarray(res["zeta"], np.float32))
    turn = boundaries.motion_turn(jnp.asarray(load_input(path)[0]), ksfa.default_config().lag)
    info = boundaries.detect(zeta, jnp.ones(len(zeta), bool), boundaries.make_params(**rule), turn)
    segs, _ = boundaries.segments_from_info(info)
    assert res["segments"] == [list(s) for s in segs]
    # the noisy-camera rule's flags, as the help and results/table3.md give them, are that rule
    assert main(["segment", str(path), *boundaries.noisy_camera_flags().split(), "--out", str(out)]) == 0
    got = json.loads(out.read_text())["settings"]["boundary_params"]
    assert got == boundaries.to_python(boundaries.noisy_camera_params())


def test_video_input_is_converted_like_npz(tmp_path, write_video):
    frames = _frames()[:90]
    video = tmp_path / "clip.avi"
    write_video(video, frames)
    back = fr.read_video(video)
    assert back.shape == (90, 60, 80) and back.dtype == np.uint8
    assert fr.preprocess(back).shape == (90, 1200)
    out = tmp_path / "seg.json"
    assert main(["segment", str(video), "--tau", "0.3", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["settings"]["boundary_params"]["tau"] == pytest.approx(0.3)
    assert "metrics" not in res
    # read and converted chunk by chunk (here 7 frames a chunk), the same features as a whole read
    whole = fr.preprocess(back)
    chunks = list(fr.iter_video(video, chunk_bytes=7 * 4 * 60 * 80))
    assert [len(c) for c in chunks] == [7] * 12 + [6]
    np.testing.assert_array_equal(np.concatenate([fr.preprocess(c) for c in chunks]), whole)
    np.testing.assert_array_equal(fr.preprocess_video(video), whole)
    np.testing.assert_array_equal(fr.preprocess_video(video, max_frames=10), whole[:10])


def test_video_whose_frames_change_size_is_refused(tmp_path, monkeypatch):
    cv2 = pytest.importorskip("cv2")

    class Capture:  # a decoder that returns a larger third frame
        def __init__(self, _path):
            self.frames = [np.full(s, 100, np.uint8) for s in [(60, 80), (60, 80), (70, 90)]]

        def isOpened(self):  # noqa: N802 - OpenCV's name
            return True

        def read(self):
            return (True, self.frames.pop(0)) if self.frames else (False, None)

        def get(self, _prop):
            return 3.0

        def release(self):
            pass

    monkeypatch.setattr(cv2, "VideoCapture", Capture)
    video = tmp_path / "changing.avi"
    video.write_bytes(b"")
    with pytest.raises(InputError, match=r"different sizes: frame 2 is \(70, 90\), the first \(60, 80\)"):
        fr.preprocess_video(video)


def test_truncated_video_is_segmented_and_reported(tmp_path, capsys, write_video):
    video = tmp_path / "clip.avi"
    write_video(video, _frames()[:90])
    data = video.read_bytes()
    video.write_bytes(data[:len(data) // 2])  # the container still says 90 frames
    out = tmp_path / "seg.json"
    assert main(["segment", str(video), "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    read, reported = res["video"]["frames_read"], res["video"]["frames_reported"]
    assert reported == 90 and 0 < read < 90 and res["num_frames"] == read
    err = capsys.readouterr().err
    assert f"read {read} of the 90 frames" in err and "decoding stopped early" in err


def test_unreadable_video_is_one_line_on_the_real_stderr(tmp_path):
    """In a process of its own (OpenCV reads FFmpeg's log level once, when its FFmpeg backend first opens
    a file), a file that is no video gives exit 2 and one line on file descriptor 2: FFmpeg's own
    messages ("moov atom not found") are off unless the environment sets ``OPENCV_FFMPEG_LOGLEVEL``."""
    import os
    import subprocess
    import sys

    bad_video = tmp_path / "bad.mp4"
    bad_video.write_text("not a video")
    env = {k: v for k, v in os.environ.items() if k != "OPENCV_FFMPEG_LOGLEVEL"}
    code = "import sys; from selfimitate_jax.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.run([sys.executable, "-c", code, "segment", str(bad_video), "--out", str(tmp_path / "s.json")],
                          env=env, capture_output=True, text=True, timeout=300)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "cannot read" in lines[0], proc.stderr


def test_bad_inputs_exit_2(tmp_path, capsys):
    bad_video = tmp_path / "bad.mp4"
    bad_video.write_text("not a video")
    out = tmp_path / "seg.json"
    assert main(["segment", str(bad_video), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot read" in err[0]
    nan = tmp_path / "nan.npz"
    f = np.full((10, 30, 40), 0.5, np.float32)
    f[3, 2, 2] = np.nan
    np.savez(nan, frames=f)
    assert main(["segment", str(nan), "--out", str(out)]) == 2
    assert "NaN" in capsys.readouterr().err
    good = tmp_path / "ok.npz"
    np.savez(good, frames=np.zeros((10, 30, 40), np.uint8))
    assert main(["segment", str(good), "--tau", "-1", "--out", str(out)]) == 2
    assert "--tau" in capsys.readouterr().err
    assert main(["segment", str(good), "--noise-gate", "nan", "--out", str(out)]) == 2
    assert "--noise-gate must be a finite number ≥ 0, got nan" in capsys.readouterr().err
    for flag, value, says in (("--hysteresis", "0", "--hysteresis must be a number in (0, 1], got 0.0"),
                              ("--hysteresis", "1.5", "--hysteresis must be a number in (0, 1], got 1.5"),
                              ("--min-duration", "0", "--min-duration must be at least 1 frame, got 0"),
                              ("--smooth", "31", "--smooth must be 1 to 30 frames, got 31"),
                              ("--join-gap", "-1", "--join-gap must be at least 0 frames, got -1"),
                              ("--onset-gate", "-0.5", "--onset-gate must be a finite number ≥ 0, got -0.5"),
                              ("--start-lead", "31", "--start-lead must be 0 to 30 frames, got 31"),
                              ("--reversal", "-1.5", "--reversal must be a cosine in [-1, 1], got -1.5")):
        assert main(["segment", str(good), flag, value, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], err
    # Ground truth that cannot be right is refused, not scored (an end past the last frame; strings).
    for extra, says in (({"starts": [2], "ends": [12]}, "not within frames 0..9"),
                        ({"starts": ["2"], "ends": [5]}, "'starts' must be a 1-D array"),
                        ({"fps": [0.0]}, "'fps' must be one positive number")):
        bad = tmp_path / "bad_truth.npz"
        np.savez(bad, frames=np.zeros((10, 30, 40), np.uint8), **{k: np.array(v) for k, v in extra.items()})
        assert main(["segment", str(bad), "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], err
    assert not out.exists()


def test_rule_flags_match_the_rule_and_streams():
    from selfimitate_jax import boundaries
    from selfimitate_jax.commands import segment

    from selfimitate_jax import streams

    # a stream takes every one of them but the picture's own (refused for a stream: test_streams)
    assert tuple(k for k in segment.FLAG_RULES if k not in segment.FRAME_RULE_FLAGS) == streams.STREAM_RULE_FLAGS
    rule, ok = segment.FLAG_RULES["smooth"]
    top = boundaries.HISTORY - 2
    assert ok(top) and not ok(top + 1) and f"1 to {top} frames" == rule
    boundaries.make_params(smooth=top)
    with pytest.raises(InputError):
        boundaries.make_params(smooth=top + 1)


def test_preprocess_checks():
    with pytest.raises(InputError, match="shape"):
        fr.preprocess(np.zeros((4, 5), np.uint8))
    with pytest.raises(InputError, match=r"\[0, 1\]"):
        fr.preprocess(np.full((2, 8, 8), 3.0, np.float32))
    rgb = np.zeros((2, 60, 80, 3), np.uint8)
    rgb[..., 1] = 255
    g = fr.preprocess(rgb, (40, 30))
    np.testing.assert_allclose(g, 0.587, atol=1e-3)


def test_preprocess_converts_a_uint8_stack_in_chunks_with_the_values_of_one(monkeypatch):
    """With CHUNK_BYTES set to 7 frames of 60×80, preprocess goes through the stack 7 frames at a time
    (steadied, cropped and deflickered as asked) and gives the values and the reports of one chunk; a float
    stack stays one chunk."""
    frames = _frames()
    kinds = ({}, {"deflicker": True}, {"stabilize": True, "crop": (4, 12, 64, 36)})
    whole = []
    for kw in kinds:
        stats = {}
        whole.append((fr.preprocess(frames, stats=stats, **kw), stats))
    monkeypatch.setattr(fr, "CHUNK_BYTES", 7 * 4 * 60 * 80)
    assert [len(c) for c in fr._frame_chunks(frames)] == [7] * 25 + [5]
    assert len(list(fr._frame_chunks(frames.astype(np.float32) / 255))) == 1
    for kw, (xs, stats) in zip(kinds, whole):
        got = {}
        np.testing.assert_array_equal(fr.preprocess(frames, stats=got, **kw), xs)
        assert repr(got) == repr(stats)


def test_crop_takes_the_region_before_the_resize(tmp_path, capsys, write_video):
    """--crop X,Y,W,H: the frames' region (x, y, width, height) resized to the Inc-KSFA size, the same for
    an .npz, a video and the library; the JSON records it; a bad box is one line and exit 2."""
    frames = _frames()
    box = (4, 12, 64, 36)
    want = fr.preprocess(frames[:, 12:48, 4:68])
    np.testing.assert_array_equal(fr.preprocess(frames, crop=box), want)
    rgb = np.repeat(frames[..., None], 3, axis=-1)
    np.testing.assert_allclose(fr.preprocess(rgb, crop=box), want, atol=1e-6)
    video = tmp_path / "clip.avi"
    write_video(video, frames[:40])
    chunks = list(fr.iter_video(video, chunk_bytes=7 * 4 * 60 * 80))
    np.testing.assert_array_equal(fr.preprocess_video(video, crop=box),
                                  np.concatenate([fr.preprocess(c[:, 12:48, 4:68]) for c in chunks]))

    path = tmp_path / "ep.npz"
    np.savez(path, frames=frames, starts=np.array([40, 110]), ends=np.array([69, 139]))
    out = tmp_path / "seg.json"
    assert main(["segment", str(path), "--crop", "4,12,64,36", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["settings"]["crop"] == list(box) and "--crop" in res["settings"]["given"]
    from selfimitate_jax.commands.segment import segment_frames

    lib = segment_frames(frames, crop=box, progress=False)
    assert res["segments"] == lib["segments"]
    np.testing.assert_allclose(res["zeta"], lib["zeta"], rtol=1e-6)
    assert main(["segment", str(path), "--out", str(out)]) == 0
    assert json.loads(out.read_text())["settings"]["crop"] is None

    capsys.readouterr()
    for value, says in (("4,12,64", "crop must be X,Y,WIDTH,HEIGHT in pixels (four integers), got '4,12,64'"),
                        ("a,b,c,d", "got 'a,b,c,d'"),
                        ("-1,0,10,10", "crop -1,0,10,10 must have x, y ≥ 0"),
                        ("0,0,0,10", "crop 0,0,0,10 must have x, y ≥ 0 and a width and height of at least 1"),
                        ("30,0,60,10", "crop 30,0,60,10 does not fit frames of 80×60 pixels (needs x + width ≤ 80")):
        for target in (path, video):
            assert main(["segment", str(target), f"--crop={value}", "--out", str(out)]) == 2
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and says in err[0], err
    stream = tmp_path / "s.csv"
    np.savetxt(stream, np.random.default_rng(0).normal(size=(50, 3)), delimiter=",")
    out.unlink()
    assert main(["segment", str(stream), "--crop", "0,0,2,2", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--crop applies to frame inputs" in err and "\n" not in err and not out.exists()


def test_too_short_and_too_small_inputs_are_said(tmp_path, capsys, write_video):
    """Nothing silent: an input shorter than an action can be (lag + minimum duration frames) and a
    picture or crop smaller than Inc-KSFA's 40×30 frame each get one stderr warning; the run goes on.
    A video's JSON records its frame size."""
    frames = _frames()
    short = tmp_path / "short.npz"
    np.savez(short, frames=frames[:5])
    out = tmp_path / "seg.json"
    capsys.readouterr()
    assert main(["segment", str(short), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "gives 5 frames at 30 fps, fewer than the 8 an action needs to be found (Inc-KSFA's lag 2 + " \
           "the rule's minimum duration 6)" in err
    assert json.loads(out.read_text())["segments"] == []
    tiny = tmp_path / "tiny.npz"
    np.savez(tiny, frames=frames[:, ::3, ::3])  # 27×20
    assert main(["segment", str(tiny), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "the picture of" in err and "is 27×20 pixels, smaller than the 40×30 frames" in err
    assert "fewer than" not in err
    video = tmp_path / "clip.avi"
    write_video(video, frames[:60])
    assert main(["segment", str(video), "--out", str(out)]) == 0
    assert "warning" not in capsys.readouterr().err  # 80×60, 60 frames: nothing to say
    assert json.loads(out.read_text())["video"]["width"] == 80
    assert main(["segment", str(video), "--crop", "0,0,30,30", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "the crop of" in err and "is 30×30 pixels, smaller than the 40×30 frames" in err


def test_a_bridge_with_a_short_join_gap_is_warned_of(tmp_path, capsys):
    """--bridge with a join gap shorter than the motion energy's lag + the rest: the gaps in between are
    bridged whatever the picture does, and one stderr line says so; with the default join gap (12 ≥ 8 + 3
    − 1) or without the bridge, nothing is said."""
    path = tmp_path / "ep.npz"
    np.savez(path, frames=_frames())
    out = tmp_path / "seg.json"
    assert main(["segment", str(path), "--bridge", "1.25", "--join-gap", "4", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "with the bridge and join gap 4, a gap of 5–10 frames is bridged unless" in err
    assert "a join gap of at least 10 avoids it" in err
    for flags in (["--bridge", "1.25"], ["--join-gap", "4"]):
        assert main(["segment", str(path), *flags, "--out", str(out)]) == 0
        assert "bridged unless" not in capsys.readouterr().err
