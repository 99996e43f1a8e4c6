"""Feature streams: loading .dat/.csv/.npy with rate, channel names and units; preprocessing."""

from __future__ import annotations

import json

import jax.numpy as jnp
import numpy as np
import pytest

from selfimitate_jax import boundaries, mocap, stream_units, streams
from selfimitate_jax.errors import InputError

DATA = mocap.data_dir(must_exist=False)
needs_data = pytest.mark.skipif(not (DATA / "BehaviorNames.txt").is_file(),
                                reason=f"mocap6 data not found at {DATA} (set ${mocap.ENV_VAR})")


def _arr(t=7, c=3):
    return (np.arange(t * c, dtype=np.float64).reshape(t, c) * 0.5 - 3.0)


def test_dat_with_sidecar(tmp_path):
    x = _arr()
    p = tmp_path / "walk.dat"
    np.savetxt(p, x)
    (tmp_path / "walk.dat.json").write_text(json.dumps(
        {"fps": 30, "channel_names": ["a", "b", "c"], "units": ["deg", "deg", "m"]}))
    s = streams.load_stream(p)
    np.testing.assert_allclose(s.data, x.astype(np.float32))
    assert s.data.dtype == np.float32 and s.fps == 30.0
    assert s.channel_names == ("a", "b", "c") and s.units == ("deg", "deg", "m")
    assert s.duration_s == pytest.approx(7 / 30)
    assert s.frames(0.1) == 3


def test_csv_header_units_and_comment_fps(tmp_path):
    p = tmp_path / "arm.csv"
    rows = "\n".join(",".join(f"{v:g}" for v in r) for r in _arr())
    p.write_text(f"# fps: 12.5\nshoulder [deg],elbow (rad),grip\n{rows}\n")
    s = streams.load_stream(p)
    assert s.fps == 12.5
    assert s.channel_names == ("shoulder", "elbow", "grip")
    assert s.units == ("deg", "rad", "?")
    np.testing.assert_allclose(s.data, _arr())


def test_npy_overrides_and_one_unit_for_all(tmp_path):
    p = tmp_path / "x.npy"
    np.save(p, _arr())
    s = streams.load_stream(p, fps=10, units="rad")
    assert s.units == ("rad",) * 3 and s.channel_names == ("ch0", "ch1", "ch2")
    s1 = streams.load_stream(tmp_path / "x.npy", fps=10, channel_names=["p", "q", "r"], units=["deg", "deg", "rad"])
    assert s1.channel_names == ("p", "q", "r")
    np.save(tmp_path / "v.npy", np.arange(5.0))
    assert streams.load_stream(tmp_path / "v.npy", fps=5).data.shape == (5, 1)


def test_degrees_to_radians_only_where_degrees(tmp_path):
    s = streams.Stream(data=np.asarray([[180.0, 2.0, 90.0]]), fps=10, channel_names=("a", "b", "c"),
                       units=("deg", "m", "degrees"))
    r = s.to_radians()
    np.testing.assert_allclose(r.data, [[np.pi, 2.0, np.pi / 2]], rtol=1e-6)
    assert r.units == ("rad", "m", "rad")


def test_servo_steps_to_radians_and_back():
    """A Dynamixel position register (MX-28: 4096 steps a turn, 2048 at zero; RX-28 / AX-12: 1024 over 300°,
    512 at zero) is read as radians, and written back in its steps."""
    from selfimitate_jax import mocap

    s = streams.Stream(data=np.asarray([[2048.0, 3072.0, 0.0, 512.0, 1023.0, 90.0],
                                        [1024.0, 2048.0, 4095.0, 0.0, 512.0, 0.0]]), fps=10,
                       channel_names=tuple("abcdef"), units=("mx28", "MX-28", "Mx28", "rx28", "AX-12", "deg"))
    r = s.to_radians()
    step = np.radians(300.0) / 1024
    np.testing.assert_allclose(r.data, [[0.0, np.pi / 2, -np.pi, 0.0, 511 * step, np.pi / 2],
                                        [-np.pi / 2, 0.0, 2047 * np.pi / 2048, -512 * step, 0.0, 0.0]],
                               rtol=1e-6, atol=1e-7)
    assert r.units == ("rad",) * 6
    np.testing.assert_allclose(mocap.from_si(r.data, s.units), s.data, atol=2e-3)  # float32 radians


@pytest.mark.parametrize("value, unit, top", [(4096.0, "mx28", 4096), (-1.0, "mx28", 4096), (1024.0, "rx28", 1024)])
def test_a_servo_value_outside_its_register_is_an_error(tmp_path, value, unit, top):
    p = tmp_path / "log.csv"
    p.write_text(f"# fps: 10\na [deg],b [{unit}]\n100,1000\n101,{value:g}\n")
    with pytest.raises(InputError, match=f"log.csv: channel b in {unit} has {value:g} at frame 1, outside the "
                                         f"servo's register \\(0 ≤ value < {top};"):
        streams.load_stream(p)
    p.write_text(f"# fps: 10\na [deg],b [{unit}]\n100,{top - 9}\n101,{top - 0.5:g}\n")  # between steps: a reading
    assert streams.load_stream(p).data[1, 1] == top - 0.5


def test_an_angle_is_unwrapped_where_it_wraps_around(tmp_path, capsys):
    """An MX-28 turning past ±180° reads 4095 → 0 (or 0 → 4095), a logger's degrees 179 → −180 and its
    radians π → −π: each is read on as one angle, each wrap counted; an RX-28 (300°, no full turn) and a
    channel of no angle unit are kept as they are, and so is an angle that moves less than half a turn."""
    up = [4000, 4090, 10, 100, 4080, 4000]  # on past +180°, then back
    down = [100, 5, 4090, 4000, 4000, 4000]  # on past −180°
    deg = [170, 179, -179, -170, -170, 10]  # on past +180°; then 180° in one step: not a wrap
    rad = [3.0, 3.1, -3.1, -3.0, -3.0, -3.0]
    still = [0, 1023, 0, 1023, 0, 1023]
    p = tmp_path / "log.csv"
    p.write_text("# fps: 10\nup [mx28],down [MX-28],d [deg],r [rad],rx [rx28],m [m]\n"
                 + "".join(f"{a},{b},{c},{d},{e},{e}\n" for a, b, c, d, e in zip(up, down, deg, rad, still)))
    s = streams.load_stream(p)
    np.testing.assert_array_equal(s.data[:, 0], [4000, 4090, 4106, 4196, 4080, 4000])
    np.testing.assert_array_equal(s.data[:, 1], [100, 5, -6, -96, -96, -96])
    np.testing.assert_array_equal(s.data[:, 2], [170, 179, 181, 190, 190, 370])
    np.testing.assert_allclose(s.data[:, 3], [3.0, 3.1, 2 * np.pi - 3.1, 2 * np.pi - 3.0, 2 * np.pi - 3.0,
                                              2 * np.pi - 3.0], rtol=1e-6)
    np.testing.assert_array_equal(s.data[:, 4:], np.asarray([still] * 2, np.float32).T)
    assert s.num_wraps == 5 and s.wrapped == ("up", "down", "d", "r")
    assert s.describe()["num_wraps"] == 5 and s.describe()["wrapped"] == ["up", "down", "d", "r"]
    r = s.to_radians()
    assert r.data[3, 0] == pytest.approx((4196 - 2048) * 2 * np.pi / 4096, rel=1e-6) and r.data[3, 0] > np.pi
    from selfimitate_jax import mocap

    np.testing.assert_allclose(mocap.from_si(r.data, s.units)[:, :2], np.stack([up, down], 1))  # as the register
    assert stream_units.wraps_note(s.describe(), "log.csv").startswith("log.csv: up, down, d, r wrapped around at "
                                                                   "±180° 5 times")
    assert stream_units.wraps_note(streams.Stream(np.zeros((2, 1)), 10, ("a",), ("mx28",)).describe(), "x") is None
    from selfimitate_jax.cli import main

    (tmp_path / "seg.json").write_text('{"segments": [[0, 5]]}')
    for argv in (["segment", str(p), "--out", str(tmp_path / "o.json")],
                 ["learn", str(p), "--segments", str(tmp_path / "seg.json"), "--num-models", "2", "--capacity", "8",
                  "--out", str(tmp_path / "lib.npz")]):
        assert main(argv) == 0
        err = capsys.readouterr().err
        assert f"selfimitate {argv[0]}: {p}: up, down, d, r wrapped around at ±180° 5 times" in err


