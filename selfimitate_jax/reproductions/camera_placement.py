"""Held-out camera placements: the Table 3 episodes seen by an observer standing elsewhere, segmented
with the defaults, on the whole frame and on a region of interest around the demonstrator
(``selfimitate segment --crop``).

The demonstrator's recorded motion (``Episode.qpos``) is re-rendered from each pose
(:func:`selfimitate_jax.sim.place_observer`): nearer and farther (0.8, 1.3, 1.7 m against the scene's
0.95), walked round the demonstrator (30°, 60°, 90° = a side view, toward the demonstrator's left) and
stepped sideways without turning (0.15 m either way: the demonstrator off centre). Sensor noise
σ = 0.01 (seed 0) on the 160×120 frames as in Table 3. The crop at a placement is the box a user would draw round where the demonstrator moves: the bounding box
of every pixel that changes by more than 8 grey levels in the six clean episodes, grown by 10 % of its
size on each side and then to 4:3 (the Inc-KSFA frame's shape), inside the frame.

Writes results/camera_placement.csv (one row per placement, crop and episode) and
results/camera_placement.md.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

NAME = "camera_placement"
HELP = "Inc-KSFA with the observer nearer, farther, round the side or off centre; whole frame and --crop"

NOISE, SEED, MARGIN = 0.01, 0, 3
#: (name, distance m, yaw °, lateral m, crop): the scene's own view first (Table 3).
PLACEMENTS = (
    ("0.95 m, front (Table 3)", 0.95, 0.0, 0.0, False),
    ("0.95 m, front", 0.95, 0.0, 0.0, True),
    ("0.8 m", 0.8, 0.0, 0.0, False),
    ("1.3 m", 1.3, 0.0, 0.0, False),
    ("1.3 m", 1.3, 0.0, 0.0, True),
    ("1.7 m", 1.7, 0.0, 0.0, False),
    ("1.7 m", 1.7, 0.0, 0.0, True),
    ("30° round", 0.95, 30.0, 0.0, False),
    ("60° round", 0.95, 60.0, 0.0, False),
    ("90° round (side)", 0.95, 90.0, 0.0, False),
    ("stepped 0.15 m left", 0.95, 0.0, 0.15, False),
    ("stepped 0.15 m right", 0.95, 0.0, -0.15, False),
)
MOTION_LEVEL, GROW = 8, 0.1   # grey levels; fraction of the box per side
FIELDS = ("placement", "distance", "yaw_deg", "lateral", "crop", "group", "speed", "acc_start", "acc_end",
          "f1", "err_start", "err_end", "segments", "actions")
#: the same ζ decided without the reversal cue (``reversal`` −1, the rule before stage 3 added it:
#: results/reversal_calibration.md)
OFF_FIELDS = ("off_acc_start", "off_acc_end", "off_f1", "off_segments")


def motion_box(clean: list[np.ndarray], level: int = MOTION_LEVEL, grow: float = GROW,
               aspect: float = 4 / 3) -> tuple[int, int, int, int]:
    """(x, y, width, height): the bounding box of the pixels that change by more than ``level`` grey
    levels from each uint8 clip's first frame, grown by ``grow`` of its size per side, then to
    ``aspect`` (width / height), inside the frame."""
    moved = np.zeros(clean[0].shape[1:], bool)
    for f in clean:
        moved |= (np.abs(f.astype(np.int16) - f[:1].astype(np.int16)) > level).any(axis=0)
    if not moved.any():
        h, w = moved.shape
        return 0, 0, w, h
    ys, xs = np.nonzero(moved)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    h, w = (y1 - y0) * (1 + 2 * grow), (x1 - x0) * (1 + 2 * grow)
    w, h = max(w, h * aspect), max(h, w / aspect)
    fh, fw = moved.shape
    w, h = min(w, fw), min(h, fh)
    w, h = int(round(w)), int(round(h))
    x = int(round(min(max((x0 + x1) / 2 - w / 2, 0), fw - w)))
    y = int(round(min(max((y0 + y1) / 2 - h / 2, 0), fh - h)))
    return x, y, w, h


def evaluate(placements=PLACEMENTS, speeds=(1.0, 2.5, 4.0), groups=("fixed", "fluid"),
             progress=True) -> list[dict]:
    from selfimitate_jax import boundaries
    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.metrics import score_segments
    from selfimitate_jax.sim import (ACTION_LABELS, EpisodeSpec, add_sensor_noise, load_model,
                                     place_observer, render_frames, simulate)

    eps = [simulate(EpisodeSpec(ACTION_LABELS, s, g, noise=0.0, seed=SEED), progress=progress)
           for g in groups for s in speeds]
    rows = []
    off = boundaries.replace_params(boundaries.default_params(), reversal=-1.0)
    poses = list(dict.fromkeys(p[1:4] for p in placements))
    bar = pbar(total=len(placements) * len(eps), enabled=progress, desc="camera placements", unit="episode")
    with bar:
        for pose in poses:
            model = place_observer(load_model(), *pose)
            clean = [render_frames(model, ep.qpos) for ep in eps]
            box = motion_box(clean)
            for name, *_, crop in (p for p in placements if p[1:4] == pose):
                for ep, frames in zip(eps, clean):
                    noisy = add_sensor_noise(frames, NOISE, SEED)
                    res = segment_frames(noisy, crop=box if crop else None, progress=False)
                    sc = score_segments(res["segments"], ep.starts, ep.ends, margin=MARGIN)
                    off_segs = boundaries.segment_series(res["zeta"], off, None, res["energy"])[0]
                    cs = score_segments(off_segs, ep.starts, ep.ends, margin=MARGIN)
                    rows.append(dict(placement=name, distance=pose[0], yaw_deg=pose[1], lateral=pose[2],
                                     crop=" ".join(map(str, box)) if crop else "", group=ep.spec.group,
                                     speed=ep.spec.speed, acc_start=sc.acc_start, acc_end=sc.acc_end,
                                     f1=sc.f1, err_start=sc.err_start, err_end=sc.err_end,
                                     segments=len(res["segments"]), actions=len(ep.starts),
                                     off_acc_start=cs.acc_start, off_acc_end=cs.acc_end, off_f1=cs.f1,
                                     off_segments=len(off_segs)))
                    bar.update(1)
    return rows


def summary(rows: list[dict]) -> list[dict]:
    """Means over the episodes of each (placement, crop); with ``off``, those of the decisions without the
    reversal cue on the same ζ, where the rows have them."""
    from selfimitate_jax.reproductions._heldout import mean_by

    out = mean_by(rows, ("placement", "crop"))
    if rows and all(k in r for r in rows for k in OFF_FIELDS):
        off = mean_by([{**r, "acc_start": r["off_acc_start"], "acc_end": r["off_acc_end"], "f1": r["off_f1"],
                        "segments": r["off_segments"]} for r in rows], ("placement", "crop"))
        for o, c in zip(out, off):
            o["off"] = c
    return out


NOTES = """
## Notes

