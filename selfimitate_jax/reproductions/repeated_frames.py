"""Held-out slow cameras and dropped frames: the Table 3 episodes as a camera slower than its 30 fps file
records them, each picture repeated until the next (a 10 fps webcam saved at 30 fps: every picture three
times), or as a recorder that pads the frames it dropped; segmented frame by frame (native), one frame
of each picture at the picture's rate (as a picture without noise is), and as ``selfimitate segment``
does by default: each held copy blended from the pictures either side (:func:`selfimitate_jax.rate.fill_held`).

Each episode is Table 3's (MJX, sensor noise σ = 0.01, seed 0, on every 30 fps frame); a camera at
30 / k fps shows the frame it took until it takes the next, so its file repeats that frame with its noise.
The paces: runs of 2 (15 fps), 2 and 3 (12 fps), 3 (10 fps), 4 (7.5 fps), and a 30 fps file missing 10 %
of its frames at random, each replaced by the frame before (a recorder padding frames it dropped; seed 0).
Held out: six shuffled episodes no other report uses (seeds 21–26: other paces, pauses and a noisier
camera), at 15, 10 and 7.5 fps and with 10 % (seed 1) and 20 % (seed 3) of the frames dropped. Scored
as Table 3 in the file's frames, F1 within ±3 frames (±0.1 s).

Writes results/repeated_frames.csv (one row per episode set, pace, mode and episode) and
results/repeated_frames.md.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

NAME = "repeated_frames"
HELP = ("Inc-KSFA on cameras slower than their 30 fps file and on dropped frames: every frame, one per "
        "picture, and the held copies blended")

#: (name, pictures per second or None for dropped frames, the share dropped, the drop's seed)
PACES = (("every frame its own (Table 3)", 30.0, 0.0, 0), ("15 fps: runs of 2", 15.0, 0.0, 0),
         ("12 fps: runs of 2, 3", 12.0, 0.0, 0), ("10 fps: runs of 3", 10.0, 0.0, 0),
         ("7.5 fps: runs of 4", 7.5, 0.0, 0), ("30 fps, 10 % dropped", None, 0.1, 0))
#: The held-out set's paces.
HELDOUT_PACES = (("15 fps: runs of 2", 15.0, 0.0, 0), ("10 fps: runs of 3", 10.0, 0.0, 0),
                 ("7.5 fps: runs of 4", 7.5, 0.0, 0), ("30 fps, 10 % dropped (seed 1)", None, 0.1, 1),
                 ("30 fps, 20 % dropped (seed 3)", None, 0.2, 3))
#: The held-out episodes: shuffled, of these peak joint speeds (rad/s), pauses (s) and sensor noise.
HELDOUT = (dict(speed=1.0, speed_max=3.0, group="fixed", noise=0.01, seed=21),
           dict(speed=1.0, speed_max=3.0, group="fluid", noise=0.01, seed=22),
           dict(speed=2.0, speed_max=4.0, group="fixed", noise=0.01, seed=23, pause=0.5, pause_max=1.5),
           dict(speed=1.5, speed_max=2.5, group="fluid", noise=0.012, seed=24),
           dict(speed=0.8, speed_max=1.6, group="fixed", noise=0.01, seed=25),
           dict(speed=3.0, speed_max=4.5, group="fluid", noise=0.01, seed=26))
MODES = ("native", "one per picture", "default")
NOISE, SEED, MARGIN, DROPPED = 0.01, 0, 3, 0.1
FIELDS = ("set", "pace", "mode", "group", "speed", "every", "kept", "filled", "acc_start", "acc_end", "f1",
          "err_start", "err_end", "segments", "actions")


def shown(num_frames: int, pictures_fps: float | None, fps: float = 30.0, seed: int = SEED,
          dropped: float = DROPPED) -> np.ndarray:
    """``(num_frames,)`` the frame each frame of a ``fps`` file shows: that of the last picture a camera
    at ``pictures_fps`` took (frame k · fps / pictures_fps, k = 0, 1, ...); None: every frame its own but a
    random ``dropped`` share of them (never the first), each replaced by the frame before."""
    t = np.arange(int(num_frames))
    if pictures_fps is None:
        drop = np.random.default_rng(seed).random(len(t)) < dropped
        drop[:1] = False
        return np.maximum.accumulate(np.where(drop, 0, t))
    step = fps / float(pictures_fps)
    first = np.ceil(np.arange(np.ceil(len(t) / step) + 1) * step - 1e-9).astype(np.int64)  # picture k's frame
    return first[np.searchsorted(first, t, side="right") - 1]


def evaluate(paces=PACES, speeds=(1.0, 2.5, 4.0), groups=("fixed", "fluid"), heldout=HELDOUT,
             heldout_paces=HELDOUT_PACES, progress=True) -> list[dict]:
    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.metrics import score_segments
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, simulate

    todo = [("Table 3", EpisodeSpec(ACTION_LABELS, s, g, noise=NOISE, seed=SEED), paces)
            for g in groups for s in speeds]
    todo += [("held out", EpisodeSpec(ACTION_LABELS, shuffle=True, **h), heldout_paces) for h in heldout]
    rows = []
    with pbar(total=sum(len(p) for *_, p in todo), enabled=progress, desc="slow cameras", unit="file") as bar:
        for which, spec, these in todo:
            ep = simulate(spec, progress=False)
            for name, pics, dropped, seed in these:
                frames = ep.frames[shown(len(ep.frames), pics, seed=seed, dropped=dropped)]
                for mode in MODES:
                    res = segment_frames(frames, native_rate=mode == "native", blend_held=mode == "default",
                                         progress=False)
                    sc = score_segments(res["segments"], ep.starts, ep.ends, margin=MARGIN)
                    rep = res["repeats"]
                    rows.append(dict(set=which, pace=name, mode=mode, group=spec.group, speed=spec.speed,
                                     every=rep["every"], kept=rep["kept"] or len(frames), filled=rep["filled"],
                                     acc_start=sc.acc_start, acc_end=sc.acc_end, f1=sc.f1,
                                     err_start=sc.err_start, err_end=sc.err_end, segments=len(res["segments"]),
                                     actions=len(ep.starts)))
                bar.update(1)
    return rows


def summary(rows: list[dict]) -> list[dict]:
    """Means over the episodes of each (pace, mode)."""
    from selfimitate_jax.reproductions._heldout import SCORED, mean_by

    return mean_by(rows, ("set", "pace", "mode"), SCORED + ("every", "filled"))


NOTES = """
## Notes