def test_learn_cli_reads_servo_steps_as_the_angles_they_are(tmp_path, capsys):
    """The same motion logged in MX-28 steps and in degrees (each step 360/4096°, exact) learns the same
    library; its record keeps the unit it was logged in, and its models play back in it."""
    import json as _json

    from selfimitate_jax import library
    from selfimitate_jax.cli import main

    t = np.arange(60) / 10.0
    steps = np.round(2048 + np.stack([30.0 * np.sin(t), 10.0 * np.cos(t)], axis=1) * 4096 / 360)
    seg = tmp_path / "seg.json"
    seg.write_text(_json.dumps({"segments": [[0, 19], [20, 39], [40, 59]]}))
    libs = {}
    for unit, values in (("mx28", steps), ("deg", (steps - 2048) * 360 / 4096)):
        p = tmp_path / f"arm_{unit}.csv"
        p.write_text("# fps: 10\n" + f"sh [{unit}],el [{unit}]\n" + "".join(f"{a:.9g},{b:.9g}\n" for a, b in values))
        out = tmp_path / f"lib_{unit}.npz"
        assert main(["learn", str(p), "--segments", str(seg), "--gamma", "0.05", "--num-models", "4",
                     "--capacity", "8", "--out", str(out)]) == 0
        rec = _json.loads((tmp_path / f"lib_{unit}.npz.streams.json").read_text())["streams"][0]
        assert rec["units"] == [unit, unit] and rec["learned_units"] == ["rad", "rad"]
        libs[unit] = library.load_library(out)[0]
    assert "channels sh [rad], el [rad]" in capsys.readouterr().out
    assert int(libs["mx28"].num_models) == int(libs["deg"].num_models) >= 1
    np.testing.assert_allclose(np.asarray(libs["mx28"].tgarm.means), np.asarray(libs["deg"].tgarm.means),
                               rtol=1e-5, atol=1e-6)
    # Played back, a model is written in the steps it was logged in (a controller's register values).
    assert main(["imitate", str(tmp_path / "lib_mx28.npz"), "--play", "0", "--out", str(tmp_path / "o")]) == 0
    back = streams.load_stream(tmp_path / "o" / "model_0.csv")
    assert back.units == ("mx28", "mx28") and back.channel_names == ("sh", "el")
    assert 2048 - 30 * 4096 / 360 - 1 < back.data.min() and back.data.max() < 2048 + 30 * 4096 / 360 + 1


@pytest.mark.parametrize("content, match", [
    ("1 2 3\n4 5\n", "expected 3"),
    ("1 2 x\n", "'x' is not a number"),
    ("# nothing\n", "no frames"),
])
def test_bad_text_names_the_problem(tmp_path, content, match):
    p = tmp_path / "bad.dat"
    p.write_text(content)
    with pytest.raises(InputError, match=match):
        streams.load_stream(p, fps=10)


def test_unknown_rate_suffix_and_counts_are_errors(tmp_path):
    p = tmp_path / "a.dat"
    np.savetxt(p, _arr())
    with pytest.raises(InputError, match="frame rate .* unknown"):
        streams.load_stream(p)
    with pytest.raises(InputError, match="2 channel names"):
        streams.load_stream(p, fps=10, channel_names=["a", "b"])
    with pytest.raises(InputError, match="unknown stream format"):
        streams.load_stream(tmp_path / "a.mp4", fps=10)
    with pytest.raises(InputError, match="does not exist"):
        streams.load_stream(tmp_path / "missing.csv", fps=10)
    with pytest.raises(InputError, match="fps must be a positive"):
        streams.load_stream(p, fps=0)


def test_nonfinite_raise_or_hold_counted(tmp_path):
    x = _arr()
    x[0, 1] = np.nan
    x[3, 2] = np.inf
    p = tmp_path / "n.npy"
    np.save(p, x)
    with pytest.raises(InputError, match=r"2 non-finite values \(first at frame 0, channel 1\)"):
        streams.load_stream(p, fps=10)
    s = streams.load_stream(p, fps=10, nonfinite="hold")
    assert s.num_filled == 2
    assert s.data[0, 1] == np.float32(x[1, 1])  # a leading gap takes the first finite value
    assert s.data[3, 2] == np.float32(x[2, 2])  # others the previous one


def test_delay_embed_is_causal():
    x = np.arange(10, dtype=np.float32).reshape(5, 2)
    e = streams.delay_embed(x, lags=3, step=2)
    assert e.shape == (5, 6)
    np.testing.assert_array_equal(e[4], [8, 9, 4, 5, 0, 1])
    np.testing.assert_array_equal(e[1], [2, 3, 0, 1, 0, 1])  # before the start: the first frame
    np.testing.assert_array_equal(streams.delay_embed(x, 1), x)
    with pytest.raises(InputError):
        streams.delay_embed(x, 0)


def test_rms_scale():
    x = np.stack([np.asarray([1.0, -1.0] * 5), np.asarray([3.0, -3.0] * 5)], axis=1)
    assert streams.rms_scale(x) == pytest.approx(np.sqrt((1 + 9) / 2))
    assert streams.rms_scale(np.ones((4, 2))) == 0.0  # a still stream: segmented as it is
    with pytest.raises(InputError, match="RMS amplitude is inf"):
        streams.rms_scale(np.array([[1e300], [-1e300]]))


