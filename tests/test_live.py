"""`selfimitate segment --live` (selfimitate_jax.live): a video's frames segmented as they come give the
segments, decision frames and ζ of the whole-file path, each decision said when it is made."""

from __future__ import annotations

import json

import numpy as np
import pytest

from selfimitate_jax.cli import main
from selfimitate_jax.errors import InputError



def _move(a: float, b: float, n: int) -> list[int]:
    """``n`` positions from ``a`` to ``b``, eased in and out (cosine)."""
    return [round(a + (b - a) * (0.5 - 0.5 * np.cos(np.pi * k / n))) for k in range(1, n + 1)]


# A bar at rest, then moving: two moves that meet without a pause (a join), a pause, a third move.
SCHEDULE = [20] * 30 + _move(20, 100, 60) + _move(100, 30, 60) + [30] * 40 + _move(30, 120, 25) + [120] * 30


def _write_video(path, schedule, fps, seed=0, flicker=0.0):
    """An MJPG video of a bar at the ``schedule``'s positions on a noisy grey wall, its brightness
    beating by ±``flicker`` at 10 Hz (mains lighting seen by a camera)."""
    import cv2

    rng = np.random.default_rng(seed)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (160, 120))
    for k, x in enumerate(schedule):
        im = np.full((120, 160), 90.0) + rng.normal(0, 3, (120, 160))
        im[30:90, x:x + 20] = 200
        im *= 1.0 + flicker * np.sin(2 * np.pi * 10.0 * k / fps)
        w.write(cv2.cvtColor(np.clip(im, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR))
    w.release()
    return path


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    d = tmp_path_factory.mktemp("live")
    slow = np.repeat(SCHEDULE, 2)  # the same motion filmed at 60 fps
    return {30: _write_video(d / "clip30.avi", SCHEDULE, 30), 60: _write_video(d / "clip60.avi", slow, 60, 1),
            "flicker": _write_video(d / "flicker.avi", SCHEDULE, 30, 2, flicker=0.03)}


def _run(argv, capsys) -> tuple[dict, str, str]:
    out = argv[argv.index("--out") + 1]
    assert main(argv) == 0
    cap = capsys.readouterr()
    return json.loads(open(out).read()), cap.out, cap.err


@pytest.mark.parametrize("fps, batch_flags", [(30, ["--native-rate"]), (60, [])])
def test_live_is_the_whole_file_path(tmp_path, capsys, clips, fps, batch_flags):
    """At 30 fps live is ``segment --native-rate`` (every frame as it is); at 60 fps, frames averaged in
    pairs as they come, it is ``segment`` (no held copies, a constant rate). The events printed replay
    into the segments."""
    clip = str(clips[fps])
    live, printed, err = _run(["segment", clip, "--live", "--out", str(tmp_path / "l.json")], capsys)
    batch, _, _ = _run(["segment", clip, *batch_flags, "--out", str(tmp_path / "b.json")], capsys)
    assert f"live from {clip} at {fps:g} fps" in err
    assert live["live"] is True and live["num_frames"] == batch["num_frames"] == len(SCHEDULE) * fps // 30
    assert len(live["segments"]) >= 3
    assert live["segments"] == batch["segments"] and live["decided"] == batch["decided"]
    np.testing.assert_array_equal(live["zeta"], batch["zeta"])
    assert live["brightness"] == batch["brightness"]
    assert live["rate"]["group"] == fps // 30 and live["settings"]["boundary_params"] == \
        batch["settings"]["boundary_params"]
    assert all(live["rate"][k] == batch["rate"][k] for k in ("group", "num_seen", "counts", "counts_stated"))
    assert live["settings"]["ksfa_config"] == batch["settings"]["ksfa_config"]
    events = [json.loads(line) for line in printed.splitlines() if line.startswith("{")]
    assert events == live["events"] and all(e["at"] >= e["frame"] for e in events)
    starts, ends = [], []
    for e in events:
        if e["event"] == "start":
            starts.append(e["frame"])
        elif e["event"] == "end":
            ends.append(e["frame"])
        elif e["event"] == "end_moved":
            assert ends[-1] == e["moved_from"]
            ends[-1] = e["frame"]
    assert [list(s) for s in zip(starts, ends)] == live["segments"]
    if fps == 30:
        assert any(e["event"] == "end_moved" for e in events)  # the two moves that meet


def test_live_divides_out_a_flicker_as_segment_does(tmp_path, capsys, clips):
    """``--deflicker`` live, frame by frame with the gain's state carried, is ``segment --deflicker``; without
    it the flicker is measured and said, as ``segment`` says it."""
    clip = str(clips["flicker"])
    live, _, _ = _run(["segment", clip, "--live", "--deflicker", "--out", str(tmp_path / "l.json")], capsys)
    batch, _, _ = _run(["segment", clip, "--native-rate", "--deflicker", "--out", str(tmp_path / "b.json")],
                       capsys)
    assert live["segments"] == batch["segments"] and live["decided"] == batch["decided"]
    np.testing.assert_array_equal(live["zeta"], batch["zeta"])
    assert live["brightness"] == batch["brightness"] and live["brightness"]["normalised"]
    assert live["settings"]["deflicker"] and "--deflicker" in live["settings"]["given"]
    plain, _, err = _run(["segment", clip, "--live", "--out", str(tmp_path / "p.json")], capsys)
    assert "the picture's brightness changes by a median" in err and not plain["brightness"]["normalised"]


def test_live_stops_at_ctrl_c_and_keeps_what_it_saw(clips):
    """An interrupt ends the reading; the frames seen so far are segmented, the open action closed."""
    from selfimitate_jax import frames as fr
    from selfimitate_jax import live
    from selfimitate_jax.commands.segment import segment_at_rate

    images = fr.read_video(clips[30])
    stop = 100  # in the second move

    def camera():
        yield from images[:stop]
        raise KeyboardInterrupt

    got = live.segment_live(camera(), 30.0)
    whole = segment_at_rate(fr.preprocess_video(clips[30], max_frames=stop), 30.0, native=True, progress=False)
    assert got["interrupted"] and got["num_frames"] == stop
    assert got["segments"] == whole["segments"] and got["segments"][-1][1] == stop - 1
    assert got["events"][-1] == {"event": "end", "frame": stop - 1, "at": stop - 1}


def test_live_events_go_to_stderr_with_the_json_on_stdout(tmp_path, capsys, clips):
    assert main(["segment", str(clips[30]), "--live", "--out", "-"]) == 0
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert out["live"] and '{"event": "start"' in cap.err and "-> standard output" in cap.err


@pytest.mark.parametrize("argv, match", [
    (["{t}/nothere.avi", "--live"], "live source {t}/nothere.avi does not exist"),
    (["{t}/text.avi", "--live"], "cannot open {t}/text.avi as a camera or a video"),
    (["{t}/log.csv", "--live"], "--live reads a camera, a URL or a video file as its frames come, and "
                                "{t}/log.csv is a feature stream"),
    (["{clip}", "--live", "--stabilize", "--margin", "4"], "--stabilize, --margin are not taken with --live"),
    (["{clip}", "--live", "--native-rate"], "--native-rate is not taken with --live"),
    (["{clip}", "--live", "--units", "deg"], "--units is not taken with --live"),
    (["{clip}", "--live", "--tau", "-1"], "--tau must be a finite number ≥ 0, got -1.0"),
])
def test_live_bad_input_is_one_line(tmp_path, capsys, clips, argv, match):
    (tmp_path / "text.avi").write_text("not a video")
    (tmp_path / "log.csv").write_text("# fps: 10\na,b\n1,2\n3,4\n")
    fill = {"t": tmp_path, "clip": clips[30]}
    assert main(["segment", *[a.format(**fill) for a in argv], "--out", str(tmp_path / "o.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match.format(**fill) in err[0], err
    assert not (tmp_path / "o.json").exists()


def test_live_with_no_frame_is_an_error():
    from selfimitate_jax import live

    with pytest.raises(InputError, match="the live source gave no frame"):
        live.segment_live(iter(()), 30.0)


def test_a_ctrl_c_while_a_frame_is_segmented_stops_after_it(clips):
    """SIGINT in the middle of the loop asks it to stop after that frame, none cut in half; the handler
    the caller had is put back."""
    import os
    import signal

    from selfimitate_jax import frames as fr
    from selfimitate_jax import live

    images = fr.read_video(clips[30])
    before = signal.getsignal(signal.SIGINT)

    def camera():
        for k, image in enumerate(images):
            if k == 120:
                os.kill(os.getpid(), signal.SIGINT)
            yield image

    got = live.segment_live(camera(), 30.0)
    assert got["interrupted"] and got["num_frames"] == 121 and len(got["zeta"]) == 121
    assert signal.getsignal(signal.SIGINT) is before