- Why copies hurt: δ_t (eq. 16) compares frame t with frame t − 2. In runs of k > 2 copies of a picture
  it compares the picture with itself on k − 2 of every k frames, so ζ is 0 there. Frame by frame
  (native), runs of 3 (10 fps) cut every action into pieces shorter than the rule's minimum duration
  (0.735: 7 and 19 segments for 30 in the 1.0 and 2.5 rad/s fixed episodes), and runs of 4 (7.5 fps)
  give ζ two high frames and two zeros over and over, which the minimum gap of 2 ends before the minimum
  duration of 6 is reached: no segment at all. Runs of 2 (15 fps in 30) and a recorder's padding leave δ
  comparing distinct pictures, but unevenly: over one picture's change at one frame, two at the next.
- What `segment` does, by default:
  - **A live camera's picture** (its noise changes almost every value from one picture to the next:
    `rate.LIVE_CHANGE`, a median share of more than 0.25; 0.98 for these episodes): an exact copy can
    only be a held frame, so each is blended from the pictures either side, as the scene moved between
    them (`rate.fill_held`: the j-th of L − 1 copies is (1 − j/L)·a + (j/L)·b), and every frame is
    segmented at the file's rate with the defaults as they are. Runs longer than twice the median run
    and one (a stall) and the last run stay as they are. Said in one line; the JSON's `repeats` has
    `filled`.
  - **A picture without noise** (a render: 0.03 here; also the files of encoders that take the noise
    out, x264 CRF 23 and 28 and x265 CRF 28 at 0.04–0.14, whose skipped frames are exact copies of
    still scenes): where the camera's pace (the mean run, leaving out runs longer than twice the median
    and one) exceeds the 2 frames δ spans, the copies come in a slower camera's rhythm and are blended
    as well; at the file's own pace a copy may be a still scene, and the frames are segmented as they
    are. **One per picture** above (segmented at the picture's rate with the frame counts scaled,
    results/frame_rates.md, the segments mapped back) was the default for slow pictures before the
    blend; `blend_held=False` keeps it.
  - `--native-rate` keeps every frame as it is, and warns where the runs are longer than δ spans.
  - With `--stabilize`, a copy keeps its picture's shift, so it is still a copy when steadied (before,
    the tracker registered each copy anew from the last shift, and of a 10 fps clip's 228 copies 4
    stayed exact, by hand).