def test_text_streams_as_spreadsheets_and_loggers_write_them(tmp_path):
    """A byte-order mark (Excel's CSV UTF-8), quoted fields, a comma ending every line, CRLF, ';' with
    decimal commas, a header in a whitespace file: the same stream as the plain CSV (each was an error, or
    lost its time column to a BOM or quotes)."""
    t = np.round(np.arange(90) / 30.0, 4)
    y = np.round(np.stack([np.sin(t), 30 * np.cos(t)], axis=1), 4)
    rows = [[f"{v:.4f}" for v in (a, b, c)] for a, b, c in zip(t, *y.T)]
    plain = tmp_path / "plain.csv"
    plain.write_text("time,a [deg],b [deg]\n" + "\n".join(",".join(r) for r in rows) + "\n")
    variants = {
        "bom.csv": ("\ufefftime,a [deg],b [deg]\n" + "\n".join(",".join(r) for r in rows) + "\n"),
        "quoted.csv": ('"time","a [deg]","b [deg]"\n' + "\n".join(",".join(f'"{v}"' for v in r) for r in rows)),
        "trailing.csv": ("time,a [deg],b [deg],\n" + "\n".join(",".join(r) + "," for r in rows) + "\n"),
        "crlf.csv": ("time,a [deg],b [deg]\r\n" + "\r\n".join(",".join(r) for r in rows) + "\r\n"),
        "semicolon.csv": ("time;a [deg];b [deg]\n" + "\n".join(";".join(v.replace(".", ",") for v in r)
                                                               for r in rows) + "\n"),
        "header.txt": ("time a b\n# units: s, deg, deg\n" + "\n".join(" ".join(r) for r in rows) + "\n"),
    }
    want = streams.load_stream(plain)
    assert want.times_s is not None and want.channel_names == ("a", "b") and want.units == ("deg", "deg")
    for name, text in variants.items():
        p = tmp_path / name
        p.write_bytes(text.encode("utf-8"))
        got = streams.load_stream(p)
        np.testing.assert_array_equal(got.data, want.data, err_msg=name)
        np.testing.assert_array_equal(got.times_s, want.times_s, err_msg=name)
        assert got.channel_names == ("a", "b") and got.units == ("deg", "deg"), (name, got.units)
    # A row of a number and names in a whitespace file is no header: its bad value is named.
    (tmp_path / "bad.txt").write_text("1 2 x\n")
    with pytest.raises(InputError, match="'x' is not a number"):
        streams.load_stream(tmp_path / "bad.txt", fps=30)


def test_segments_named_after_the_stream_are_not_its_metadata(tmp_path, capsys):
    """`segment walk.csv --out walk.json`, run again, and `learn walk.csv --segments walk.json`: the output
    sits where a sidecar STEM.json would, and is passed over (it was read as metadata with unknown keys)."""
    import json as _json

    from selfimitate_jax.cli import main

    t = np.arange(300) / 30.0
    walk = tmp_path / "walk.csv"
    y = np.stack([np.sin(t) * (t > 3) * (t < 6), np.cos(2 * t) * (t > 3) * (t < 6)], axis=1)
    np.savetxt(walk, np.column_stack([t, y]), delimiter=",", header="time [s],a [deg],b [deg]", comments="")
    out = tmp_path / "walk.json"
    for _ in range(2):
        assert main(["segment", str(walk), "--tau", "0.002", "--min-gap", "1", "--lags", "1",
                     "--out", str(out)]) == 0, capsys.readouterr().err
    assert len(_json.loads(out.read_text())["segments"]) >= 1
    assert main(["learn", str(walk), "--segments", str(out), "--num-models", "4", "--capacity", "8",
                 "--out", str(tmp_path / "lib.npz")]) == 0, capsys.readouterr().err
    # A real sidecar of that name is still read, and a wrong one still an error.
    (tmp_path / "walk.json").write_text(_json.dumps({"fps": 15}))
    assert streams.load_stream(walk, time_column="none").fps == 15.0
    (tmp_path / "walk.json").write_text(_json.dumps({"fsp": 15}))
    with pytest.raises(InputError, match="unknown keys \\['fsp'\\]"):
        streams.load_stream(walk)


