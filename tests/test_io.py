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
