"""The held-out codecs report (results/codecs.md): its encoders' files, the still change it measures, and
its writer; the committed report is made from its CSV."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from selfimitate_jax.io import read_rows_csv

RESULTS = Path(__file__).resolve().parents[1] / "results"


def _codec(name: str):
    from selfimitate_jax.reproductions import codecs

    return {c[0]: c for c in codecs.CODECS}[name]


def test_a_lossless_file_is_segmented_from_the_frames_themselves(tmp_path):
    """FFV1 through OpenCV's writer and reader gives back every grey level, so the report's lossless row
    is the frames' own and any other row's difference is the encoder's."""
    from selfimitate_jax import frames as fr
    from selfimitate_jax.reproductions import codecs

    frames = np.random.default_rng(0).integers(0, 256, (12, 120, 160), dtype=np.uint8)
    path = codecs.encode(frames, _codec("FFV1 (lossless)"), tmp_path / "clip")
    assert path.suffix == ".mkv" and fr.video_fps(path) == 30
    np.testing.assert_array_equal(fr.read_video(path), frames)
    np.testing.assert_array_equal(fr.preprocess_video(path), fr.preprocess(frames))
    lossy = codecs.encode(frames, _codec("MPEG-4 Part 2 (mp4v)"), tmp_path / "clip")
    back = fr.read_video(lossy)
    assert lossy.suffix == ".mp4" and back.shape == frames.shape and not np.array_equal(back, frames)