- Nothing was chosen here: the defaults are Table 3's, calibrated on the scene's own view (0.95 m,
  front), and the crop rule (module docstring) was fixed before any cropped episode was scored.
- Standing, the demonstrator's silhouette is 30×72 pixels of the 160×120 frame at 0.95 m, 7.5×18 of
  the 40×30 Inc-KSFA sees; 9×22 at 0.8 m, 5.5×13 at 1.3 m and 4×10 at 1.7 m. At 1.7 m the bow, the
  lateral arm raises and the 180° raises lose most (with stage 1's decision rule, per action, start /
  end %: BOU 33 / 55, BOD 74 / 30, LAL90 43 / 64, LAR90 82 / 44; every RAR180 split). Cropping to where
  it moves (`--crop 41,21,78,59`) gives it back the pixels (score 1.613 → 1.747). Where it already fills
  the frame, cropping helps little or costs: at 1.3 m +0.020 (1.690 → 1.710), at 0.95 m −0.057 (1.827 →
  1.770), with more pieces at 1.0 rad/s (46 and 47 segments for 30 against 37 and 35). That crop (144×108) averages
  3.6×3.6 camera pixels into each of the 40×30 instead of 4×4, so 11 % more sensor noise stays, and
  makes the demonstrator 11 % larger; which of the two fragments the slow episodes was not separated.
- Round the side the observer sees the demonstrator's left: at 90° the right arm moves behind the
  torso, and the lateral raises move along the line of sight (with stage 1's rule RAR90, RAL90 and
  LAR90 were never found, LAL90 scored 57 / 36 %, and at 60° RAL90 and RAR90 14–32 %). At 30° the score
  is 1.783 against Table 3's 1.827.
