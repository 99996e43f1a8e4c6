"""Held-out lossy files with copies in them: the Table 3 episodes (and six shuffled held-out ones) as a
recorder that drops frames and pads them with the frame before, or as a camera slower than its file,
written by H.264 / H.265 (and mp4v) encoders and read back; segmented with the exact copies handled as
``selfimitate segment`` handled them before (:func:`selfimitate_jax.rate.find_repeats`), and with the near
copies blended as well (:func:`selfimitate_jax.rate.fill_near`, what ``segment`` now does for a video).

A lossy encoder re-codes the copy it is given, so a padded frame reads back as a near copy, not an exact
one, and the exact-copy path does not see it. Each episode is Table 3's (MJX, sensor noise σ = 0.01,
seed 0, 30 fps, 160×120) or one of results/repeated_frames.md's held-out six (seeds 21–26); the frames
shown are :func:`selfimitate_jax.reproductions.repeated_frames.shown`'s: every frame its own (the control:
what results/codecs.md measures), 10 % and 20 % of the frames dropped (seeds 1 and 3), and a 10 fps camera
(each picture three times). The encoders: x264 CRF 23 and 28 and x265 CRF 28 through an ``ffmpeg``
(:func:`selfimitate_jax.reproductions.codecs.find_ffmpeg`; without one those rows are left out, and the
report says so) and OpenCV's mp4v (``simulate --preview``'s writer). Each file is read with
:func:`selfimitate_jax.frames.preprocess_video` and segmented with
:func:`selfimitate_jax.commands.segment.segment_at_rate` and the defaults, ``near_copies`` off and on;
scored as Table 3, F1 within ±3 frames.

Writes results/lossy_copies.csv (one row per episode, encoder, pace and mode) and results/lossy_copies.md.
"""

from __future__ import annotations

from pathlib import Path


NAME = "lossy_copies"
HELP = ("Inc-KSFA on H.264 / H.265 / mp4v files of cameras that drop frames or run slower than the file: "
        "the encoder's near copies blended or not")

NOISE, SEED, MARGIN, FPS = 0.01, 0, 3, 30.0
#: (name, pictures per second or None for dropped frames, the share dropped, the drop's seed), as
#: repeated_frames.shown takes them
PACES = (("every frame its own", 30.0, 0.0, 0), ("10 % dropped (seed 1)", None, 0.1, 1),
         ("20 % dropped (seed 3)", None, 0.2, 3), ("10 fps camera", 10.0, 0.0, 0))
#: codecs.CODECS' names of the encoders written
ENCODERS = ("H.264 CRF 23 (x264's default)", "H.264 CRF 28", "H.265 CRF 28 (x265's default)",
            "MPEG-4 Part 2 (mp4v)")
#: (mode, segment_at_rate's near_copies)
MODES = (("exact copies", False), ("near copies blended", True))
FIELDS = ("set", "encoder", "writer", "pace", "mode", "group", "speed", "near", "filled", "acc_start", "acc_end",
          "f1", "err_start", "err_end", "segments", "actions")


def episodes(heldout=True, speeds=(1.0, 2.5, 4.0), groups=("fixed", "fluid")) -> list[tuple[str, object]]:
    """``(set, EpisodeSpec)``: Table 3's six (``groups`` × ``speeds``), then, with ``heldout``,
    results/repeated_frames.md's held-out six."""
    from selfimitate_jax.reproductions.repeated_frames import HELDOUT
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec

    todo = [("Table 3", EpisodeSpec(ACTION_LABELS, s, g, noise=NOISE, seed=SEED)) for g in groups for s in speeds]
    return todo + [("held out", EpisodeSpec(ACTION_LABELS, shuffle=True, **h)) for h in (HELDOUT if heldout else ())]


def evaluate(todo=None, paces=PACES, encoders=ENCODERS, ffmpeg: str | None = None, progress=True) -> list[dict]:
    """One row per episode of ``todo`` (:func:`episodes`), pace, encoder and mode; the ffmpeg encoders
    only with ``ffmpeg``."""
    import tempfile

    import cv2

    from selfimitate_jax import frames as fr
    from selfimitate_jax.commands.segment import segment_at_rate
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.metrics import score_segments
    from selfimitate_jax.reproductions.codecs import CODECS, encode, ffmpeg_version
    from selfimitate_jax.reproductions.repeated_frames import shown
    from selfimitate_jax.sim import simulate

    by_name = {c[0]: c for c in CODECS}
    codecs = [by_name[e] for e in encoders if by_name[e][1] != "ffmpeg" or ffmpeg is not None]
    writers = {"opencv": f"OpenCV {cv2.__version__}", "ffmpeg": ffmpeg_version(ffmpeg) if ffmpeg else ""}
    todo = episodes() if todo is None else todo
    rows = []
    with pbar(total=len(todo) * len(paces) * len(codecs), enabled=progress, desc="lossy copies",
              unit="file") as bar, tempfile.TemporaryDirectory() as tmp:
        for which, spec in todo:
            ep = simulate(spec, progress=False)
            for pace, pics, dropped, seed in paces:
                frames = ep.frames[shown(len(ep.frames), pics, seed=seed, dropped=dropped)]
                for codec in codecs:
                    path = encode(frames, codec, Path(tmp) / "episode", FPS, ffmpeg)
                    xs = fr.preprocess_video(path)
                    path.unlink()
                    if len(xs) != len(frames):
                        raise RuntimeError(f"{codec[0]}: {len(xs)} frames read back of {len(frames)}")
                    for mode, near in MODES:
                        res = segment_at_rate(xs, FPS, progress=False, near_copies=near)
                        sc = score_segments(res["segments"], ep.starts, ep.ends, margin=MARGIN)
                        rep = res["repeats"]
                        rows.append(dict(set=which, encoder=codec[0], writer=writers[codec[1]], pace=pace,
                                         mode=mode, group=spec.group, speed=spec.speed, near=rep["near"],
                                         filled=rep["filled"], acc_start=sc.acc_start, acc_end=sc.acc_end,
                                         f1=sc.f1, err_start=sc.err_start, err_end=sc.err_end,
                                         segments=len(res["segments"]), actions=len(ep.starts)))
                    bar.update(1)
    return rows


