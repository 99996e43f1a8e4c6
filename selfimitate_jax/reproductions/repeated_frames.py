"""Held-out slow cameras: the Table 3 episodes as a camera slower than its 30 fps file records them, each
picture repeated until the next (a 10 fps webcam saved at 30 fps: every picture three times), segmented
frame by frame (native) and as ``selfimitate segment`` does by default: one frame of each picture at the
picture's rate (:func:`selfimitate_jax.rate.find_repeats`).

Each episode is Table 3's (MJX, sensor noise σ = 0.01, seed 0, on every 30 fps frame); a camera at
30 / k fps shows the frame it took until it takes the next, so its file repeats that frame with its noise.
The paces: runs of 2 (15 fps), 2 and 3 (12 fps), 3 (10 fps), 4 (7.5 fps), and a 30 fps file missing 10 %
of its frames at random, each replaced by the frame before (a recorder padding frames it dropped; seed 0).
Scored as Table 3 in the file's frames, F1 within ±3 frames (±0.1 s).

Writes results/repeated_frames.csv (one row per pace, mode and episode) and
results/repeated_frames.md.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

NAME = "repeated_frames"
HELP = "Inc-KSFA on cameras slower than their 30 fps file: every frame, against one per picture"

#: (name, pictures per second or None for the dropped frames)
PACES = (("every frame its own (Table 3)", 30.0), ("15 fps: runs of 2", 15.0), ("12 fps: runs of 2, 3", 12.0),
         ("10 fps: runs of 3", 10.0), ("7.5 fps: runs of 4", 7.5), ("30 fps, 10 % dropped", None))
MODES = ("native", "default")
NOISE, SEED, MARGIN, DROPPED = 0.01, 0, 3, 0.1
FIELDS = ("pace", "mode", "group", "speed", "every", "kept", "acc_start", "acc_end", "f1", "err_start",
          "err_end", "segments", "actions")


def shown(num_frames: int, pictures_fps: float | None, fps: float = 30.0, seed: int = SEED) -> np.ndarray:
    """``(num_frames,)`` the frame each frame of a ``fps`` file shows: that of the last picture a camera
    at ``pictures_fps`` took (frame k · fps / pictures_fps, k = 0, 1, ...); None: every frame its own but a
    random :data:`DROPPED` of them (never the first), each replaced by the frame before."""
    t = np.arange(int(num_frames))
    if pictures_fps is None:
        drop = np.random.default_rng(seed).random(len(t)) < DROPPED
        drop[:1] = False
        return np.maximum.accumulate(np.where(drop, 0, t))
    step = fps / float(pictures_fps)
    first = np.ceil(np.arange(np.ceil(len(t) / step) + 1) * step - 1e-9).astype(np.int64)  # picture k's frame
    return first[np.searchsorted(first, t, side="right") - 1]


def evaluate(paces=PACES, speeds=(1.0, 2.5, 4.0), groups=("fixed", "fluid"), progress=True) -> list[dict]:
    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.metrics import score_segments
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, simulate

    rows = []
    eps = [(g, s) for g in groups for s in speeds]
    with pbar(total=len(eps) * len(paces), enabled=progress, desc="slow cameras", unit="episode") as bar:
        for group, speed in eps:
            ep = simulate(EpisodeSpec(ACTION_LABELS, speed, group, noise=NOISE, seed=SEED), progress=False)
            for name, pics in paces:
                frames = ep.frames[shown(len(ep.frames), pics)]
                for mode in MODES:
                    res = segment_frames(frames, native_rate=mode == "native", progress=False)
                    sc = score_segments(res["segments"], ep.starts, ep.ends, margin=MARGIN)
                    rep = res["repeats"]
                    rows.append(dict(pace=name, mode=mode, group=group, speed=speed, every=rep["every"],
                                     kept=rep["kept"] or len(frames), acc_start=sc.acc_start,
                                     acc_end=sc.acc_end, f1=sc.f1, err_start=sc.err_start, err_end=sc.err_end,
                                     segments=len(res["segments"]), actions=len(ep.starts)))
                bar.update(1)
    return rows


def summary(rows: list[dict]) -> list[dict]:
    """Means over the episodes of each (pace, mode)."""
    from selfimitate_jax.reproductions._heldout import SCORED, mean_by

    return mean_by(rows, ("pace", "mode"), SCORED + ("every",))


NOTES = """
## Notes

- Why: δ_t (eq. 16) compares frame t with frame t − 2. In runs of k > 2 copies of a picture it compares
  the picture with itself on k − 2 of every k frames, so ζ is 0 there. Frame by frame, runs of 3 (10 fps)
  cut every action into pieces shorter than the rule's minimum duration (0.735: 7 and 19 segments for
  30 in the 1.0 and 2.5 rad/s fixed episodes), and runs of 4 (7.5 fps) give ζ two high frames and two
  zeros over and over, which the minimum gap of 2 ends before the minimum duration of 6 is reached: no
  segment at all. Runs of 2 (15 fps in 30) leave every δ comparing two pictures and are segmented as they
  are (1.737).
