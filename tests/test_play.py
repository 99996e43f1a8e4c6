"""`selfimitate imitate --play`: a library's models played as learned, without demonstrations (a library
learned from a robot's joint log); the channels from the stream record, trajectories back in the recorded
units, the DARwIn-OP's joints performed in MJX (slow: one MJX compile)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from selfimitate_jax import play
from selfimitate_jax.cli import main
from selfimitate_jax.errors import InputError

T = np.arange(60) / 10.0
ARM = np.stack([30.0 * np.sin(T), 10.0 * np.cos(T)], axis=1)  # degrees, 10 fps
SEGMENTS = [[0, 19], [20, 39], [40, 59]]


@pytest.fixture(scope="module")
def arm_library(tmp_path_factory):
    """A library learned by `selfimitate learn` from a 2-channel stream in degrees at 10 fps, one model a
    segment (the three thirds of a sine and cosine differ)."""
    d = tmp_path_factory.mktemp("arm")
    np.save(d / "arm.npy", ARM)
    (d / "arm.npy.json").write_text(json.dumps({"fps": 10, "channel_names": ["sh", "el"],
                                                "units": ["deg", "deg"]}))
    (d / "seg.json").write_text(json.dumps({"segments": SEGMENTS}))
    lib = d / "lib.npz"
    assert main(["learn", str(d / "arm.npy"), "--segments", str(d / "seg.json"), "--num-models", "4",
                 "--capacity", "16", "--out", str(lib)]) == 0
    return lib


def test_channels_from_the_stream_record_or_the_darwin_joints(tmp_path, arm_library):
    from selfimitate_jax.sim import FPS, JOINT_NAMES

    ch = play.library_channels(arm_library, 2)
    assert ch.names == ("sh", "el") and ch.units == ("deg", "deg") and ch.learned_units == ("rad", "rad")
    assert ch.fps == 10.0 and play.darwin_columns(ch) is None
    with pytest.raises(InputError, match="names 2 channels"):
        play.library_channels(arm_library, 3)
    # No record: a library learned from episodes, the 20 joints at the sim's rate.
    ch = play.library_channels(tmp_path / "lib.npz", 20)
    assert ch.names == JOINT_NAMES and ch.fps == FPS
    np.testing.assert_array_equal(play.darwin_columns(ch), np.arange(20))
    assert ch == play.joint_channels()  # what a library learned in Python from episodes' joints has
    with pytest.raises(InputError, match="2 channels and no stream record lib.npz.streams.json"):
        play.library_channels(tmp_path / "lib.npz", 2)
    (tmp_path / "lib.npz.streams.json").write_text("{not json")
    with pytest.raises(InputError, match="damaged"):
        play.library_channels(tmp_path / "lib.npz", 20)
    for text in ('{"streams": []}', '{"streams": {"fps": 10}}', '{"streams": [{"fps": 10}]}'):
        (tmp_path / "lib.npz.streams.json").write_text(text)
        with pytest.raises(InputError, match="lib.npz.streams.json is damaged"):
            play.library_channels(tmp_path / "lib.npz", 20)
    # The record read once serves both: the channels from the records given equal those read.
    records = play.stream_records(arm_library)
    assert [r["channel_names"] for r in records] == [["sh", "el"]]
    assert play.library_channels(arm_library, 2, records) == play.library_channels(arm_library, 2)
    assert play.stream_records(tmp_path / "none.npz") == []
    # The joints in another order and case are found; an angle joint in metres is not a joint.
    names = tuple(reversed([j.upper() for j in JOINT_NAMES]))
    shuffled = play.Channels(names, ("deg",) * 20, ("rad",) * 20, 30.0, "x")
    np.testing.assert_array_equal(play.darwin_columns(shuffled), np.arange(20)[::-1])
    import dataclasses

    assert play.darwin_columns(dataclasses.replace(shuffled, learned_units=("m",) + ("rad",) * 19)) is None


def test_learn_says_which_model_learned_each_segment(arm_library):
    """LIBRARY.npz.segments.csv: each segment's frames, seconds (10 fps) and model; here each founded its
    own, and a stream without ground truth has no label."""
    from selfimitate_jax.io import read_rows_csv

    rows = read_rows_csv(str(arm_library) + ".segments.csv", texts=("input", "label"),
                         ints=("start", "end", "model", "founded"))
    assert [(r["start"], r["end"]) for r in rows] == [tuple(s) for s in SEGMENTS]
    assert [r["start_s"] for r in rows] == [0.0, 2.0, 4.0] and [r["end_s"] for r in rows] == [2.0, 4.0, 6.0]
    assert [r["model"] for r in rows] == [0, 1, 2] and all(r["founded"] == 1 for r in rows)
    assert all(r["input"].endswith("arm.npy") and r["label"] == "" for r in rows)


def test_parse_models():
    assert play.parse_models("all", 3) == [0, 1, 2]
    assert play.parse_models("2, 0,2", 3) == [2, 0]
    for text, match in (("3", "model 3 is not in the library: it has models 0 to 2"), ("x", "got 'x'"),
                        ("-1", "model -1"), (",", "no model number")):
        with pytest.raises(InputError, match=match):
            play.parse_models(text, 3)
    with pytest.raises(InputError, match="no learned model"):
        play.parse_models("all", 0)


def test_to_rate_is_linear_in_time():
    x = np.stack([np.arange(10.0), 2.0 * np.arange(10.0)], axis=1)
    np.testing.assert_array_equal(play.to_rate(x, 10, 30.0, 30.0 * (1 + 1e-6)), x)
    half = play.to_rate(x, 10, 60.0, 30.0)  # every other frame
    np.testing.assert_allclose(half, x[::2])
    up = play.to_rate(x, 7, 10.0, 30.0)  # frames 0..6 at 10 fps read at 30 fps: 19 frames, t = k/3
    np.testing.assert_allclose(up[:, 0], np.arange(19) / 3.0)
    odd = play.to_rate(np.sin(np.arange(20.0))[:, None], 20, 25.0, 30.0)
    t = np.arange(len(odd)) * 25.0 / 30.0
    np.testing.assert_allclose(odd[:, 0], np.interp(t, np.arange(20.0), np.sin(np.arange(20.0))))
    assert t[-1] <= 19.0 < t[-1] + 25.0 / 30.0


def test_targets_past_the_actuators_ranges_are_counted():
    from selfimitate_jax.sim import load_model

    model = load_model()
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    inside = np.zeros((5, 20))
    past = inside.copy()
    past[1, 0] = hi[0] + 0.01
    past[3, 4], past[3, 7] = lo[4] - 0.01, hi[7] + 1.0
    past[4] = np.pi  # a log whose zero is half a turn off
    assert play.out_of_range([inside, past, past[:2]], model).tolist() == [0, 3, 1]


def test_each_model_replays_its_segment(arm_library):
    """A model learned from one segment plays it back: as many frames, and closer to it (time-normalised)
    than the segment's frames are to their model's nearest nodes (what its nodes can hold)."""
    from selfimitate_jax import imitate as im
    from selfimitate_jax import library

    state, cfg, _ = library.load_library(arm_library)
    assert int(state.num_models) == 3
    played = play.generate(state, [0, 1, 2])
    seg_rad = [np.deg2rad(ARM[s:e + 1]) for s, e in SEGMENTS]
    assert played.num_frames.tolist() == [20, 20, 20] and played.segments.tolist() == [1, 1, 1]
    for b in range(3):
        means = np.asarray(state.tgarm.means[b])[np.asarray(state.tgarm.active[b])]
        nearest = np.min(np.sum((seg_rad[b][:, None] - means[None]) ** 2, axis=-1), axis=1).mean() / 2
        got = np.asarray(im.resample(played.targets[b], 20, 64))
        want = np.asarray(im.resample(seg_rad[b], 20, 64))
        err = float(np.mean((got - want) ** 2))
        assert err < nearest, (b, err, nearest)
    # One model alone is the same motion as in the batch.
    one = play.generate(state, [1])
    np.testing.assert_allclose(one.targets[0][:20], played.targets[1][:20], atol=1e-6)


def test_trajectory_is_written_in_the_recorded_units_and_reads_back(tmp_path, arm_library):
    from selfimitate_jax import library, streams

    state, cfg, _ = library.load_library(arm_library)
    ch = play.library_channels(arm_library, cfg.tgarm.dim)
    played = play.generate(state, [0])
    path = play.write_trajectory(tmp_path / "m.csv", played.targets[0], int(played.num_frames[0]), ch)
    assert path.read_text().splitlines()[0] == "t [s],sh [deg],el [deg]"
    back = streams.load_stream(path)
    assert back.fps == pytest.approx(10.0, rel=1e-6) and back.channel_names == ("sh", "el")
    assert back.units == ("deg", "deg") and back.num_frames == 20
    np.testing.assert_allclose(np.deg2rad(back.data), played.targets[0][:20], rtol=1e-5, atol=1e-6)


def test_cli_play_writes_the_models_of_a_stream_library(tmp_path, arm_library, capsys):
    out = tmp_path / "o"
    assert main(["imitate", str(arm_library), "--play", "0,2", "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert "not the DARwIn-OP's 20 joints" in cap.err and "not performed" in cap.err
    assert "played 2 models (40 frames, 4.0 s at 10 fps; channels sh [deg], el [deg])" in cap.out
    import csv

    rows = list(csv.DictReader(open(out / "play.csv")))
    assert [r["model"] for r in rows] == ["0", "2"] and [r["trajectory"] for r in rows] == ["model_0.csv",
                                                                                           "model_2.csv"]
    assert all(r["performed"] == "0" and r["upright"] == "" and r["frames"] == "20" for r in rows)
    assert (out / "model_2.csv").is_file() and not (out / "model_1.csv").exists()
    assert not (out / "play.mp4").exists()


def test_cli_play_again_into_a_folder_leaves_only_its_own_files(tmp_path, arm_library, capsys):
    """A second --play into the same folder removes the trajectories (and the video) of the earlier run that
    it does not write again, and says so; files the earlier play.csv does not name stay."""
    out = tmp_path / "o"
    assert main(["imitate", str(arm_library), "--play", "all", "--out", str(out)]) == 0
    (out / "play.mp4").write_bytes(b"an earlier run's video")  # as a performed run leaves it
    (out / "notes.txt").write_text("mine")
    (out / "model_7.csv").write_text("not in play.csv")
    capsys.readouterr()
    assert main(["imitate", str(arm_library), "--play", "1", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert f"removed 3 files an earlier run wrote into {out} (model_0.csv, model_2.csv, play.mp4)" in err
    assert sorted(p.name for p in out.iterdir()) == ["model_1.csv", "model_7.csv", "notes.txt", "play.csv"]


def test_cli_play_writes_trajectories_at_a_given_rate(tmp_path, arm_library, capsys):
    """--rate 20 on a 10 fps library: twice the samples, linear in time (the library's own at even rows)."""
    assert main(["imitate", str(arm_library), "--play", "1", "--out", str(tmp_path / "own")]) == 0
    assert main(["imitate", str(arm_library), "--play", "1", "--rate", "20", "--out", str(tmp_path / "r")]) == 0
    assert "model_K.csv at 20 Hz" in capsys.readouterr().out
    own = np.loadtxt(tmp_path / "own" / "model_1.csv", delimiter=",", skiprows=1)
    fast = np.loadtxt(tmp_path / "r" / "model_1.csv", delimiter=",", skiprows=1)
    assert own.shape == (20, 3) and fast.shape == (39, 3)
    np.testing.assert_allclose(fast[:, 0], np.arange(39) / 20.0)
    np.testing.assert_allclose(fast[::2], own, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(fast[1::2, 1:], 0.5 * (own[:-1, 1:] + own[1:, 1:]), rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("argv, match", [
    (["--play", "--rate", "0"], "--rate 0 must be a positive number"),
    (["--rate", "50"], "--rate 50 applies with --play only"),
    (["--play", "--episodes", "ep.npz"], "--play plays the library's own models: --episodes belong"),
    (["--play", "--actions", "RAR90"], "--actions belong to recognition"),
    (["--play", "7"], "model 7 is not in the library"),
    (["--play", "--mirror"], "--mirror needs a library of the DARwIn-OP's 20 joints"),
])
def test_cli_play_bad_input_is_one_line(tmp_path, arm_library, capsys, argv, match):
    code = main(["imitate", str(arm_library), *argv, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and match in err[0], err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
@pytest.mark.lenient_promotion
def test_a_joint_log_library_is_performed_in_mjx(tmp_path, capsys):
    """A DARwIn-OP joint log (degrees, its columns in another order, 60 fps) → segment → learn → play: the
    observer performs each model upright, the trajectories come back at 60 fps in degrees, and --mirror
    plays the mirrored joints."""
    from selfimitate_jax import imitate as im
    from selfimitate_jax.sim import EpisodeSpec, JOINT_NAMES, load_model, simulate

    ep = simulate(EpisodeSpec(("RAR90", "LAR90"), 2.5, "fixed"), progress=False)
    order = np.arange(20)[::-1]
    t = np.arange(2 * ep.num_frames) / 60.0
    q = np.stack([np.interp(t, np.arange(ep.num_frames) / 30.0, ep.joints[:, j]) for j in order], axis=1)
    log = tmp_path / "joints.csv"
    np.savetxt(log, np.column_stack([t, np.degrees(q)]), delimiter=",", comments="", fmt="%.6f",
               header="time [s]," + ",".join(f"{JOINT_NAMES[j]} [deg]" for j in order))
    seg = [[2 * int(s), 2 * int(e) + 1] for s, e in zip(ep.starts, ep.ends)]
    (tmp_path / "seg.json").write_text(json.dumps({"segments": seg}))
    lib = tmp_path / "lib.npz"
    assert main(["learn", str(log), "--segments", str(tmp_path / "seg.json"), "--out", str(lib)]) == 0
    assert main(["imitate", str(lib), "--play", "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "performed in MJX: upright 2/2" in out, out
    assert (tmp_path / "o" / "play.mp4").stat().st_size > 1000
    import csv

    rows = list(csv.DictReader(open(tmp_path / "o" / "play.csv")))
    assert [r["performed"] for r in rows] == ["1", "1"]
    # Each model as long as its segment, at 60 fps.
    assert [int(r["frames"]) for r in rows] == [e - s + 1 for s, e in seg]
    first = np.loadtxt(tmp_path / "o" / "model_0.csv", delimiter=",", skiprows=1)
    assert first[1, 0] == pytest.approx(1 / 60, rel=1e-6)
    assert main(["imitate", str(lib), "--play", "0", "--mirror", "--no-video", "--out", str(tmp_path / "m")]) == 0
    mirrored = np.loadtxt(tmp_path / "m" / "model_0.csv", delimiter=",", skiprows=1)
    mm = im.mirror_map(load_model())
    cols = order.argsort()  # the log's column of each servo-ID joint
    want = im.mirror_joints(first[:, 1:][:, cols], mm)
    np.testing.assert_allclose(mirrored[:, 1:][:, cols], want, atol=1e-4)