- Stepped 0.15 m left or right (the demonstrator 24 pixels of 160 off centre, either way) the score
  is 1.809 and 1.804, both below Table 3's 1.827: the size of what moving the same motion across the
  pixels does, with nothing else changed.
- The decision rule of stage 2 (the start lead, results/start_calibration.md) was chosen on the
  scene's view only, and its gain there (+0.061 over stage 1's rule on these six episodes) does not
  carry to the other views: without the reversal cue (last column), against stage 1's rule (the
  release before's report, made on the same host), the scores moved by −0.079 (90°) … +0.059 (stepped
  right), +0.005 on average over the eleven other rows.
- The reversal cue (stage 3, results/reversal_calibration.md; last column: the rule without it) was
  chosen on the scene's view and on episodes of mixed paces, and these views were scored only after.
  It scores above the rule without it on ten of the twelve rows, most where stage 2's rule lost most:
  round the side (90°: 1.354 → 1.467; 60°: 1.595 → 1.656) and far away (1.7 m: 1.499 → 1.613); below it
  at 0.8 m and 1.3 m uncropped (−0.002, −0.003).
- The motion is the recorded one (no new physics); only the picture changes.
- Made on Table 3's host (the EPYC without AVX-512 of README's "Across machines"), on an empty episode
  cache: the front view's row is Table 3's. The per-action figures with stage 1's rule are from the
  release before.
"""


def write(rows: list[dict], out: Path, command: str) -> list[Path]:
    from selfimitate_jax.io import write_rows_csv, write_text
    from selfimitate_jax.reproductions._heldout import per_episode_lines, rounded

    rows = rounded(rows)  # as the CSV holds them: the report is the same made from a run or from its CSV
    out.mkdir(parents=True, exist_ok=True)
    off = bool(rows) and all(k in r for r in rows for k in OFF_FIELDS)
    csv_path = write_rows_csv(out / "camera_placement.csv", rows, FIELDS + (OFF_FIELDS if off else ()))
    md_path = out / "camera_placement.md"
    lines = [
        "# Held-out camera placements — Inc-KSFA with the observer elsewhere",
        "",
        f"Command: `{command}`",
        "",
        "The Table 3 episodes (30 actions × 1.0 / 2.5 / 4.0 rad/s × fixed / fluid), their recorded motion "
        "re-rendered from another observer pose (`sim.place_observer`), sensor noise "
        f"σ = {NOISE} (seed {SEED}) on the 160×120 frames, the package defaults, scored as Table 3 (F1 within "
        f"±{MARGIN} frames). **crop**: `segment --crop X,Y,W,H` with the box (x y width height, pixels of "
        "160×120) round where the demonstrator moves at that pose (module docstring); none: the whole frame."
        + (" Last column: the same ζ decided without the reversal cue (`segment --reversal -1`, the rule "
           "before stage 3 added it: results/reversal_calibration.md), its score and segments." if off else ""),
        "",
        "| observer | crop | start % | end % | F1@±3 | score | segments (true 30): fixed 1.0, 2.5, 4.0, "
        "fluid 1.0, 2.5, 4.0 rad/s |" + (" without the reversal cue: score (segments) |" if off else ""),
        "|---|---|---|---|---|---|---|" + ("---|" if off else ""),
    ]
    for s in summary(rows):
        lines.append(f"| {s['placement']} | {s['crop'] or '–'} | {s['acc_start']:.2f} | {s['acc_end']:.2f} | "
                     f"{s['f1']:.3f} | {s['score']:.4f} | {', '.join(map(str, s['segments']))} |"
                     + (f" {s['off']['score']:.4f} ({', '.join(map(str, s['off']['segments']))}) |" if off else ""))
    lines += per_episode_lines(rows, ("observer", "crop"), lambda r: (r["placement"], r["crop"] or "–"))
    write_text(md_path, "\n".join(lines) + "\n" + NOTES)
    return [csv_path, md_path]


def run(args) -> list[Path]:
    quick = bool(getattr(args, "quick", False))
    placements = tuple(p for p in PLACEMENTS if p[0] == "1.7 m") if quick else PLACEMENTS
    rows = evaluate(placements=placements, speeds=(4.0,) if quick else (1.0, 2.5, 4.0),
                    groups=("fixed",) if quick else ("fixed", "fluid"))
    command = "selfimitate reproduce camera_placement" + (" --quick" if quick else "")
    return write(rows, Path(args.out), command)