- What `segment` does: where the camera's pace (the mean run, leaving out runs longer than twice the
  median and one: a pause seen without noise) exceeds the 2 frames δ spans, it keeps one frame of each
  picture (a long run: one per pace's worth of frames), segments them at the picture's rate with the
  frame counts scaled as for a camera at that rate (results/frame_rates.md), and maps the segments back
  to the file's frames. It says so in one line; `--native-rate` keeps every frame, and warns.
- The rule was written from the failure (δ against its own copy) before this report was first made;
  nothing was chosen on it. With it a slow camera scores as a slow camera: 1.597 at 12 fps, 1.629 at
  10, 1.425 at 7.5, against 1.8246 for the 30 fps frames. What is left is in the fast episodes: at 10
  fps the fixed 4.0 rad/s one has 43 segments for 30 and the fluid one starts 58.7 % (an action of 0.63 s
  is about 6 pictures); at 7.5 fps the fluid 2.5 and 4.0 rad/s neighbours merge (28 and 24 segments). The slow
  episodes keep their score (1.0 rad/s at 10 fps: 1.724 fixed, 1.706 fluid; 1.727 and 1.690 at 30).
- Dropped frames in a 30 fps file (runs of 1 and now and then 2: a pace of 1.11) are segmented as they
  are; they cost 0.080 (1.8246 → 1.7443), and the JSON's `repeats` counts them. Looked at by hand,
  not built: each padded frame replaced by the linear blend of the fresh frames either side scores
  1.7991; marked not valid (Inc-KSFA and the rule skip it) 1.7660. A noise-free picture repeats frames
  of its own (Table 3's six rendered without noise: 27–140 exact repeats each, in the opening and the
  pauses; 7 inside actions at fixed 1.0 rad/s), and there a repeat is no dropped frame: a blend would
  change Table 3's noise-0 row, and telling the two apart wants a rule of its own.
- Only exact repeats count. An MJPG file decodes each copy exactly (tests/test_rate.py: a slow
  camera's video is segmented as its pictures). OpenCV's mp4v encodes each copy again, and decoded the
  copies differ by a fraction of the change between pictures (by hand, a 320×240 clip of a square moving
  twice, 10 fps in 30: 1.6e-4 RMS at 40×30 against 3.1e-3); such a file is segmented as a 30 fps
  camera's, and the copies' small δ still cut ζ (one of the two moves found). A threshold on the change
  was not built: mp4v takes the noise out between its key frames as well (a 1280×720 60 fps clip of the
  same kind: about 1e-4 from frame to frame, 1.3e-3 at a key frame), so a small change does not tell a
  copy from a new picture.
- Made on the AVX-512 host of README's "Across machines": its first rows are Table 3's six on that host
  (91.81 / 95.40 / 0.889), not the committed table's 92.20 / 95.08 / 0.890.
"""


def write(rows: list[dict], out: Path, command: str) -> list[Path]:
    from selfimitate_jax.io import atomic_path, write_rows_csv
    from selfimitate_jax.reproductions._heldout import per_episode_lines, rounded

    rows = rounded(rows)  # as the CSV holds them: the report is the same made from a run or from its CSV
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = write_rows_csv(out / "repeated_frames.csv", rows, FIELDS), out / "repeated_frames.md"
    lines = [
        "# Held-out slow cameras — Inc-KSFA every frame (native) against one frame per picture (default)",
        "",
        f"Command: `{command}`",
        "",
        "The Table 3 episodes (30 actions × 1.0 / 2.5 / 4.0 rad/s × fixed / fluid, sensor noise "
        f"σ = {NOISE}, seed {SEED}) as a camera slower than its 30 fps file records them: each picture repeated "
        "until the next. **native**: every frame (`segment --native-rate`). **default**: `selfimitate "
        "segment`'s: where the picture changes less often than Inc-KSFA's temporal difference spans (2 "
        "frames), one frame of each picture at the picture's rate (`selfimitate_jax.rate.find_repeats`). "
        f"Scored as Table 3 in the file's frames; F1 within ±{MARGIN} frames.",
        "",
        "| camera | mode | pace (frames per picture) | start % | end % | F1@±3 | score | segments (true 30): "
        "fixed 1.0, 2.5, 4.0, fluid 1.0, 2.5, 4.0 rad/s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in summary(rows):
        lines.append(f"| {s['pace']} | {s['mode']} | {s['every']:.3g} | {s['acc_start']:.2f} | {s['acc_end']:.2f} | "
                     f"{s['f1']:.3f} | {s['score']:.4f} | {', '.join(map(str, s['segments']))} |")
    lines += per_episode_lines(rows, ("camera", "mode"), lambda r: (r["pace"], r["mode"]))
    with atomic_path(md_path) as tmp:
        tmp.write_text("\n".join(lines) + "\n" + NOTES)
    return [csv_path, md_path]


def run(args) -> list[Path]:
    quick = bool(getattr(args, "quick", False))
    rows = evaluate(paces=PACES[3:4] if quick else PACES, speeds=(4.0,) if quick else (1.0, 2.5, 4.0),
                    groups=("fixed",) if quick else ("fixed", "fluid"))
    command = "selfimitate reproduce repeated_frames" + (" --quick" if quick else "")
    return write(rows, Path(args.out), command)