def summary(rows: list[dict]) -> list[dict]:
    """Means over the episodes of each (set, encoder, pace, mode), with ``gain``: the score's change
    from the exact-copies row, and ``gains``: how many of its episodes gain, and lose, more than 0.001."""
    from selfimitate_jax.reproductions._heldout import SCORED, gains_over, mean_by

    key = ("set", "encoder", "pace")
    return gains_over(rows, mean_by(rows, key + ("mode",), SCORED + ("near", "filled")), MODES[0][0], key)


NOTES = """
## Notes

- **Why**: a recorder that drops frames pads them with the frame before, and a camera slower than its
  file repeats each picture. Where the file keeps a copy exact, `segment` finds and blends it
  (results/repeated_frames.md); a lossy encoder codes the copy again, and it reads back a little unlike
  its picture. Of these twelve episodes' 2,064 padded frames (10 % dropped), x264 CRF 23 gives back 18
  exact, CRF 28 207, x265 CRF 28 673 (by hand, ffmpeg 5.1.9). δ_t then spans one picture's change at one
  frame and two at the next, and ζ dips in the middle of an action.
- **The rule** (`rate.find_near_copies`): frame t nearly repeats the picture a before it where each
  step into it (the mean absolute difference from the frame before, on the 40×30 frames) is under a
  ninth of the jump out of the run to the next picture b (`rate.NEAR_STEP`), where that jump and the step
  into a both exceed 3 times the stream's median step (`rate.NEAR_MOVING`: the scene moves on both
  sides), and the run is at most 8 frames (`rate.NEAR_HOLD`). Each such copy is blended from a and b as
  an exact one (`rate.fill_near`: the j-th of L − 1 is (1 − j/L)·a + (j/L)·b). `segment` does it for a
  video file (the JSON's `repeats["near"]` counts the frames, and one stderr line says so); an .npz's
  frames, which no encoder re-coded, keep their copies exact, and `--native-rate` keeps every frame as it
  is. Library calls (`segment_at_rate`, `segment_frames`) take `near_copies=True`.
- **How the thresholds were set**: from the copies' statistics, with the frames known to be padded,
  before any score. On the x264 CRF 23 / 28, x265 CRF 28 files and renders of these twelve episodes with
  10 % dropped, a padded frame in motion has r = step in / (step in + step out) with a median of 0.02 –
  0.04, a fresh frame in motion 0.49 (its 5th percentile 0.23 – 0.32): r < 0.1 is a step under a ninth.
  Without the step into a, the still frame before each onset reads as a copy: on the same files 8 to 80
  times as many frames not padded were flagged (154 – 712 against 2 – 88), so the rule keeps it. The
  flags, by hand: of the padded frames x264 CRF 23 15 %, CRF 28 28 %, x265 20 % (most padded frames are
  in still stretches, where a copy changes nothing), against 2 / 88 / 60 frames not padded; on a noisy
  camera's frames (sensor noise on every value) none without drops and 3 / 7 (padded ones) with 10 % /
  20 % dropped; on renders without noise at 30 fps 6 in the twelve episodes.
- **What it gives** (the rows above): every frame its own, nothing to speak of (x264 CRF 28 and x265
  blend 2 – 8 frames an episode, ±0.001). With 10 % dropped, +0.010 … +0.021 on Table 3's six and
  +0.006 … +0.014 held out (x264 and x265); with 20 %, +0.031 … +0.071 and +0.035 … +0.049. A 10 fps
  camera's copies read back near, not exact, so the exact path segmented its file frame by frame, as
  `--native-rate` does, and every action fell apart (0.79 – 1.00); blended, 1.50 – 1.71, every episode
  gaining. mp4v keeps much of the noise and few of its padded frames read as near copies (−0.009 and
  −0.0003 at 10 %, +0.010 and +0.016 at 20 %), but its 10 fps camera's copies do (0.82 → 1.71 and
  0.78 → 1.69).
- **Held out further**, by hand, after the rule was built: eight of results/fresh_episodes.md's
  episodes (seeds 31, 34, … 52: other paces, pauses and noise levels) through ffmpeg n9.0.2's x264 CRF
  23 and x265 CRF 28. With 10 % dropped +0.008 (4 episodes gain, 3 lose) and −0.001 (3 gain, 5 lose):
  at 10 % the blend is about even there; with 20 % +0.044 (7 / 0) and +0.053 (7 / 1); a 10 fps camera
  0.83 → 1.48 and 0.92 → 1.61, all eight gaining.
- **What it leaves**, by hand: blending every padded frame, with the frames known to be padded (an
  oracle), scores 1.7786 / 1.7460 with x264 CRF 23 at 10 % (Table 3's six / held out), against 1.7575 /
  1.7317 with the rule, 1.7366 / 1.7189 without, and 1.7976 / 1.7614 with no frame dropped: the rule
  takes half of what a blend could. The rest are copies with the scene still on one side (at an onset
  or an end), which the rule leaves, and what the encoder itself changed.
- **Where it holds back**: the median step is the stream's stillness only where the scene is still more
  often than it moves; in a stream that moves all the time no step exceeds 3 times the median and
  nothing is blended. A copy at a motion's onset or end (the scene still on one side) is left as it is,
  as are runs of more than 7 copies.
- **Not online**: `rate.HeldFrames` (the live segmenter's filler) holds exact copies of a live camera
  only; a near copy needs the step after it, and is fed as it is.
- results/codecs.md and results/flicker.md segment their files as before (`near_copies` off): their
  rows are the exact-copy path's. Every frame its own, the near-copy blend moves their x264 and x265
  files by little (the first rows of each encoder here).
- Made on the host without AVX-512 with Debian's ffmpeg 5.1.9; results/codecs.md was made on the
  AVX-512 host with ffmpeg n9.0.2, so its rows of the same files differ (x264 CRF 23 at 160×120: 1.7913
  there, 1.7976 here).
"""


