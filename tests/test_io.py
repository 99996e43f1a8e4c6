"""`io.read_npz`: every way an .npz can be bad is one InputError naming the file, for every reader."""

from __future__ import annotations

import numpy as np
import pytest

from selfimitate_jax.cli import main
from selfimitate_jax.errors import InputError
from selfimitate_jax.io import read_npz


def _bad_files(tmp_path):
    """name -> (path, what the one-line error must say)."""
    good = tmp_path / "good.npz"
    np.savez(good, frames=np.linspace(0, 1, 40 * 30 * 20, dtype=np.float32).reshape(20, 30, 40))
    raw = good.read_bytes()
    text = tmp_path / "text.npz"
    text.write_text("frames, not an archive\n")
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(raw[: len(raw) // 2])
    damaged = bytearray(raw)  # the central directory intact, the member's data zeroed: a CRC error
    damaged[len(raw) // 2: len(raw) // 2 + 512] = bytes(512)
    (tmp_path / "damaged.npz").write_bytes(bytes(damaged))
    np.savez(tmp_path / "objects.npz", frames=np.array([{"a": 1}, None], dtype=object))
    return {
        "text": (text, "not a zip archive"),
        "truncated": (truncated, "damaged or truncated archive"),
        "damaged": (tmp_path / "damaged.npz", "member 'frames' is damaged"),
        "objects": (tmp_path / "objects.npz", "member 'frames' holds Python objects"),
    }


def test_read_npz_reads_eagerly_and_names_what_is_wrong(tmp_path):
    bad = _bad_files(tmp_path)
    arrays, names = read_npz(tmp_path / "good.npz", keys=("frames", "absent"))
    assert names == ("frames",) and set(arrays) == {"frames"} and arrays["frames"].shape == (20, 30, 40)
    with pytest.raises(InputError, match="does not exist"):
        read_npz(tmp_path / "missing.npz")
    for path, says in bad.values():
        with pytest.raises(InputError, match=says) as err:
            read_npz(path, what="an episode .npz")
        assert str(path) in str(err.value) and "an episode .npz" in str(err.value)
        assert "allow_pickle" not in str(err.value)  # numpy's advice to unpickle is not passed on


@pytest.mark.parametrize("command", ["segment", "learn", "imitate"])
def test_every_npz_reader_exits_2_with_one_line(tmp_path, capsys, command):
    """Before read_npz, `segment` read members lazily: a damaged or pickled member was a traceback."""
    for name, (path, says) in _bad_files(tmp_path).items():
        if command == "learn" and name in ("damaged", "objects"):
            says = "no 'joints' array"  # learn reads only the members it needs; 'frames' is not one
        out = tmp_path / ("out.json" if command == "segment" else "out")
        assert main([command, str(path), "--out", str(out)]) == 2, name
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0] and str(path) in err[0], (name, err)
        assert not out.exists()


def test_check_writable_refuses_an_input_under_any_name(tmp_path):
    from selfimitate_jax.io import check_writable

    src = tmp_path / "log.csv"
    src.write_text("a\n1\n")
    (tmp_path / "link.csv").symlink_to(src)
    for out in (src, tmp_path / "." / "log.csv", tmp_path / "link.csv"):
        with pytest.raises(InputError, match=f"it is the input {src}"):
            check_writable(out, inputs=[None, src])
    with pytest.raises(InputError, match="it is the output"):  # not written yet: compared by path
        check_writable(tmp_path / "ep.npz", outputs=[tmp_path / "." / "ep.npz"])
    assert check_writable(tmp_path / "seg.json", inputs=[src]) == tmp_path / "seg.json"


def test_an_output_named_as_an_input_is_refused_and_the_input_kept(tmp_path, capsys):
    """`segment walk.csv --out walk.csv`, `learn ep.npz --out ep.npz`, `learn log --segments seg.json --out
    seg.json` and an output onto a stream's metadata sidecar: one line, exit 2, the input unchanged (each
    was overwritten by the command's output)."""
    import json

    t = np.arange(90) / 30.0
    walk = tmp_path / "walk.csv"
    np.savetxt(walk, np.column_stack([t, np.sin(t)]), delimiter=",", header="time [s],a [deg]", comments="")
    arm = tmp_path / "arm.npy"
    np.save(arm, np.random.default_rng(0).random((50, 2)))
    side = tmp_path / "arm.npy.json"
    side.write_text(json.dumps({"fps": 30}))
    seg = tmp_path / "seg.json"
    seg.write_text(json.dumps({"segments": [[0, 40]]}))
    ep = tmp_path / "ep.npz"
    np.savez(ep, joints=np.zeros((10, 20), np.float32))
    before = {p: p.read_bytes() for p in (walk, side, seg, ep)}
    for argv, victim in ((["segment", str(walk), "--out", str(walk)], walk),
                         (["segment", str(arm), "--out", str(side)], side),
                         (["learn", str(ep), "--out", str(ep)], ep),
                         (["learn", str(walk), "--segments", str(seg), "--out", str(seg)], seg)):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"it is the input {victim}" in err[0], err
    assert all(p.read_bytes() == b for p, b in before.items())


@pytest.mark.parametrize("argv", [
    ["segment", "{d}", "--out", "{t}/o.json"],
    ["learn", "{d}", "--out", "{t}/l.npz"],
    ["imitate", "{d}", "--play", "--out", "{t}/o"],
])
def test_a_folder_given_as_a_file_is_said_to_be_one(tmp_path, capsys, argv):
    """A folder where a file belongs is "is a folder" (it read "does not exist", of a folder that does)."""
    from selfimitate_jax.io import check_file

    d = tmp_path / "shots"
    d.mkdir()
    assert main([a.format(d=d, t=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{d} is a folder" in err[0] and "does not exist" not in err[0], err
    with pytest.raises(InputError, match=f"episode file {tmp_path / 'x.npz'} does not exist"):
        check_file(tmp_path / "x.npz", "episode file")


@pytest.mark.parametrize("argv", [
    ["imitate", "{p}", "--play", "--out", "{t}/o"],
    ["learn", "{t}/ep.npz", "--library", "{p}", "--out", "{t}/o.npz"],
])
def test_a_pipe_given_as_a_file_is_said_to_be_one(tmp_path, capsys, argv):
    """A named pipe (or ``<(...)``'s /dev/fd/N) where a file belongs, except the inputs of ``segment`` and
    ``learn``, is one line saying so: it read "does not exist", of a path that does. Nothing is read from it
    (no writer is ever attached here)."""
    import os

    fifo = tmp_path / "clip.avi"
    os.mkfifo(fifo)
    np.savez(tmp_path / "ep.npz", joints=np.zeros((30, 20), np.float32), starts=[0], ends=[29])
    assert main([a.format(p=fifo, t=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{fifo} is not a file but a pipe or a device" in err[0], err


def _video_bytes(tmp_path) -> bytes:
    """A small MJPG .avi of a bar moving right and back, as bytes."""
    import cv2

    path = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (64, 48))
    for k in range(90):
        im = np.zeros((48, 64, 3), np.uint8)
        x = 10 + min(k, 90 - k) // 2
        im[10:30, x:x + 8] = 255
        w.write(im)
    w.release()
    return path.read_bytes()


def test_input_kind_from_the_first_bytes(tmp_path):
    import io as _io

    from selfimitate_jax.io import input_kind

    buf = _io.BytesIO()
    np.savez(buf, frames=np.zeros((2, 3, 3), np.uint8))
    assert input_kind(buf.getvalue()) == ("an episode .npz", ".npz")
    buf = _io.BytesIO()
    np.save(buf, np.zeros((4, 2)))
    assert input_kind(buf.getvalue()) == ("an .npy stream", ".npy")
    assert input_kind(b"# fps: 30\na [deg],b [deg]\n1,2\n") == ("a text stream", ".csv")
    assert input_kind("\ufeff# fps: 30\na;b\n1,5;2\n".encode()) == ("a text stream", ".csv")
    assert input_kind(b"1.0 2.0\n3.0 4.0\n") == ("a text stream", ".txt")
    cut = b"0.5 1.5\n" * 8191 + b"# abcde" + "\u00b0".encode()[:1]  # a two-byte character cut at the end
    assert len(cut) == 1 << 16 and input_kind(cut, whole=False) == ("a text stream", ".txt")
    assert input_kind(cut, whole=True)[0] == "a video"  # the whole file, so not UTF-8
    assert input_kind(_video_bytes(tmp_path)) == ("a video", "")


def test_spooled_input_leaves_a_file_as_it_is(tmp_path):
    from selfimitate_jax.io import spooled_input

    for path in (tmp_path / "x.csv", tmp_path / "missing.avi", tmp_path):
        if path.suffix == ".csv":
            path.write_text("1,2\n")
        with spooled_input(path) as (got, note):
            assert got == path and note is None


def _segment_json(tmp_path, capsys, argv) -> tuple[dict, str]:
    import json

    out = tmp_path / "o.json"
    assert main(["segment", *argv, "--out", str(out)]) == 0
    return json.loads(out.read_text()), capsys.readouterr().err


def test_segment_reads_a_video_from_standard_input_and_a_named_pipe(tmp_path, capsys, monkeypatch):
    """``segment -`` and ``segment <(cat clip.avi)`` read the pipe to its end into a temporary file and
    segment it as the file itself; the JSON names the input as given, and nothing is left behind."""
    import io as _io
    import os
    import sys
    import tempfile
    import threading

    data = _video_bytes(tmp_path)
    (tmp_path / "clip.avi").write_bytes(data)
    ref, _ = _segment_json(tmp_path, capsys, [str(tmp_path / "clip.avi")])
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "spool"))
    (tmp_path / "spool").mkdir()
    monkeypatch.setattr(sys, "stdin", _io.TextIOWrapper(_io.BytesIO(data)))
    got, err = _segment_json(tmp_path, capsys, ["-"])
    assert f"standard input ({len(data) / 1e3:.3g} kB) read as a video into" in err
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    writer = threading.Thread(target=fifo.write_bytes, args=(data,), daemon=True)  # no hang should segment fail
    writer.start()
    piped, err = _segment_json(tmp_path, capsys, [str(fifo)])
    writer.join()
    assert f"input {fifo} ({len(data) / 1e3:.3g} kB) read as a video" in err
    assert got["input"] == "-" and piped["input"] == str(fifo)
    for key in ("segments", "zeta", "video", "settings"):
        assert got[key] == ref[key] == piped[key], key
    assert list((tmp_path / "spool").iterdir()) == []


def test_segment_reads_a_stream_from_standard_input(tmp_path, capsys, monkeypatch):
    import io as _io
    import sys

    t = np.arange(200) / 20.0
    rows = "".join(f"{a:.6f},{b:.6f}\n" for a, b in zip(np.sin(t) * (t > 3), np.cos(t) * (t > 6)))
    text = "# fps: 20\nsh [deg],el [deg]\n" + rows
    (tmp_path / "arm.csv").write_text(text)
    ref, _ = _segment_json(tmp_path, capsys, [str(tmp_path / "arm.csv")])
    monkeypatch.setattr(sys, "stdin", _io.TextIOWrapper(_io.BytesIO(text.encode())))
    got, err = _segment_json(tmp_path, capsys, ["-"])
    assert "read as a text stream" in err
    assert got["input"] == got["stream"]["source"] == "-"
    assert got["segments"] == ref["segments"] and got["zeta"] == ref["zeta"] and got["fps"] == 20.0


@pytest.mark.parametrize("data, tty, match", [
    (b"", False, "standard input is empty"),
    (b"", True, "input '-' is standard input, which is a terminal"),
])
def test_segment_from_an_empty_or_terminal_standard_input_is_one_line(tmp_path, capsys, monkeypatch, data,
                                                                       tty, match):
    import io as _io
    import sys

    stdin = _io.TextIOWrapper(_io.BytesIO(data))
    if tty:
        monkeypatch.setattr(stdin, "isatty", lambda: True, raising=False)
    monkeypatch.setattr(sys, "stdin", stdin)
    assert main(["segment", "-", "--out", str(tmp_path / "o.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[-1], err
    assert not (tmp_path / "o.json").exists()


def test_learn_reads_a_stream_from_standard_input(tmp_path, capsys, monkeypatch):
    """``learn -`` learns a piped stream as the file itself, its records naming it ``-``; a stream flag is
    checked once the pipe is read; standard input is read once."""
    import io as _io
    import json
    import sys

    t = np.arange(60) / 10.0
    text = "sh [deg],el [deg]\n" + "".join(f"{a:.6f},{b:.6f}\n" for a, b in zip(30 * np.sin(t), 10 * np.cos(t)))
    (tmp_path / "arm.csv").write_text(text)
    (tmp_path / "seg.json").write_text(json.dumps({"segments": [[0, 19], [20, 39], [40, 59]]}))
    flags = ["--segments", str(tmp_path / "seg.json"), "--fps", "10", "--num-models", "4", "--capacity", "8"]
    assert main(["learn", str(tmp_path / "arm.csv"), *flags, "--out", str(tmp_path / "a.npz")]) == 0
    monkeypatch.setattr(sys, "stdin", _io.TextIOWrapper(_io.BytesIO(text.encode())))
    assert main(["learn", "-", *flags, "--out", str(tmp_path / "b.npz")]) == 0
    assert "standard input (" in capsys.readouterr().err
    a, b = (np.load(tmp_path / f"{k}.npz") for k in "ab")
    assert sorted(a.files) == sorted(b.files) and all(np.array_equal(a[k], b[k]) for k in a.files)
    rec = json.loads((tmp_path / "b.npz.streams.json").read_text())["streams"][0]
    assert rec["source"] == "-" and rec["units"] == ["deg", "deg"]
    assert (tmp_path / "b.npz.segments.csv").read_text().splitlines()[1].startswith("-,0,19,")
    episode = tmp_path / "ep.npz"
    np.savez(episode, joints=np.zeros((30, 2), np.float32), starts=[0], ends=[29])
    monkeypatch.setattr(sys, "stdin", _io.TextIOWrapper(_io.BytesIO(episode.read_bytes())))
    assert main(["learn", "-", "--fps", "10", "--out", str(tmp_path / "c.npz")]) == 2
    assert "--fps applies to feature streams" in capsys.readouterr().err
    monkeypatch.setattr(sys, "stdin", _io.TextIOWrapper(_io.BytesIO(episode.read_bytes())))
    assert main(["learn", "-", "--num-models", "2", "--capacity", "8", "--out", str(tmp_path / "c.npz")]) == 0
    assert "standard input (" in capsys.readouterr().err and (tmp_path / "c.npz").is_file()
    assert not (tmp_path / "c.npz.streams.json").exists()  # an episode, not a stream
    assert main(["learn", "-", "--segments", "-", "--out", str(tmp_path / "c.npz")]) == 2
    assert "standard input ('-') can be read once" in capsys.readouterr().err