- **Blending against one per picture**, on the noisy files: at 12, 10 and 7.5 fps +0.139 / +0.146 /
  +0.264 on Table 3's six (1.736 / 1.774 / 1.689) and +0.171 / +0.204 at 10 and 7.5 fps held out; every
  episode gains. With frames dropped: +0.043 (1.7443 → 1.7869, every episode), held out +0.036 at 10 %
  (one episode −0.017) and +0.126 at 20 % (every episode). At 15 fps, which one per picture segments as
  it is: +0.058 on Table 3's six and +0.019 held out, but not everywhere: fast fluid neighbours merge
  (Table 3's fluid 2.5 rad/s 33 → 30 segments, −0.107; held out, the fluid 3.0–4.5 rad/s episode
  −0.078, and the fixed 2.0–4.0 rad/s one −0.006).
- How the rule was chosen: written from the failure (δ against a copy, and unevenly spaced pictures),
  with nothing varied on the scores. The live threshold sits between the shares measured on the
  pictures (renders without noise 0.03, x264 and x265 at CRF 23–28 0.04–0.14 below; mp4v 0.49–0.76,
  MJPEG 0.87, noisy frames 0.95–0.98 above; the codecs' files of results/codecs.md at 160×120, mp4v
  also at 640×480). A first draft (threshold 0.5, the same blend) was scored by hand on Table 3's
  six and the held-out six before it was built, at the paces above and at 20 and 24 fps (runs of 1 and
  2: +0.048 and +0.021 on Table 3's six) and 5 fps (runs of 6: +0.474 and +0.307).
- Pictures without noise, by hand (copies blended against the default before the blend):
  - **slow cameras gain**, so their copies are blended whatever the picture: Table 3's six rendered
    without noise at 10 fps 1.6239 → 1.7376; held out (the six shuffled episodes without noise) +0.061 /
    +0.159 / +0.164 at 12 / 10 / 7.5 fps, 3 of the 18 losing (−0.051, −0.049, −0.008); x264 CRF 23,
    x264 CRF 28 and x265 CRF 28 files (the 160×120 files of results/codecs.md) at 10 fps +0.091 /
    +0.102 / +0.066. Table 3's fixed 1.0 rad/s episode loses on the render and on all three files
    (−0.052; −0.041 / −0.058 / −0.008).
  - **copies at the file's pace are not blended:** on renders blending their still copies costs, at 30
    fps −0.033 / −0.018 / −0.036 on Table 3's fixed 1.0 / 2.5 / 4.0 rad/s episodes (the fluid ones
    unchanged). On the encoded files blending would gain with 10 % dropped (+0.058 / +0.034 / +0.056)
    and on their own skipped frames it moves little (0 / −0.003 / +0.015), but the share of values that
    changes does not tell those files (x264 CRF 28: 0.04–0.06) from a render (0.03), so a recorder's
    padding in such a file is not blended. Those files' copies were exact; padded before the encoder,
    as a recorder pads, most copies read back near, not exact (of 2,064, 18 exact from x264 CRF 23),
    and blending every exact copy gives −0.004 / −0.008 (x264 CRF 28, Table 3's six / held out) and
    +0.024 / +0.039 (x265); `segment` blends a video's near copies instead (results/lossy_copies.md).
- Also by hand: the Table 3 episodes as a 30 fps camera in a 60 fps file (each frame twice, grouped in
  pairs as 60 fps is, scored in the 30 fps frames): kept as they are the pairs average back to the 30 fps
  frames (1.8246); blended 1.8335. The same with 10 % of the 60 fps frames dropped: 1.7957 kept, 1.8276
  blended.
- Near copies, a lossy encoder's re-coded copies (H.264 and H.265 code each copy again), are
  results/lossy_copies.md's: `segment` blends a video file's where the scene moves on both sides
  (`rate.fill_near`: each step into the copies under a ninth of the jump out of them). The step is
  judged against that jump, not against a threshold on the change: mp4v takes the noise out between its
  key frames as well (by hand, a 1280×720 60 fps clip of a square moving: about 1e-4 from frame to
  frame, 1.3e-3 at a key frame), so a small change alone does not tell a copy from a new picture. Nor
  are held frames blended in feature streams (a joint log's copies may be a servo standing still) or in
  the sweep. A live segmenter (`selfimitate_jax.segmenter`) can feed its frames through
  `rate.HeldFrames`, which holds each copy of a live camera's picture back until the next picture (a
  run longer than 8 frames is fed as it is) and is fed then what `segment` segments
  (tests/test_rate.py); a slower camera's copies in a picture without noise, and near copies, it feeds
  as they are (the pace is not known online; a near copy needs the step after it).
- Made on the AVX-512 host of README's "Across machines": its first rows are Table 3's six on that host
  (91.81 / 95.40 / 0.889), not the committed table's 92.20 / 95.08 / 0.890.
"""


def write(rows: list[dict], out: Path, command: str) -> list[Path]:
    from selfimitate_jax.io import write_rows_csv, write_text
    from selfimitate_jax.reproductions._heldout import per_episode_lines, rounded

    rows = rounded(rows)  # as the CSV holds them: the report is the same made from a run or from its CSV
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = write_rows_csv(out / "repeated_frames.csv", rows, FIELDS), out / "repeated_frames.md"
    lines = [
        "# Held-out slow cameras and dropped frames — Inc-KSFA every frame (native), one frame per picture, "
        "and the held copies blended (default)",
        "",
        f"Command: `{command}`",
        "",
        "The Table 3 episodes (30 actions × 1.0 / 2.5 / 4.0 rad/s × fixed / fluid, sensor noise "
        f"σ = {NOISE}, seed {SEED}) as a camera slower than its 30 fps file records them (each picture repeated "
        "until the next), or as a recorder that pads the frames it dropped with the frame before. Held out: "
        "six shuffled episodes of other paces (seeds 21–26, `HELDOUT`). **native**: every frame as it is "
        "(`segment --native-rate`). **one per picture**: where the picture changes less often than "
        "Inc-KSFA's temporal difference spans (2 frames), one frame of each picture at the picture's rate "
        "(`selfimitate_jax.rate.find_repeats` without the blend; `segment`'s default before the blend). "
        "**default**: `selfimitate segment`'s: in a live camera's picture (its noise changes almost every "
        "value between pictures), and wherever the picture changes less often than δ spans, each held copy "
        "blended from the pictures either side (`selfimitate_jax.rate.fill_held`), every frame segmented. "
        "Scored as Table 3 in the file's frames; "
        f"F1 within ±{MARGIN} frames. Filled: held copies blended, per episode.",
        "",
        "| episodes | camera | mode | pace (frames per picture) | filled | start % | end % | F1@±3 | score | "
        "segments (true 30 each) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary(rows):
        lines.append(f"| {s['set']} | {s['pace']} | {s['mode']} | {s['every']:.3g} | {s['filled']:.0f} | "
                     f"{s['acc_start']:.2f} | {s['acc_end']:.2f} | {s['f1']:.3f} | {s['score']:.4f} | "
                     f"{', '.join(map(str, s['segments']))} |")
    lines += per_episode_lines(rows, ("episodes", "camera", "mode"), lambda r: (r["set"], r["pace"], r["mode"]))
    write_text(md_path, "\n".join(lines) + "\n" + NOTES)
    return [csv_path, md_path]


def read_rows(path: Path) -> list[dict]:
    """The rows of a repeated_frames CSV, typed as :func:`evaluate` makes them."""
    from selfimitate_jax.io import read_rows_csv

    return read_rows_csv(path, texts=("set", "pace", "mode", "group"), ints=("kept", "filled", "segments", "actions"))


def run(args) -> list[Path]:
    quick = bool(getattr(args, "quick", False))
    rows = evaluate(paces=PACES[3:4] if quick else PACES, speeds=(4.0,) if quick else (1.0, 2.5, 4.0),
                    groups=("fixed",) if quick else ("fixed", "fluid"), heldout=() if quick else HELDOUT)
    command = "selfimitate reproduce repeated_frames" + (" --quick" if quick else "")
    return write(rows, Path(args.out), command)