def write(rows: list[dict], out: Path, command: str) -> list[Path]:
    from selfimitate_jax.io import write_rows_csv
    from selfimitate_jax.reproductions._heldout import rounded, write_encoded_report
    from selfimitate_jax.reproductions.codecs import written_by

    rows = rounded(rows)  # as the CSV holds them: the report is the same made from a run or from its CSV
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = write_rows_csv(out / "lossy_copies.csv", rows, FIELDS), out / "lossy_copies.md"
    lines = [
        "# Held-out lossy files with copies — Inc-KSFA with the exact copies handled, and with the encoder's "
        "near copies blended (`segment`'s default for a video)",
        "",
        f"Command: `{command}`",
        "",
        "The Table 3 episodes (30 actions × 1.0 / 2.5 / 4.0 rad/s × fixed / fluid, sensor noise "
        f"σ = {NOISE}, seed {SEED}, 160×120, 30 fps) and results/repeated_frames.md's six shuffled held-out "
        "ones, as a recorder that pads the frames it dropped with the frame before, or as a 10 fps camera "
        "in a 30 fps file; written by each encoder, read back as `selfimitate segment` reads a video and "
        "segmented with the defaults. **exact copies**: the copies the file keeps exact handled as before "
        "(`rate.find_repeats`: blended in a live or a slow picture). **near copies blended**: also each "
        "frame that nearly repeats the picture before it while the scene moves on both sides "
        "(`rate.fill_near`). Scored as Table 3 in the file's frames; F1 within "
        f"±{MARGIN} frames. near / filled: frames blended as near / exact copies, per episode; gain: the "
        "score's change from exact copies (episodes gaining, losing more than 0.001). "
        + written_by([dict(r, codec=r["encoder"]) for r in rows]),
        "",
        "| episodes | encoder | camera | mode | near | filled | start % | end % | F1@±3 | score | gain | "
        "episodes +/− | segments (true 30 each) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary(rows):
        lines.append(f"| {s['set']} | {s['encoder']} | {s['pace']} | {s['mode']} | {s['near']:.0f} | "
                     f"{s['filled']:.0f} | {s['acc_start']:.2f} | {s['acc_end']:.2f} | {s['f1']:.3f} | "
                     f"{s['score']:.4f} | {s['gain']:+.4f} | {s['gains'][0]} / {s['gains'][1]} | "
                     f"{', '.join(map(str, s['segments']))} |")
    write_encoded_report(md_path, lines, rows, NOTES)
    return [csv_path, md_path]


def read_rows(path: Path) -> list[dict]:
    """The rows of a lossy_copies CSV, typed as :func:`evaluate` makes them."""
    from selfimitate_jax.reproductions._heldout import read_encoded_rows

    return read_encoded_rows(path, ("near", "filled"))


def run(args) -> list[Path]:
    import sys

    from selfimitate_jax.reproductions._heldout import run_encoded

    return run_encoded(args, sys.modules[__name__])