def test_still_change_is_the_temporal_difference_away_from_the_actions():
    from selfimitate_jax.reproductions import codecs

    r = 0.01
    sign = np.where((np.arange(40) // 2) % 2 == 0, 1.0, -1.0)  # x_t − x_{t−2} = ±2r on every frame
    xs = np.zeros((40, 6)) + r * sign[:, None]
    xs[15:22] += 0.5 * np.arange(7)[:, None]  # an action on frames 15–21
    got = codecs.still_change(xs, [15], [21], lag=2, pad=3)
    # t and t − 2 both outside 12–24: t = 2 … 11 and 27 … 39
    assert len(got) == 10 + 13
    np.testing.assert_allclose(got, 2 * r)


def test_ffmpeg_is_found_where_the_report_says(monkeypatch):
    import shutil

    from selfimitate_jax.errors import InputError
    from selfimitate_jax.reproductions import codecs

    program = shutil.which("true") or pytest.skip("no `true` program")
    monkeypatch.setenv("FFMPEG", program)
    assert codecs.find_ffmpeg() == program
    monkeypatch.setenv("FFMPEG", "/opt/video/ffmpeg")
    with pytest.raises(InputError, match=r"\$FFMPEG is '/opt/video/ffmpeg', which is no program"):
        codecs.find_ffmpeg()
    monkeypatch.delenv("FFMPEG")
    monkeypatch.setattr(shutil, "which", lambda name: None)
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # not installed
    assert codecs.find_ffmpeg() is None
    frames = np.zeros((3, 8, 8), np.uint8)
    with pytest.raises(RuntimeError, match="H.264 CRF 23 .* needs an ffmpeg program"):
        codecs.encode(frames, _codec("H.264 CRF 23 (x264's default)"), Path("unused"), ffmpeg=None)


def test_codecs_report_writer(tmp_path):
    from selfimitate_jax.reproductions import codecs

    base = dict(picture="160×120", group="fixed", speed=2.5, err_start=1.0, err_end=2.0, actions=30,
                starts_early=1)
    rows = [dict(base, codec="frames (no file)", writer="", kbit_s=float("nan"), still_median_grey=0.92,
                 still_p90_grey=1.01, acc_start=96.0, acc_end=92.0, f1=0.95, starts_within_1=0.7, segments=32),
            dict(base, codec="MJPEG", writer="OpenCV 5.1.0", kbit_s=444.4, still_median_grey=0.87,
                 still_p90_grey=0.97, acc_start=95.0, acc_end=91.0, f1=0.9, starts_within_1=0.6, segments=33)]
    csv_path, md_path = codecs.write(rows, tmp_path, "cmd")
    md = md_path.read_text()
    assert "| 160×120 | frames (no file) | — | 0.92, 1.01 | 96.00 | 92.00 | 0.950 | 1.8900 | 0.70 | 1 | 32 |" in md
    assert "| 160×120 | MJPEG | 444 | 0.87, 0.97 | 95.00 | 91.00 | 0.900 | 1.8300 | 0.60 | 1 | 33 |" in md
    assert "Written by OpenCV 5.1.0 (MJPEG). No H.264 or H.265 rows" in md and md.endswith(codecs.NOTES)
    assert csv_path.read_text().splitlines()[0] == ",".join(codecs.FIELDS)


def test_committed_codecs_report_is_made_from_its_csv(tmp_path):
    """results/codecs.md is what the report writer makes of results/codecs.csv, to the byte, with every
    encoder of the report on all six episodes at both picture sizes."""
    from selfimitate_jax.reproductions import codecs

    texts, ints = ("picture", "codec", "writer", "group"), ("starts_early", "segments", "actions")
    rows = read_rows_csv(RESULTS / "codecs.csv", texts, ints)
    n, m = len(codecs.CODECS), len(codecs.CODECS) - len(codecs.SMALL_ONLY)  # encoders at 160×120, at 640×480
    assert len(rows) == 6 * (n + m)
    firsts = [rows[i * (n + m)] for i in range(6)] + [rows[i * (n + m) + n] for i in range(6)]
    assert {(r["picture"], r["codec"]) for r in firsts} == {(p, "frames (no file)") for p in ("160×120", "640×480")}
    assert not any(r["picture"] == "640×480" and r["codec"] in codecs.SMALL_ONLY for r in rows)
    codecs.write(rows, tmp_path, "selfimitate reproduce codecs")
    assert (tmp_path / "codecs.md").read_text() == (RESULTS / "codecs.md").read_text()
    assert (tmp_path / "codecs.csv").read_text() == (RESULTS / "codecs.csv").read_text()


def test_an_ffmpeg_that_fails_is_an_error(tmp_path):
    """A program that exits at once with status 1 (``false``): the frames still being written meet a closed
    pipe, and the failure is raised, not a file taken for written."""
    import shutil

    from selfimitate_jax.reproductions import codecs

    false = shutil.which("false")
    if false is None:
        pytest.skip("no `false` program")
    frames = np.zeros((300, 48, 64), np.uint8)  # 0.9 MB, more than a pipe holds
    with pytest.raises(RuntimeError, match=r"ffmpeg failed on H\.264 CRF 18"):
        codecs.encode(frames, _codec("H.264 CRF 18"), tmp_path / "clip", ffmpeg=false)


@pytest.mark.lenient_promotion  # simulates the episode (MJX) when the cache is cold
def test_codecs_evaluate_scores_each_picture_and_file(monkeypatch):
    """The report's loop on a two-action episode at 160×120 and at 320×240 (rendered at that size): the
    lossless file scores as the frames at both sizes, the lossy one is written and read back whole."""
    from selfimitate_jax import sim
    from selfimitate_jax.reproductions import codecs

    ep = sim.simulate(sim.EpisodeSpec(("RAR90", "RAL90"), 4.0, "fluid", noise=0.01), progress=False)
    monkeypatch.setattr(sim, "simulate", lambda spec, progress=False: ep)
    chosen = [_codec(n) for n in ("frames (no file)", "FFV1 (lossless)", "MJPEG")]
    rows = codecs.evaluate(codecs=chosen, sizes=((160, 120), (320, 240)), speeds=(4.0,), groups=("fluid",),
                           progress=False)
    assert [(r["picture"], r["codec"]) for r in rows] == [(p, c[0]) for p in ("160×120", "320×240") for c in chosen]
    scored = ("acc_start", "acc_end", "f1", "segments", "still_median_grey", "still_p90_grey", "starts_within_1")
    for first in (0, 3):
        frames, lossless, jpeg = rows[first:first + 3]
        assert {k: lossless[k] for k in scored} == {k: frames[k] for k in scored}
        assert np.isnan(frames["kbit_s"]) and lossless["kbit_s"] > jpeg["kbit_s"] > 0
        assert frames["actions"] == 2 and frames["segments"] >= 1 and frames["still_median_grey"] > 0
    # four times the pixels with the same noise on each: 8×8 of them averaged into each of 40×30, half the noise
    assert 0.4 < rows[3]["still_median_grey"] / rows[0]["still_median_grey"] < 0.6
