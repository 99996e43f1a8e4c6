"""Brightness flicker: the gain normaliser (frames.normalize_gain, segment --deflicker), its report and
warning, and the flicker report (reproductions.flicker)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from selfimitate_jax import frames as fr
from selfimitate_jax.cli import main

cv2 = pytest.importorskip("cv2")


def _room(rng, num=150, flicker=None):
    """A textured wall (grey levels 0.2–0.8 in 8-pixel cells) with a bright block sliding across its
    lower half from frame 20 to 59 and back from 90 to 129 (the demonstrator: 6 % of the picture),
    each frame multiplied by ``flicker[t]`` (None: steady light) before sensor noise of 0.004. Returns
    uint8 frames (T, 120, 160), the gains and the (starts, ends)."""
    cells = rng.uniform(0.2, 0.8, size=(16, 21))
    wall = np.kron(cells, np.ones((8, 8)))[:120, :160]
    g = np.ones(num) if flicker is None else np.asarray(flicker, np.float64)
    x = np.concatenate([np.full(20, 20.0), np.linspace(20, 120, 40), np.full(30, 120.0),
                        np.linspace(120, 20, 40), np.full(num - 130, 20.0)])
    frames = np.empty((num, 120, 160), np.float32)
    for t in range(num):
        scene = wall.copy()
        scene[70:100, int(x[t]):int(x[t]) + 20] = 0.9
        frames[t] = scene * g[t]
    frames += rng.normal(0, 0.004, frames.shape).astype(np.float32)
    u8 = np.clip(np.rint(frames * 255), 0, 255).astype(np.uint8)
    return u8, g, (np.array([20, 90]), np.array([59, 129]))


def _flicker(num, rng):
    t = np.arange(num) / 30.0
    return 1.0 + 0.02 * rng.standard_normal(num) + 0.03 * np.sin(2 * np.pi * 10 * t)


def test_normalize_gain_finds_the_gain_and_not_the_demonstrator():
    rng = np.random.default_rng(0)
    g = _flicker(150, rng)
    u8, g, _ = _room(np.random.default_rng(1), flicker=g)
    steady, _, _ = _room(np.random.default_rng(1))
    xs = fr.preprocess(u8)
    out, gains, state = fr.normalize_gain(xs)
    assert state.reference_frame == 0 and state.num_frames == 150 and state.num_unreferenced == 0
    assert state.num_dark == 0 and np.isfinite(gains).all()
    # against the first frame's light; the block's motion (frames 20-59, 90-129) does not move it
    np.testing.assert_allclose(gains, g / g[0], rtol=2e-3)
    # the reference by the definition: the median over the first frame's mid-grey pixels of x_t / x_0
    use = (xs[0] >= fr.GAIN_LO) & (xs[0] <= fr.GAIN_HI)
    np.testing.assert_allclose(gains, np.median(xs[:, use] / xs[0, use], axis=1), rtol=1e-6)
    np.testing.assert_allclose(out, np.clip(xs / gains[:, None], 0, 1), rtol=1e-6)
    # normalised, the flickering frames are the steady ones (up to the first frame's own gain and noise)
    flat = fr.preprocess(steady) * g[0]
    assert np.abs(out - flat).max() < 0.01 < np.abs(xs - flat).max()
    # steady light: the gains stay at 1 within the noise
    _, g1, _ = fr.normalize_gain(fr.preprocess(steady))
    assert np.abs(g1 - 1).max() < 1e-3


def test_normalize_gain_counts_what_it_leaves_and_carries_across_chunks():
    u8, _, _ = _room(np.random.default_rng(2), flicker=_flicker(150, np.random.default_rng(3)))
    u8[:7] = 0          # the camera opening: no reference yet
    u8[80] = 3          # the light off for a frame
    xs = fr.preprocess(u8)
    whole, gw, sw = fr.normalize_gain(xs)
    assert sw.reference_frame == 7 and sw.num_unreferenced == 7 and sw.num_dark == 1
    assert np.isnan(gw[:7]).all() and np.isnan(gw[80]) and np.isfinite(np.delete(gw, [*range(7), 80])).all()
    np.testing.assert_array_equal(whole[:7], xs[:7])
    np.testing.assert_array_equal(whole[80], xs[80])
    for size in (1, 4):  # frame by frame (the live loop of segmenter's docstring), and in chunks
        st, parts, gains = None, [], []
        for i in range(0, 150, size):  # with 4, the reference is found in the second chunk
            o, g, st = fr.normalize_gain(xs[i:i + size], st)
            parts.append(o)
            gains.append(g)
        np.testing.assert_array_equal(np.concatenate(parts), whole)
        np.testing.assert_array_equal(np.concatenate(gains), gw)
        assert (st.num_frames, st.num_unreferenced, st.num_dark, st.reference_frame) == (150, 7, 1, 7)
    rep = fr.gain_report(gw, sw, True)
    assert rep["frames"] == 150 and rep["dark"] == 1 and rep["unreferenced"] == 7 and rep["normalised"]
    assert rep["gain"][:7] == [None] * 7 and rep["gain"][80] is None and len(rep["gain"]) == 150
    steps = fr.gain_steps(gw)
    assert rep["median_step"] == pytest.approx(float(np.nanmedian(steps)))
    assert rep["max_step"] == pytest.approx(float(np.nanmax(steps)))
    assert rep["range"] == pytest.approx(np.nanmax(gw) / np.nanmin(gw) - 1)
    # a stream that never shows enough mid-grey: every frame left as it is, and counted
    o, g, s = fr.normalize_gain(np.zeros((5, 1200), np.float32))
    assert s.reference_frame == -1 and s.num_unreferenced == 5 and np.isnan(g).all() and not o.any()
    assert fr.gain_report(g, s, True)["median_step"] is None


def test_segment_deflicker_flag(tmp_path, capsys, write_video, small_video_chunks):
    from selfimitate_jax.commands.segment import segment_frames

    u8, _, (starts, ends) = _room(np.random.default_rng(4), flicker=_flicker(150, np.random.default_rng(5)))
    steady, _, _ = _room(np.random.default_rng(4))
    path = tmp_path / "flicker.npz"
    np.savez(path, frames=u8, starts=starts, ends=ends)
    out = tmp_path / "seg.json"

    assert main(["segment", str(path), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning: the picture's brightness changes by a median" in err and "--deflicker" in err
    off = json.loads(out.read_text())
    assert off["settings"]["deflicker"] is False and off["brightness"]["normalised"] is False
    assert off["brightness"]["median_step"] > fr.FLICKER_STEP and len(off["brightness"]["gain"]) == 150

    assert main(["segment", str(path), "--deflicker", "--out", str(out)]) == 0
    assert "brightness" not in capsys.readouterr().err
    on = json.loads(out.read_text())
    assert on["settings"]["deflicker"] is True and "--deflicker" in on["settings"]["given"]
    assert on["brightness"]["normalised"] is True
    assert on["brightness"]["gain"] == off["brightness"]["gain"]  # measured the same either way
    lib = segment_frames(u8, deflicker=True, progress=False)
    assert on["segments"] == lib["segments"]
    np.testing.assert_allclose(on["zeta"], lib["zeta"], rtol=1e-6)
    # what the flag is for: the flickering room segments as the steady one does, and not without it
    still = segment_frames(steady, progress=False)
    assert lib["segments"] == still["segments"] and len(still["segments"]) == 2
    assert off["segments"] != still["segments"]
    assert off["metrics"]["f1"] < on["metrics"]["f1"] == still_f1(still, starts, ends)

    np.savez(tmp_path / "steady.npz", frames=steady, starts=starts, ends=ends)
    assert main(["segment", str(tmp_path / "steady.npz"), "--out", str(out)]) == 0
    assert "brightness" not in capsys.readouterr().err  # steady light: no warning

    # a video, read in chunks: the normaliser's reference carries across them
    video = tmp_path / "flicker.avi"
    write_video(video, u8)
    decoded = fr.read_video(video)
    stats: dict = {}
    np.testing.assert_array_equal(fr.preprocess_video(video, deflicker=True, stats=stats),
                                  fr.preprocess(decoded, deflicker=True))
    assert stats["brightness"]["frames"] == 150 and stats["brightness"]["normalised"]

    stream = tmp_path / "s.csv"
    np.savetxt(stream, np.random.default_rng(0).normal(size=(50, 3)), delimiter=",")
    out.unlink()
    assert main(["segment", str(stream), "--deflicker", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--deflicker applies to frame inputs" in err and "\n" not in err and not out.exists()


def still_f1(res, starts, ends):
    from selfimitate_jax.metrics import score_segments

    return score_segments(res["segments"], starts, ends, margin=3).f1


def test_segment_warns_of_a_light_switched_on(tmp_path, capsys):
    step = np.where(np.arange(150) >= 75, 1.1, 1.0)  # in the pause between the two motions
    u8, _, (starts, ends) = _room(np.random.default_rng(7), flicker=step)
    path = tmp_path / "lamp.npz"
    np.savez(path, frames=u8, starts=starts, ends=ends)
    out = tmp_path / "seg.json"
    assert main(["segment", str(path), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning: the picture's brightness changes by a median" in err and "by 10 % over the stream" in err
    light = json.loads(out.read_text())["brightness"]
    assert light["median_step"] < fr.FLICKER_STEP < fr.FLICKER_RANGE < light["range"]


def test_segment_warns_of_frames_left_unnormalised(tmp_path, capsys):
    u8, _, (starts, ends) = _room(np.random.default_rng(6))
    u8[60] = 0
    path = tmp_path / "dark.npz"
    np.savez(path, frames=u8, starts=starts, ends=ends)
    out = tmp_path / "seg.json"
    assert main(["segment", str(path), "--deflicker", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning: 1 of 150 frames kept their brightness (0 before the first frame" in err
    assert "1 nearly black" in err
    assert json.loads(out.read_text())["brightness"]["dark"] == 1


def test_flicker_conditions_and_report(tmp_path):
    from selfimitate_jax.reproductions import flicker

    n = 300
    assert (flicker.gains("steady", 0.0, n) == 1).all()
    noise = flicker.gains("noise", 0.005, 3000)
    assert noise.std() == pytest.approx(0.005, rel=0.05) and noise.mean() == pytest.approx(1, abs=1e-3)
    beat = flicker.gains("beat", 0.03, n)
    # sampled at 30 fps a 10 Hz sine repeats every 3 frames: 0, +sin 120°, -sin 120° of its amplitude
    np.testing.assert_allclose(beat[:6] - 1, 0.03 * np.sqrt(3) / 2 * np.array([0, 1, -1, 0, 1, -1]), atol=1e-12)
    spec = np.abs(np.fft.rfft(beat - 1))
    assert np.fft.rfftfreq(n, 1 / 30)[spec.argmax()] == pytest.approx(10.0)
    step = flicker.gains("step", 0.2, n)
    assert (step[:150] == 1).all() and (step[150:] == pytest.approx(1.2))
    with pytest.raises(ValueError, match="unknown condition"):
        flicker.gains("strobe", 1.0, n)
    frames = np.full((4, 2, 2), 100, np.uint8)
    lit = flicker.apply(frames, "step_offset", 0.2)
    assert lit.dtype == np.float32 and lit[0, 0, 0] == 100 and lit[3, 0, 0] == pytest.approx(132.0)

    base = dict(codec="raw", condition="10 Hz beat 3 %", group="fixed", speed=2.5, err_start=1.0, err_end=2.0,
                actions=30, frames=1000, median_step_pct=3.0, max_step_pct=6.0, gain_range_pct=6.1)
    rows = [dict(base, deflicker=False, acc_start=13.0, acc_end=14.0, f1=0.2, segments=15, gain_error_pct=0.03),
            dict(base, deflicker=True, acc_start=93.0, acc_end=91.0, f1=0.85, segments=32, gain_error_pct=0.03)]
    rows.append(dict(rows[1], codec="mp4v", acc_start=90.0, acc_end=90.0, f1=0.8, segments=33))
    csv_path, md_path = flicker.write(rows, tmp_path, "selfimitate reproduce flicker")
    text = md_path.read_text()
    assert "| mp4v | 10 Hz beat 3 % | on | 90.00 | 90.00 | 0.800 | 1.7000 | 1.7700 | 33 |" in text
    assert "| 10 Hz beat 3 % | off | 13.00 | 14.00 | 0.200 | 0.3350 | 3.000 | 6.10 | – | 15 |" in text
    assert "| 10 Hz beat 3 % | on | 93.00 | 91.00 | 0.850 | 1.7700 | 3.000 | 6.10 | 0.030 | 32 |" in text
    assert csv_path.read_text().splitlines()[0] == ",".join(flicker.FIELDS)


def test_committed_flicker_report_is_made_from_its_csv(tmp_path):
    """results/flicker.md is what the report writer makes of results/flicker.csv, to the byte."""
    from pathlib import Path

    from selfimitate_jax.io import read_rows_csv
    from selfimitate_jax.reproductions import flicker

    results = Path(__file__).resolve().parents[1] / "results"
    ints, texts = ("segments", "actions", "frames"), ("codec", "condition", "group")
    rows = [{**r, "deflicker": r["deflicker"] == "True"}
            for r in read_rows_csv(results / "flicker.csv", texts + ("deflicker",), ints)]
    codec = 2 * 2 * len(flicker.CODEC_SPEEDS) * len(flicker.CODEC_CONDITIONS)
    assert len(rows) == 2 * 6 * len(flicker.CONDITIONS) + codec and sum(r["codec"] == "mp4v" for r in rows) == codec
    flicker.write(rows, tmp_path, "selfimitate reproduce flicker")
    assert (tmp_path / "flicker.md").read_text() == (results / "flicker.md").read_text()
    assert (tmp_path / "flicker.csv").read_text() == (results / "flicker.csv").read_text()