def test_a_still_stream_has_no_action_and_a_short_one_is_warned_of(tmp_path, capsys):
    """A robot that stood still is no bad input: 0 segments, ζ 0, one warning (not the joint-log hint its
    repeated values would give); a stream shorter than an action can be is segmented with a warning, as a
    short video is."""
    import json as _json

    from selfimitate_jax.cli import main

    still = tmp_path / "still.csv"
    np.savetxt(still, np.full((300, 3), 12.5), delimiter=",", header="a,b,c", comments="")
    out = tmp_path / "seg.json"
    assert main(["segment", str(still), "--fps", "30", "--out", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"selfimitate segment: warning: {still} never changes (every channel constant over its 300 "
                   "frames): no action in it"], err
    doc = _json.loads(out.read_text())
    assert doc["segments"] == [] and set(doc["zeta"]) == {0.0} and doc["settings"]["rms_scale"] == 0.0
    short = tmp_path / "short.csv"
    np.savetxt(short, np.random.default_rng(0).random((5, 3)), delimiter=",", header="a,b,c", comments="")
    assert main(["segment", str(short), "--fps", "30", "--out", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "gives 5 frames at 30 fps, fewer than the 10 an action needs" in err[0], err


@needs_data
def test_mocap6_dat_metadata_from_the_layout():
    s = streams.load_stream(DATA / "13_30.dat")
    assert s.data.shape == (206, 12) and s.fps == 10.0
    assert s.channel_names[0] == "root.ty" and s.channel_names[-1] == "lfoot.rx"
    assert s.units[0] == "cmu_length" and set(s.units[1:]) == {"deg"}
    # README: each channel zero-mean; joint angles of tens of degrees.
    np.testing.assert_allclose(s.data.mean(axis=0), 0.0, atol=0.2)
    assert 5.0 < float(np.abs(s.data[:, 4]).max()) < 180.0


def test_hold_partition_covers_every_frame():
    assert streams.hold_partition(10, [3, 7]) == [(0, 2), (3, 6), (7, 9)]
    assert streams.hold_partition(10, [0, 7]) == [(0, 6), (7, 9)]
    assert streams.hold_partition(5, []) == [(0, 4)]


def test_segment_options_check_values():
    with pytest.raises(InputError, match="lags"):
        streams.StreamSegmentOptions(lags=0)
    with pytest.raises(InputError, match="min_gap_s"):
        streams.StreamSegmentOptions(min_gap_s=0.0)


def test_prepare_scales_and_embeds():
    rng = np.random.default_rng(0)
    s = streams.Stream(data=rng.normal(scale=30.0, size=(50, 4)), fps=10, channel_names=tuple("abcd"),
                       units=("deg",) * 4)
    opts = streams.StreamSegmentOptions(lags=3, lag_step_s=0.2)
    x = streams.prepare(s, opts)
    assert x.shape == (50, 12)
    np.testing.assert_allclose(x[:, :4] * streams.rms_scale(s.data), s.data, rtol=1e-5)
    np.testing.assert_allclose(x[10, 4:8], x[8, :4])  # 0.2 s = 2 frames at 10 fps


def _bursts():
    fps = 10.0
    t = np.arange(200) / fps
    y = np.zeros((200, 2))
    for a, b in ((5.0, 8.0), (13.0, 16.0)):
        on = (t >= a) & (t < b)
        y[on, 0] = 20.0 * np.sin(2 * np.pi * 0.7 * (t[on] - a))
        y[on, 1] = 10.0 * (1 - np.cos(2 * np.pi * 0.7 * (t[on] - a)))
    y = y + np.random.default_rng(1).normal(scale=0.05, size=y.shape)
    s = streams.Stream(data=y, fps=fps, channel_names=("x", "y"), units=("deg", "deg"))
    return s, streams.segment_stream(s, streams.StreamSegmentOptions(capacity=32, rank=8, num_slow=2))


def test_segment_stream_finds_bursts_of_motion():
    """A still stream with two 3-s bursts of motion (frames 50-79, 130-159): both are found."""
    s, seg = _bursts()
    assert seg.zeta.shape == (200,) and seg.num_atoms > 1
    assert seg.in_action.shape == (200,)
    for a, b in ((50, 79), (130, 159)):
        assert seg.in_action[a:b + 1].mean() > 0.5, seg.segments
    assert not seg.in_action[:45].any() and not seg.in_action[100:125].any()
    assert np.min(np.abs(seg.starts - 50)) <= 3, seg.starts


def test_segment_cli_on_a_csv_stream(tmp_path, capsys):
    import json as _json

    from selfimitate_jax.cli import main

    s, _ = _bursts()
    p = tmp_path / "arm.csv"
    rows = "\n".join(",".join(f"{v:.5f}" for v in r) for r in s.data)
    p.write_text(f"x [deg],y [deg]\n{rows}\n")
    out = tmp_path / "seg.json"
    assert main(["segment", str(p), "--fps", "10", "--out", str(out)]) == 0
    d = _json.loads(out.read_text())
    assert d["stream"]["channel_names"] == ["x", "y"] and d["stream"]["units"] == ["deg", "deg"]
    assert d["fps"] == 10.0 and len(d["zeta"]) == 200
    assert d["settings"]["tau_source"] == "stream default" and d["settings"]["given"] == []
    assert any(a <= 55 and b >= 60 for a, b in d["segments"]), d["segments"]
    # A flag given is used even when its value is the video default (0.1, 1.5: not the stream's 2, 4),
    # and --sigma reaches a stream's kernel too.
    video = boundaries.default_params()
    assert main(["segment", str(p), "--fps", "10", "--tau", f"{float(video.tau):g}", "--noise-gate",
                 f"{float(video.noise_gate):g}", "--sigma", "0.7", "--out", str(out)]) == 0
    g = _json.loads(out.read_text())["settings"]
    assert g["given"] == ["--noise-gate", "--sigma", "--tau"] and g["tau_source"] == "--tau"
    assert g["boundary_params"]["tau"] == pytest.approx(float(video.tau))
    assert g["boundary_params"]["noise_gate"] == pytest.approx(float(video.noise_gate))
    assert g["stream_options"]["sigma"] == pytest.approx(0.7)
    assert g["stream_options"]["tau"] != streams.StreamSegmentOptions().tau
    # The rule's frame counts are frames of the stream (held as seconds at its rate), as for video.
    assert main(["segment", str(p), "--fps", "10", "--hysteresis", "0.4", "--min-duration", "5", "--smooth",
                 "3", "--join-gap", "7", "--out", str(out)]) == 0
    g = _json.loads(out.read_text())["settings"]
    assert g["given"] == ["--hysteresis", "--join-gap", "--min-duration", "--smooth"]
    assert {k: g["boundary_params"][k] for k in ("min_duration", "smooth", "join_gap")} == \
        {"min_duration": 5, "smooth": 3, "join_gap": 7}
    assert g["boundary_params"]["hysteresis"] == pytest.approx(0.4)
    assert g["stream_options"]["join_gap_s"] == pytest.approx(0.7)
    assert main(["segment", str(p), "--fps", "10", "--join-gap", "0", "--out", str(out)]) == 0
    g = _json.loads(out.read_text())["settings"]
    assert g["boundary_params"]["join_gap"] == 0
    assert g["boundary_params"]["start_lead"] == 0  # a stream's own: not the video default
    assert main(["segment", str(p), "--fps", "10", "--start-lead", "2", "--onset-gate", "3", "--out",
                 str(out)]) == 0
    g = _json.loads(out.read_text())["settings"]
    assert g["boundary_params"]["start_lead"] == 2 and g["stream_options"]["start_lead_s"] == pytest.approx(0.2)
    assert g["boundary_params"]["onset_gate"] == pytest.approx(3.0)
    # --lags sets the delay embedding (a count, not frames of the rule); 0 is refused in one line
    assert main(["segment", str(p), "--fps", "10", "--lags", "1", "--out", str(out)]) == 0
    g = _json.loads(out.read_text())["settings"]
    assert g["given"] == ["--lags"] and g["stream_options"]["lags"] == 1
    assert main(["segment", str(p), "--fps", "10", "--lags", "0", "--out", str(out)]) == 2
    assert "lags must be >= 1, got 0" in capsys.readouterr().err
    # No rate known: one line, exit status 2.
    assert main(["segment", str(p), "--out", str(out)]) == 2
    assert "frame rate" in capsys.readouterr().err
    # The reversal cue is a picture's: refused for a feature stream, one line.
    assert main(["segment", str(p), "--fps", "10", "--reversal", "-0.5", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--reversal applies to frame inputs" in err[0], err


def test_learn_cli_on_a_stream_records_units(tmp_path, capsys):
    import json as _json

    from selfimitate_jax.cli import main

    t = np.arange(60) / 10.0
    y = np.stack([30.0 * np.sin(t), 10.0 * np.cos(t)], axis=1)  # degrees
    p = tmp_path / "arm.npy"
    np.save(p, y)
    (tmp_path / "arm.npy.json").write_text(_json.dumps({"fps": 10, "channel_names": ["sh", "el"],
                                                         "units": ["deg", "deg"]}))
    seg = tmp_path / "seg.json"
    seg.write_text(_json.dumps({"segments": [[0, 19], [20, 39], [40, 59]]}))
    out = tmp_path / "lib.npz"
    code = main(["learn", str(p), "--segments", str(seg), "--gamma", "0.05", "--num-models", "4",
                 "--capacity", "8", "--out", str(out)])
    assert code == 0
    assert out.is_file()
    rec = _json.loads((tmp_path / "lib.npz.streams.json").read_text())["streams"][0]
    assert rec["channel_names"] == ["sh", "el"] and rec["units"] == ["deg", "deg"]
    assert rec["learned_units"] == ["rad", "rad"] and rec["fps"] == 10.0
    from selfimitate_jax import library

    state, cfg, _ = library.load_library(out)
    assert cfg.tgarm.dim == 2 and int(state.num_models) >= 1
    # Means are in radians: |30°| = 0.52 rad, never the raw degrees.
    means = np.asarray(state.tgarm.means)[np.asarray(state.tgarm.active)]
    assert np.abs(means).max() < 0.6
    printed = capsys.readouterr().out
    assert "learned 3 segments" in printed and " rad² (Viterbi path" in printed


def test_learn_aligns_streams_by_channel_name(tmp_path, capsys):
    """Two logs of the same channels, one with its columns in another order: learned in the first's order
    (the library equals the one learned from the first twice); other channels are one line and exit 2
    (they were learned column by column, joints mixed). A log at another rate is resampled to the first's
    (it was refused): the same motion logged at twice the rate, its segments in its own frames, learns the
    same library, and the first log at half the rate of a library continued is learned at the library's."""
    import json as _json

    import jax

    from selfimitate_jax import library, play
    from selfimitate_jax.cli import main

    t = np.arange(60) / 10.0
    y = np.stack([30.0 * np.sin(t), 10.0 * np.cos(t), 5.0 * np.sin(2 * t)], axis=1)
    seg = tmp_path / "seg.json"
    seg.write_text(_json.dumps({"segments": [[0, 19], [20, 39], [40, 59]]}))

    def log(name, cols, names, fps=10):
        p = tmp_path / name
        np.save(p, y[:, cols])
        (tmp_path / (name + ".json")).write_text(_json.dumps({"fps": fps, "channel_names": names,
                                                              "units": ["deg"] * len(cols)}))
        return str(p)

    a = log("a.npy", [0, 1, 2], ["sh", "el", "wr"])
    b = log("b.npy", [2, 0, 1], ["wr", "sh", "el"])
    common = ["--segments", str(seg), "--segments", str(seg), "--num-models", "4", "--capacity", "16"]
    assert main(["learn", a, a, *common, "--out", str(tmp_path / "aa.npz")]) == 0
    assert main(["learn", a, b, *common, "--out", str(tmp_path / "ab.npz")]) == 0
    assert "b.npy: its channels are " in capsys.readouterr().err
    sa, _, _ = library.load_library(tmp_path / "aa.npz")
    sb, _, _ = library.load_library(tmp_path / "ab.npz")
    np.testing.assert_array_equal(np.asarray(sa.tgarm.means), np.asarray(sb.tgarm.means))
    rec = _json.loads((tmp_path / "ab.npz.streams.json").read_text())["streams"][1]
    assert rec["channel_names"] == ["sh", "el", "wr"] and rec["columns_reordered"]
    assert main(["learn", a, log("c.npy", [0, 1, 2], ["sh", "el", "hand"]), *common, "--out",
                 str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "c.npy's channels are not" in err[0], err
    # The same motion at 20 fps (every other frame is a's), its segments in its 120 frames.
    t20 = np.arange(120) / 20.0
    p = tmp_path / "d.npy"
    np.save(p, np.stack([30.0 * np.sin(t20), 10.0 * np.cos(t20), 5.0 * np.sin(2 * t20)], axis=1))
    (tmp_path / "d.npy.json").write_text(_json.dumps({"fps": 20, "channel_names": ["sh", "el", "wr"],
                                                       "units": ["deg"] * 3}))
    seg20 = tmp_path / "seg20.json"
    seg20.write_text(_json.dumps({"segments": [[0, 38], [40, 78], [80, 118]]}))
    at20 = ["--segments", str(seg), "--segments", str(seg20), "--num-models", "4", "--capacity", "16"]
    assert main(["learn", a, str(p), *at20, "--out", str(tmp_path / "ad.npz")]) == 0
    err = capsys.readouterr().err
    assert "d.npy is at 20 fps, " in err and "resampled to 10 fps (linear in time, 120 frames to 60)" in err, err
    sd, _, _ = library.load_library(tmp_path / "ad.npz")
    for x, y_ in zip(jax.tree.leaves(sa), jax.tree.leaves(sd)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y_))
    rows = (tmp_path / "ad.npz.segments.csv").read_text().splitlines()
    assert rows[4].startswith(f"{p},0,38,0.0000,2.0000,") and rows[6].startswith(f"{p},80,118,4.0000,6.0000,")
    rec = _json.loads((tmp_path / "ad.npz.streams.json").read_text())["streams"]
    assert rec[1]["fps"] == 20.0 and rec[1]["learned_fps"] == 10.0 and "learned_fps" not in rec[0]
    # Continued: a library of d at 20 fps learns a (10 fps) at 20 fps; its channels keep the rate.
    assert main(["learn", str(p), "--segments", str(seg20), "--num-models", "4", "--capacity", "16", "--out",
                 str(tmp_path / "d.npz")]) == 0
    assert main(["learn", a, "--segments", str(seg), "--library", str(tmp_path / "d.npz"), "--out",
                 str(tmp_path / "d.npz")]) == 0
    assert "a.npy is at 10 fps, " in capsys.readouterr().err
    assert play.library_channels(tmp_path / "d.npz", 3).fps == 20.0
    # A record resampled from its own rate gives the rate learned.
    rec[0]["learned_fps"] = 5.0
    (tmp_path / "ad.npz.streams.json").write_text(_json.dumps({"streams": rec}))
    assert play.library_channels(tmp_path / "ad.npz", 3).fps == 5.0


def test_learn_states_the_mse_in_the_streams_units():
    """rad² for episodes and angle streams; a stream's one unit squared; units² where mixed or unknown."""
    from selfimitate_jax.commands.learn import mse_unit

    assert mse_unit([]) == "rad²"
    assert mse_unit([{"learned_units": ["rad", "rad"]}]) == "rad²"
    assert mse_unit([{"learned_units": ["m", "m"]}, {"learned_units": ["m"]}]) == "m²"
    assert mse_unit([{"learned_units": ["rad", "m"]}]) == "units²"
    assert mse_unit([{"learned_units": ["?", "?"]}]) == "units²"


def test_boundary_params_pinned_and_in_seconds():
    s = streams.Stream(data=np.zeros((5, 1)), fps=10, channel_names=("a",), units=("deg",))
    bp = streams.boundaries_params(s, streams.StreamSegmentOptions())
    assert int(bp.min_duration) == 3 and int(bp.min_gap) == 10  # 0.3 s and 1 s at 10 fps
    assert float(bp.tau) == 2.0 and float(bp.onset_gate) == 1.5
    assert int(bp.smooth) == 1 and int(bp.join_gap) == 0
    bp2 = streams.boundaries_params(s, streams.StreamSegmentOptions(smooth_s=1.0))
    assert int(bp2.smooth) == 10


def test_a_one_frame_stream_is_one_line_naming_the_file(tmp_path, capsys):
    """A stream of a single row has no change to segment: exit 2, one line naming the file and the count,
    nothing written (a frame input of one frame is segmented, with a warning, as it has a picture)."""
    from selfimitate_jax.cli import main

    p = tmp_path / "one.csv"
    p.write_text("a,b\n1,2\n")
    out = tmp_path / "seg.json"
    assert main(["segment", str(p), "--fps", "30", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert f"{p} holds 1 frame; a stream needs at least 2" in err and "\n" not in err
    assert not out.exists()
    with pytest.raises(InputError, match=r"at least 2 frames, got shape \(1, 2\)"):
        streams.rms_scale(np.ones((1, 2)))


def test_streams_of_new_lengths_compile_nothing_new():
    """segment_stream runs Inc-KSFA in padded chunks and decides ζ padded to a multiple of frames: after
    one stream, streams of other lengths in the same multiple reuse the compiled programs (each new
    length used to compile both: ≈ 3.5 s and 22 MB a length on 2 cores), and a stream's result equals
    the one unpadded call's."""
    from selfimitate_jax import ksfa

    rng = np.random.default_rng(0)

    def stream(n):
        return streams.Stream(data=np.cumsum(rng.standard_normal((n, 3)), 0), fps=30.0,
                              channel_names=("a", "b", "c"), units=("?",) * 3)

    first = stream(300)
    seg = streams.segment_stream(first)
    runs, detects = ksfa.run._cache_size(), boundaries._detect._cache_size()
    for n in (301, 377, 460, 511):
        streams.segment_stream(stream(n))
    assert (ksfa.run._cache_size(), boundaries._detect._cache_size()) == (runs, detects)
    # the same as one call over the whole stream, unpadded
    opts = streams.StreamSegmentOptions()
    x = streams.prepare(first, opts)
    cfg = seg.ksfa_config
    _, info = ksfa.run(cfg, ksfa.make_params(sigma=opts.sigma, admit=opts.admit, forget=opts.forget),
                       jnp.asarray(x, jnp.float32), jnp.ones(len(x), bool))
    np.testing.assert_array_equal(seg.zeta, np.asarray(info.zeta))
    whole = boundaries.detect(info.zeta, jnp.ones(len(x), bool), streams.boundaries_params(first, opts))
    assert seg.segments == boundaries.segments_from_info(whole)[0]


def test_a_stream_of_encoder_steps_gets_the_joint_log_hint(tmp_path, capsys):
    """A stream repeating most of its values exactly (an encoder's steps) and segmented with the stream
    defaults gets one stderr line naming the joint-log rule as flags at its rate; a stream of float noise,
    or one given a rule flag, does not. The JSON holds the share either way."""
    from selfimitate_jax.cli import main

    rng = np.random.default_rng(0)
    t = np.arange(300) / 30.0
    smooth = np.stack([np.sin(t) * (t > 3) * (t < 6), np.cos(t) * (t > 6)], axis=1)
    steps = np.round(smooth / 0.01) * 0.01  # still stretches repeat exactly
    noisy = smooth + 1e-3 * rng.standard_normal(smooth.shape)
    cases = (("steps.npy", steps, [], True), ("noisy.npy", noisy, [], False),
             ("given.npy", steps, ["--tau", "0.5"], False))
    for name, data, flags, hinted in cases:
        p = tmp_path / name
        np.save(p, data)
        out = tmp_path / f"{name}.json"
        assert main(["segment", str(p), "--fps", "30", *flags, "--out", str(out)]) == 0
        err = capsys.readouterr().err
        share = json.loads(out.read_text())["stream"]["repeated_values"]
        assert share == pytest.approx(streams.repeated_share(data), abs=1e-4)
        assert (share >= streams.JOINT_LOG_REPEATS) == (name != "noisy.npy")
        assert ("for a joint log try --tau 0.002 --min-gap 1 --lags 1" in err) == hinted, err
    assert streams.repeated_share(np.zeros((1, 3))) == 0.0


def test_stream_flags_with_no_stream_input_are_an_error(tmp_path, capsys):
    """--channels / --units / --nonfinite (and, for ``learn``, --fps) would be ignored for an episode .npz
    or a video: exit 2, one line naming them, nothing written. ``segment`` takes --fps for frames too."""
    from selfimitate_jax.cli import main

    ep = tmp_path / "ep.npz"
    np.savez(ep, frames=np.zeros((20, 30, 40), np.uint8))
    out = tmp_path / "seg.json"
    assert main(["segment", str(ep), "--channels", "a,b", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--channels applies to feature streams" in err and str(ep) in err and "\n" not in err
    assert main(["learn", str(ep), "--fps", "10", "--out", str(tmp_path / "lib.npz")]) == 2
    assert "--fps applies to feature streams" in capsys.readouterr().err
    assert main(["learn", str(ep), "--units", "deg", "--nonfinite", "hold", "--out",
                 str(tmp_path / "lib.npz")]) == 2
    assert "--units, --nonfinite apply to feature streams" in capsys.readouterr().err
    assert not out.exists() and not (tmp_path / "lib.npz").exists()


def _write_csv(path, header, rows, comment=""):
    path.write_text(comment + header + "\n" + "\n".join(",".join(repr(float(v)) for v in r) for r in rows) + "\n")
    return path


def test_time_column_taken_out_of_the_channels(tmp_path):
    """A column of the frames' times is not a channel: its unit from the header, the rate from the times
    where none is given, the duration from their span."""
    t = np.arange(50) * 40.0  # ms: 25 fps
    x = _arr(50, 2)
    s = streams.load_stream(_write_csv(tmp_path / "a.csv", "time [ms],x [deg],y [deg]", np.c_[t, x]))
    assert s.channel_names == ("x", "y") and s.units == ("deg", "deg") and s.data.shape == (50, 2)
    np.testing.assert_allclose(s.data, x)
    np.testing.assert_allclose(s.times_s, t / 1000.0)
    assert (s.time_column, s.time_unit, s.fps_from) == ("time", "ms", "times") and s.fps == 25.0
    assert s.duration_s == pytest.approx(2.0)
    d = s.describe()
    assert (d["time_column"], d["time_unit"], d["fps_from"]) == ("time", "ms", "times")
    # a rate given wins over the times' (they still place the frames)
    g = streams.load_stream(tmp_path / "a.csv", fps=20)
    assert g.fps == 20.0 and g.fps_from == "given" and g.times_s is not None
    # names and units read from the name, and rostopic's %time in nanoseconds
    for header, scale, unit in (("t,x,y", 1e-3, "s"), ("timestamp_ns,x,y", 1e6, "ns"),
                                ("%time,x,y", 1e6, "ns"), ("stamp (us),x,y", 1e3, "us")):
        s = streams.load_stream(_write_csv(tmp_path / "b.csv", header, np.c_[1e9 + t * scale, x]))
        assert s.time_unit == unit and s.fps == pytest.approx(25.0) and s.channel_names == ("x", "y"), header
    # 'none' keeps it a channel; a .dat without a header names it among ch0, ch1 …
    s = streams.load_stream(tmp_path / "a.csv", time_column="none", fps=25)
    assert s.channel_names == ("time", "x", "y") and s.times_s is None and s.time_column is None
    np.savetxt(tmp_path / "c.dat", np.c_[x[:, :1], t / 1000.0, x[:, 1:]])
    s = streams.load_stream(tmp_path / "c.dat", time_column="ch1")
    assert s.channel_names == ("ch0", "ch2") and s.fps == 25.0 and s.time_unit == "s"
    # a sidecar's or a comment's time_column; the sidecar's null: none
    (tmp_path / "c.dat.json").write_text(json.dumps({"time_column": "ch1"}))
    assert streams.load_stream(tmp_path / "c.dat").channel_names == ("ch0", "ch2")
    (tmp_path / "a.csv.json").write_text(json.dumps({"time_column": None, "fps": 25}))
    assert streams.load_stream(tmp_path / "a.csv").channel_names == ("time", "x", "y")
    _write_csv(tmp_path / "d.csv", "a,clock,b", np.c_[x[:, 0], t, x[:, 1]], comment="# time_column: clock\n")
    s = streams.load_stream(tmp_path / "d.csv", units=["deg", "ms", "deg"])
    assert s.channel_names == ("a", "b") and s.fps == 25.0
    # one unit for every column is not the time column's own: seconds, checked
    s = streams.load_stream(_write_csv(tmp_path / "e.csv", "t,x,y", np.c_[t / 1000.0, x]), units="deg")
    assert s.units == ("deg", "deg") and s.time_unit == "s"


def test_time_column_bad_values_are_errors(tmp_path):
    t = np.arange(20) * 40.0
    x = _arr(20, 2)
    with pytest.raises(InputError, match=r"'time' states no unit, and read as seconds its frames come at 0.025 Hz"):
        streams.load_stream(_write_csv(tmp_path / "a.csv", "time,x,y", np.c_[t, x]))  # ms read as s
    with pytest.raises(InputError, match=r"could be seconds \(1 Hz\) or milliseconds \(1e\+03 Hz\)"):
        streams.load_stream(_write_csv(tmp_path / "g.csv", "time,x,y", np.c_[np.arange(20), x]))  # 1 kHz ticks
    with pytest.raises(InputError, match=r"could each be the frames' times"):
        streams.load_stream(_write_csv(tmp_path / "b.csv", "t,time [ms],y", np.c_[t / 1e3, t, x[:, 0]]))
    back = t.copy()
    back[7] = back[6]
    with pytest.raises(InputError, match=r"'time' does not increase at frame 7 .*--time-column none"):
        streams.load_stream(_write_csv(tmp_path / "c.csv", "time [ms],x,y", np.c_[back, x]))
    nan = t.copy()
    nan[3] = np.nan
    with pytest.raises(InputError, match=r"1 non-finite values \(first at frame 3\)"):
        streams.load_stream(_write_csv(tmp_path / "d.csv", "time [ms],x,y", np.c_[nan, x]), nonfinite="hold")
    with pytest.raises(InputError, match=r"is in 'min'"):
        streams.load_stream(_write_csv(tmp_path / "e.csv", "time [min],x,y", np.c_[t, x]))
    with pytest.raises(InputError, match=r"only column"):
        streams.load_stream(_write_csv(tmp_path / "f.csv", "time [ms]", t[:, None]))
    with pytest.raises(InputError, match=r"time column 'clock' is not one of its columns"):
        streams.load_stream(tmp_path / "c.csv", time_column="clock")


def _dropped_bursts(tmp_path, keep):
    """:func:`_bursts`' stream with only the frames ``keep``, each with its time (ms) in a column."""
    s, _ = _bursts()
    return _write_csv(tmp_path / "drop.csv", "time [ms],x [deg],y [deg]", np.c_[keep * 100.0, s.data[keep]])


def test_segment_on_clock_with_every_frame_is_segment_stream(tmp_path):
    """Evenly spaced times place nothing: the segmentation is the stream's without times."""
    s, seg = _bursts()
    timed = streams.load_stream(_dropped_bursts(tmp_path, np.arange(200)))
    assert timed.fps == 10.0
    on, clk = streams.segment_on_clock(timed, streams.StreamSegmentOptions(capacity=32, rank=8, num_slow=2))
    assert clk.slots is None and clk.times == "used"
    assert on.segments == seg.segments and on.decided == seg.decided
    np.testing.assert_array_equal(on.zeta, seg.zeta)


def test_segment_cli_places_a_stream_with_dropped_frames_on_its_clock(tmp_path, capsys):
    """A recorder that dropped 20 % of a stream's frames wrote the others with their times: on the clock
    (the missing frames blended) the two bursts of motion are found where they are in seconds; segments
    stay in the file's frames. The time column is not segmented as a channel."""
    import json as _json

    from selfimitate_jax.cli import main

    rng = np.random.default_rng(0)
    keep = np.sort(np.concatenate([[0, 199], rng.choice(np.arange(1, 199), 158, replace=False)]))
    p = _dropped_bursts(tmp_path, keep)
    out = tmp_path / "seg.json"
    assert main(["segment", str(p), "--out", str(out)]) == 0
    io = capsys.readouterr()
    assert "has a variable frame rate: its 160 frames span 200 frame periods of 100 ms" in io.err
    assert "(segments_s: in seconds)" in io.err and "--native-rate" not in io.err  # a stream has none
    assert "times from column 'time' in ms" in io.out
    d = _json.loads(out.read_text())
    assert d["stream"]["channel_names"] == ["x", "y"] and d["fps"] == 10.0 and d["num_frames"] == 160
    assert d["clock"]["placed"] and d["clock"]["num_slots"] == 200 and d["clock"]["filled"] == 40
    assert len(d["zeta"]) == 200  # one a slot of the clock
    assert len(d["segments_s"]) == 2, d["segments_s"]
    for (a, b), (start, end), true in zip(d["segments_s"], d["segments"], (5.0, 13.0)):
        assert abs(a - true) <= 0.3 and b > true + 2.0, d["segments_s"]
        assert keep[start] / 10.0 == pytest.approx(a)  # a file frame, its time the segment's start
        assert 0 <= start <= end < 160
    # a rate given slower than the times say: said, the frames segmented as they come at that rate
    even = _dropped_bursts(tmp_path, np.arange(200))
    assert main(["segment", str(even), "--fps", "4", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert ("of the 200 frames of" in err and "come less than a frame period of the rate given, 4 fps, after "
            "the frame before (their times say a faster recorder)" in err), err
    d = _json.loads(out.read_text())
    assert not d["clock"]["placed"] and d["fps"] == 4.0 and len(d["zeta"]) == 200
    # --time-column with an episode .npz: one line, exit 2
    ep = tmp_path / "ep.npz"
    np.savez(ep, frames=np.zeros((20, 30, 40), np.uint8))
    assert main(["segment", str(ep), "--time-column", "t", "--out", str(out)]) == 2
    assert "--time-column applies to feature streams" in capsys.readouterr().err
    assert main(["segment", str(ep), "--lags", "1", "--out", str(out)]) == 2
    assert "--lags applies to feature streams" in capsys.readouterr().err


def test_learn_cli_leaves_a_time_column_out(tmp_path):
    import json as _json

    from selfimitate_jax.cli import main

    t = np.arange(60) / 10.0
    p = _write_csv(tmp_path / "arm.csv", "t,sh [deg],el [deg]",
                   np.c_[t, 30.0 * np.sin(t), 10.0 * np.cos(t)])
    seg = tmp_path / "seg.json"
    seg.write_text(_json.dumps({"segments": [[0, 29], [30, 59]]}))
    out = tmp_path / "lib.npz"
    assert main(["learn", str(p), "--segments", str(seg), "--gamma", "0.05", "--num-models", "4",
                 "--capacity", "8", "--out", str(out)]) == 0
    rec = _json.loads((tmp_path / "lib.npz.streams.json").read_text())["streams"][0]
    assert rec["channel_names"] == ["sh", "el"] and rec["time_column"] == "t" and rec["fps"] == 10.0
    from selfimitate_jax import library

    _, cfg, _ = library.load_library(out)
    assert cfg.tgarm.dim == 2


def test_learn_cli_learns_a_stream_with_dropped_frames_on_its_clock(tmp_path, capsys):
    """Frames 10–12 of 60 missing from a timed stream: ``learn`` blends them back (a model's steps are the
    clock's), maps the segments, given in the file's 57 frames, onto the clock and says so."""
    import argparse
    import json as _json

    from selfimitate_jax.cli import main

    t = np.arange(60) / 10.0
    keep = np.r_[0:10, 13:60]
    y = np.stack([30.0 * np.sin(t), 10.0 * np.cos(t)], axis=1)
    p = _write_csv(tmp_path / "arm.csv", "t,sh [deg],el [deg]", np.c_[t, y][keep])
    args = argparse.Namespace(input=p, fps=None, channels=None, units=None, nonfinite=None, time_column=None)
    ep = streams.episode_from_stream(p, args)
    assert ep["joints"].shape == (60, 2) and ep["slots"].tolist() == keep.tolist()
    np.testing.assert_allclose(ep["joints"][keep], np.deg2rad(y[keep]), rtol=1e-5)
    assert ep["stream"]["clock"]["filled"] == 3 and "slots" not in ep["stream"]["clock"]
    seg = tmp_path / "seg.json"
    seg.write_text(_json.dumps({"segments": [[0, 26], [27, 56]], "num_frames": 57}))
    out = tmp_path / "lib.npz"
    assert main(["learn", str(p), "--segments", str(seg), "--gamma", "0.05", "--num-models", "4",
                 "--capacity", "8", "--out", str(out)]) == 0
    io = capsys.readouterr()
    assert ("3 of the 60 frames of its recorder's clock (10 fps) are missing; learned on that clock, 3 blended"
            in io.err), io.err
    assert "learned 2 segments" in io.out
    rec = _json.loads((tmp_path / "lib.npz.streams.json").read_text())["streams"][0]
    assert rec["clock"]["variable"] and rec["clock"]["num_slots"] == 60 and rec["time_column"] == "t"
    # The segments record keeps the file's frames, as the JSON gave them, and the clock's seconds: the
    # second segment starts at the file's frame 27, the clock's 30 (3 s).
    from selfimitate_jax.io import read_rows_csv

    rows = read_rows_csv(str(out) + ".segments.csv", texts=("input", "label"), ints=("start", "end", "model",
                                                                                       "founded"))
    assert [(r["start"], r["end"]) for r in rows] == [(0, 26), (27, 56)]
    assert [r["start_s"] for r in rows] == [0.0, 3.0] and [r["end_s"] for r in rows] == [3.0, 6.0]


def test_learn_goes_on_learning_a_library(tmp_path, capsys):
    """``learn --library``: a library learned from one log and continued, in place, with a second (its
    columns in another order) is the library both logs learn in one call, bit for bit, with both logs in
    its records; the library's own channels, rate and settings hold for what it goes on learning."""
    import json as _json

    from selfimitate_jax.cli import main
    from selfimitate_jax.io import read_rows_csv

    t = np.arange(60) / 10.0
    y = np.stack([30.0 * np.sin(t), 10.0 * np.cos(t), 5.0 * np.sin(2 * t)], axis=1)
    seg = tmp_path / "seg.json"
    seg.write_text(_json.dumps({"segments": [[0, 19], [20, 39], [40, 59]]}))

    def log(name, cols, names, fps=10, scale=1.0):
        p = tmp_path / name
        np.save(p, scale * y[:, cols])
        (tmp_path / (name + ".json")).write_text(_json.dumps({"fps": fps, "channel_names": names,
                                                              "units": ["deg"] * len(cols)}))
        return str(p)

    a = log("a.npy", [0, 1, 2], ["sh", "el", "wr"])
    b = log("b.npy", [2, 0, 1], ["wr", "sh", "el"], scale=1.5)
    small = ["--num-models", "4", "--capacity", "16"]
    both, lib = tmp_path / "both.npz", tmp_path / "lib.npz"
    assert main(["learn", a, b, "--segments", str(seg), "--segments", str(seg), *small, "--out", str(both)]) == 0
    assert main(["learn", a, "--segments", str(seg), *small, "--out", str(lib)]) == 0
    capsys.readouterr()
    assert main(["learn", b, "--segments", str(seg), "--library", str(lib), "--out", str(lib)]) == 0
    out = capsys.readouterr()
    assert "continued " in out.out and "its channels are " in out.err
    za, zb = np.load(both), np.load(lib)
    assert za.files == zb.files and all(np.array_equal(za[k], zb[k]) for k in za.files)
    assert (tmp_path / "both.npz.segments.csv").read_text().replace("both.npz", "") == \
        (tmp_path / "lib.npz.segments.csv").read_text().replace("lib.npz", "")
    rows = read_rows_csv(str(lib) + ".segments.csv", texts=("input",), ints=("start", "end", "model", "founded"))
    assert [r["input"] for r in rows] == [a] * 3 + [b] * 3
    recs = _json.loads((tmp_path / "lib.npz.streams.json").read_text())["streams"]
    assert [r["channel_names"] for r in recs] == [["sh", "el", "wr"]] * 2 and recs[1]["columns_reordered"]
    # What a library cannot go on learning is one line, exit 2, and the library is left as it was.
    kept = lib.read_bytes()
    go_on = ["--segments", str(seg), "--library", str(lib), "--out", str(lib)]
    for argv, match in (
            ([log("c.npy", [0, 1, 2], ["sh", "el", "hand"]), *go_on], "lib.npz's: hand is not among sh, el, wr"),
            ([a, *go_on, "--rho", "0.9"], "--rho 0.9 differs from the 0.85 "),
            ([a, *go_on, "--capacity", "8"], "--capacity 8 is smaller than the 16 "),
            ([a, "--segments", str(seg), "--library", str(seg), "--out", str(tmp_path / "x.npz")],
             "seg.json as an action library file"),
    ):
        assert main(["learn", *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and match in err[0], (match, err)
    assert lib.read_bytes() == kept
    # Given again as they are, the library's settings are fine.
    assert main(["learn", a, "--segments", str(seg), "--library", str(lib), *small, "--rho", "0.85",
                 "--out", str(tmp_path / "again.npz")]) == 0
