"""Held-out files of a variable frame rate: the Table 3 episodes (and six shuffled held-out ones) as a
camera that drops frames and writes the others with their own times, as a phone does (no copies
padded in; the file's frames come unevenly in time), written by x264 and x265 and read back;
segmented as the frames come (what ``selfimitate segment`` did before it read the frames' times: at the
rate the file reports, near copies blended) and placed on the camera's clock, the missing frames blended
from the frames either side (:func:`selfimitate_jax.commands.segment.segment_on_clock`, what ``segment``
now does for a video).

Each episode is Table 3's (MJX, sensor noise σ = 0.01, seed 0, 30 fps, 160×120) or one of
results/repeated_frames.md's held-out six (seeds 21–26). The cameras: 10 % and 20 % of the frames dropped
at random (seeds 1 and 3, never the first: :func:`dropped`), and one that slows to 20 fps over the middle
third of the episode (every third frame there not taken, as a phone lengthens its exposure in low light).
The files are written by an ``ffmpeg`` (:func:`selfimitate_jax.reproductions.codecs.find_ffmpeg`; OpenCV
writes no variable frame rate) with the dropped frames left out and the others' times kept (x264 CRF 23
and x265 CRF 28, MP4), read with :func:`selfimitate_jax.frames.preprocess_video` (each frame's time as
OpenCV gives it) and segmented with the defaults. Scored as Table 3 in the camera's frames: each segment's
start and end in seconds (:func:`selfimitate_jax.rate.segment_times`, from the frames' times, in both
modes) at 30 fps; F1 within ±3 frames.

Writes results/variable_rate.csv (one row per episode, encoder, camera and mode) and
results/variable_rate.md.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np

from selfimitate_jax.reproductions.lossy_copies import episodes  # Table 3's six and six held out

NAME = "variable_rate"
HELP = ("Inc-KSFA on H.264 / H.265 files of a variable frame rate (a camera that drops frames and writes the "
        "rest with their own times): the frames as they come against placed on the camera's clock")

NOISE, SEED, MARGIN, FPS = 0.01, 0, 3, 30.0
#: (name, the share dropped at random or None for the camera that slows, the drop's seed)
PACES = (("10 % dropped (seed 1)", 0.1, 1), ("20 % dropped (seed 3)", 0.2, 3),
         ("20 fps over the middle third", None, 0))
#: codecs.CODECS' names of the encoders written
ENCODERS = ("H.264 CRF 23 (x264's default)", "H.265 CRF 28 (x265's default)")
MODES = ("as the frames come", "on the camera's clock")
FIELDS = ("set", "encoder", "writer", "pace", "mode", "group", "speed", "missing", "filled", "file_fps",
          "acc_start", "acc_end", "f1", "err_start", "err_end", "segments", "actions")


def dropped(num_frames: int, share: float | None, seed: int = 0) -> np.ndarray:
    """The frames a camera did not take, of ``num_frames`` at 30 fps: a random ``share`` of them (never
    the first); None: every third frame over the middle third (a camera slowed to 20 fps there)."""
    t = np.arange(int(num_frames))
    if share is None:
        third = len(t) // 3
        return t[third:2 * third][t[third:2 * third] % 3 == 2]
    drop = np.random.default_rng(seed).random(len(t)) < share
    drop[:1] = False
    return t[drop]


def write_vfr(frames: np.ndarray, drop, path: Path, codec: tuple, ffmpeg: str, fps: float = FPS) -> Path:
    """Grey uint8 ``frames`` ``(T, H, W)`` of a camera at ``fps`` as a file of a variable frame rate: the
    frames ``drop`` left out and every other frame at its own time (``ffmpeg``'s select filter on the
    frames' times, the times passed through), written by one of
    :data:`selfimitate_jax.reproductions.codecs.CODECS`' ffmpeg encoders to ``path`` (its suffix added).

    Raises:
      RuntimeError: ffmpeg fails.
    """
    _, writer, spec, suffix = codec
    if writer != "ffmpeg":
        raise RuntimeError(f"{codec[0]} is no ffmpeg encoder: a variable frame rate needs one")
    path = Path(path).with_suffix(suffix)
    drop = np.asarray(drop, np.int64)
    # one select per 40 frames (an expression of thousands of terms is too deep for ffmpeg's parser);
    # each frame's number from its time, which every select passes on unchanged
    parts = ["select='not(" + "+".join(f"eq(round(t*{fps:g})\\,{int(i)})" for i in drop[k:k + 40]) + ")'"
             for k in range(0, len(drop), 40)]
    script = path.with_suffix(".filter")
    script.write_text(",".join(parts) or "null")
    height, width = frames.shape[1:]
    cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "gray", "-s", f"{width}x{height}",
           "-r", f"{fps:g}", "-i", "-", "-/vf", str(script), "-fps_mode", "passthrough", *spec,
           "-pix_fmt", "yuv420p", str(path)]
    try:
        proc = subprocess.run(cmd, input=np.ascontiguousarray(frames, np.uint8).tobytes(), capture_output=True)
    finally:
        script.unlink()
    if proc.returncode:
        raise RuntimeError(f"ffmpeg failed on {codec[0]}: {proc.stderr.decode(errors='replace').strip()}")
    return path


def in_camera_frames(times: list[list[float]], fps: float = FPS) -> list[list[int]]:
    """Segments given in seconds (:func:`selfimitate_jax.rate.segment_times`) in the frames of a camera at
    ``fps``: a start at the frame of its time, an end at the frame before the one its end's time is."""
    return [[int(round(a * fps)), int(round(b * fps)) - 1] for a, b in times]


def evaluate(todo=None, paces=PACES, encoders=ENCODERS, ffmpeg: str | None = None, progress=True) -> list[dict]:
    """One row per episode of ``todo`` (:func:`episodes`), camera, encoder and mode.

    Raises:
      InputError: no ``ffmpeg``.
    """
    import tempfile

    from selfimitate_jax import frames as fr
    from selfimitate_jax import rate
    from selfimitate_jax.commands.segment import segment_at_rate, segment_on_clock
    from selfimitate_jax.errors import InputError
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.metrics import score_segments
    from selfimitate_jax.reproductions.codecs import CODECS, ffmpeg_version
    from selfimitate_jax.sim import simulate

    if ffmpeg is None:
        raise InputError("the variable-rate report needs an ffmpeg program to write its files (`$FFMPEG`, "
                         "`ffmpeg` on the PATH, or `pip install imageio-ffmpeg`); OpenCV writes no variable "
                         "frame rate")
    by_name = {c[0]: c for c in CODECS}
    writer = ffmpeg_version(ffmpeg)
    todo = episodes() if todo is None else todo
    rows = []
    with pbar(total=len(todo) * len(paces) * len(encoders), enabled=progress, desc="variable rate",
              unit="file") as bar, tempfile.TemporaryDirectory() as tmp:
        for which, spec in todo:
            ep = simulate(spec, progress=False)
            for pace, share, seed in paces:
                drop = dropped(len(ep.frames), share, seed)
                for name in encoders:
                    path = write_vfr(ep.frames, drop, Path(tmp) / "episode", by_name[name], ffmpeg)
                    stats: dict = {}
                    xs = fr.preprocess_video(path, stats=stats)
                    file_fps = fr.video_fps(path)
                    path.unlink()
                    if len(xs) != len(ep.frames) - len(drop):
                        raise RuntimeError(f"{name}: {len(xs)} frames read back of {len(ep.frames) - len(drop)}")
                    times = stats["times_ms"]
                    for mode in MODES:
                        if mode == MODES[0]:
                            res = segment_at_rate(xs, file_fps, progress=False, near_copies=True)
                            secs = rate.segment_times(times, res["segments"], 1000.0 / file_fps)
                            filled = 0
                        else:
                            res = segment_on_clock(xs, times, file_fps, progress=False, near_copies=True)
                            secs, filled = res["segment_times"], res["clock"]["filled"] + res["clock"]["held"]
                        sc = score_segments(in_camera_frames(secs), ep.starts, ep.ends, margin=MARGIN)
                        rows.append(dict(set=which, encoder=name, writer=writer, pace=pace, mode=mode,
                                         group=spec.group, speed=spec.speed, missing=len(drop), filled=filled,
                                         file_fps=file_fps, acc_start=sc.acc_start, acc_end=sc.acc_end,
                                         f1=sc.f1, err_start=sc.err_start, err_end=sc.err_end,
                                         segments=len(res["segments"]), actions=len(ep.starts)))
                    bar.update(1)
    return rows


def summary(rows: list[dict]) -> list[dict]:
    """Means over the episodes of each (set, encoder, camera, mode), with ``gain``: the score's change
    from the frames as they come, and ``gains``: how many of its episodes gain, and lose, more than 0.001."""
    from selfimitate_jax.reproductions._heldout import SCORED, gains_over, mean_by

    key = ("set", "encoder", "pace")
    return gains_over(rows, mean_by(rows, key + ("mode",), SCORED + ("missing", "filled", "file_fps")), MODES[0], key)


NOTES = """
## Notes

- **Why**: a phone, and a recorder that cannot keep up, writes the frames it took with their own times
  and leaves the others out: a variable frame rate. Read frame after frame, such a file's frames come
  unevenly in time: δ_t spans one frame period at one frame and two at the next, so ζ jumps where a
  frame is missing, and every count of the rule (the minimum duration, the join gap, the start lead) is
  a count of the frames that came, not a time. The file's reported rate is the mean (MP4: 27 fps with 10 %
  dropped at 30) or the nominal one (Matroska), and a Matroska file's frame count is its duration at
  the nominal rate, so `segment` also said decoding had stopped early.
- **The clock** (`rate.clock`): each frame's time as OpenCV gives it (`CAP_PROP_POS_MSEC`); the period is
  the mean of the intervals within a quarter of the single one (the median of those up to 1.5 times the
  10th-percentile interval, so that a camera that drops more than half its frames, whose median interval
  is two periods, is read at its own period), refined to the whole span over the periods it then spans,
  or 1000 / `--fps` where it is given. A frame's slot is the slot of the last frame that came on time
  plus the periods since, rounded (from the first frame, times rounded to whole milliseconds drift by a
  slot in an hour), and at least one after the frame before's. Where no slot is empty nothing changes: every constant-rate file (OpenCV's MJPEG, mp4v,
  FFV1 and VP8 writers, x264 and x265 through ffmpeg) reads as evenly spaced, as does a file without usable
  times (a raw H.264 stream: every time 0). Where slots are empty, the frames are placed on the clock,
  each empty slot of a gap of up to 7 blended from the frames either side as a held copy is (`rate.on_clock`),
  a longer gap (a stall) held as the frame before, the clock segmented at its own rate, and segments and
  decisions mapped back to the file's frames (`rate.from_clock`: a start at the first frame at or after its
  slot, an end at the last at or before). The JSON's `clock` says what was done, `segment_times` gives each
  segment in seconds, and one stderr line says it; `--native-rate` takes the frames as they come.
- **Scored in seconds** in both modes: a segment that ends where a frame is missing ends, in the
  file's frames, at the frame before the gap, while the next starts after it; read as frames of the
  camera, the one boundary becomes two, one frame apart, and F1 counts one as spurious. In seconds (the
  end when the frame after it comes) the boundary is one again.
- **What it gives** (the rows above): on Table 3's six every camera and encoder gains, +0.031 … +0.094
  (x264 CRF 23 +0.043 / +0.094 / +0.071 with 10 % / 20 % dropped / the camera that slows; x265 CRF 28
  +0.031 / +0.038 / +0.084). Held out, x264 gains +0.040 / +0.082 / +0.020; x265 +0.022 with 10 %
  dropped, but −0.018 with 20 % and −0.016 with the camera that slows, four of six episodes losing. The
  x265 CRF 28 files swing by up to ±0.1 an episode either way (x265 fragments slow episodes even with
  every frame: results/codecs.md, 40 and 41 segments at 1.0 rad/s), and where the clock loses there, in
  six of the eight episodes it adds segments (0.8 rad/s, 20 fps: 36 → 40). filled is one short of
  missing where the camera's last frame was dropped: past the file's last frame the clock has no slot.
- **Held out further**, by hand, after the report was made: eight of results/fresh_episodes.md's
  episodes (seeds 31, 34, … 52: other paces, pauses and noise levels), the same cameras and encoders.
  x264 CRF 23 +0.059 / +0.068 / +0.033 (10 % / 20 % dropped / the camera that slows; 7, 7 and 5 of the
  8 gaining), x265 CRF 28 +0.022 / +0.037 / +0.041 (6 of 8 gaining each).
- **What was in view**: the rule has no threshold chosen on a score (the gap it blends is the near
  copies' 7, `rate.NEAR_HOLD` − 1). Before it was built it was tried by hand on Table 3's six with 10 % and
  20 % dropped (x264 CRF 23, ffmpeg n9.0.2): as the frames come 1.7290 / 1.6999, on the clock 1.7723 /
  1.7934; scored in the file's frames, not in seconds, the clock's rows were 1.7393 / 1.7397, which is
  how the boundary split above was seen. The held-out six, x265 and the camera that slows were first
  run here.
- **Online**: `rate.ClockFrames(fps)` places a live camera's frames on its clock one at a time, as
  `rate.on_clock` does offline with that fps (a test checks the same frames). Without an fps,
  `rate.ClockFrames()` holds the first 30 frames back and measures the period on their intervals (a test
  checks the same frames as offline, where the period is measured over the whole stream, on the test
  file's times).
"""


def write(rows: list[dict], out: Path, command: str) -> list[Path]:
    from selfimitate_jax.io import write_rows_csv
    from selfimitate_jax.reproductions._heldout import rounded, write_encoded_report
    from selfimitate_jax.reproductions.codecs import written_by

    rows = rounded(rows)  # as the CSV holds them: the report is the same made from a run or from its CSV
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = write_rows_csv(out / "variable_rate.csv", rows, FIELDS), out / "variable_rate.md"
    lines = [
        "# Held-out files of a variable frame rate — Inc-KSFA on the frames as they come, and on the "
        "camera's clock (`segment`'s default for a video)",
        "",
        f"Command: `{command}`",
        "",
        "The Table 3 episodes (30 actions × 1.0 / 2.5 / 4.0 rad/s × fixed / fluid, sensor noise "
        f"σ = {NOISE}, seed {SEED}, 160×120, 30 fps) and results/repeated_frames.md's six shuffled held-out "
        "ones, as a camera that drops frames and writes the others with their own times (no copies in their "
        "place); read back as `selfimitate segment` reads a video and segmented with the defaults. **as the "
        "frames come**: at the rate the file reports, near copies blended (`segment` before it read the "
        "frames' times). **on the camera's clock**: the frames placed at their times and the missing ones "
        "blended (`segment_on_clock`). Scored as Table 3 in the camera's frames, from each segment's times; "
        f"F1 within ±{MARGIN} frames. missing: frames the camera did not take, per episode; filled: those "
        "the clock blended; file fps: the rate the file reports; gain: the score's change from the frames as "
        "they come (episodes gaining, losing more than 0.001). "
        + written_by([dict(r, codec=r["encoder"]) for r in rows]),
        "",
        "| episodes | encoder | camera | mode | missing | filled | file fps | start % | end % | F1@±3 | score | "
        "gain | episodes +/− | segments (true 30 each) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary(rows):
        lines.append(f"| {s['set']} | {s['encoder']} | {s['pace']} | {s['mode']} | {s['missing']:.0f} | "
                     f"{s['filled']:.0f} | {s['file_fps']:.2f} | {s['acc_start']:.2f} | {s['acc_end']:.2f} | "
                     f"{s['f1']:.3f} | {s['score']:.4f} | {s['gain']:+.4f} | {s['gains'][0]} / {s['gains'][1]} | "
                     f"{', '.join(map(str, s['segments']))} |")
    write_encoded_report(md_path, lines, rows, NOTES)
    return [csv_path, md_path]


def read_rows(path: Path) -> list[dict]:
    """The rows of a variable_rate CSV, typed as :func:`evaluate` makes them."""
    from selfimitate_jax.reproductions._heldout import read_encoded_rows

    return read_encoded_rows(path, ("missing", "filled"))


def run(args) -> list[Path]:
    import sys

    from selfimitate_jax.reproductions._heldout import run_encoded

    return run_encoded(args, sys.modules[__name__])
