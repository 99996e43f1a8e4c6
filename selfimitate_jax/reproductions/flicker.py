"""Held-out brightness flicker: the Table 3 episodes with the picture's global brightness changing frame
by frame, segmented with the defaults, without and with ``selfimitate segment --deflicker``.

The simulator renders with constant light; a real camera's picture is multiplied by a gain g_t that
moves: the room's lights flicker, auto-exposure and auto-gain hunt, a lamp is switched on. Each
condition multiplies the clean 160×120 frames by g_t, then adds Table 3's sensor noise and quantises to
uint8 once (``sim.add_sensor_noise``), as a camera's light reaches the sensor before its noise:

- **steady**: g_t = 1 (Table 3's frames);
- **gain noise s**: g_t = 1 + s·n_t, n_t independent standard normal (seed 11): auto-gain hunting;
- **10 Hz beat a**: g_t = 1 + a·sin(2π·10 t): the 100 Hz flicker of 50 Hz mains lighting seen at 30 fps
  (100 = 3·30 + 10), what remains of it after the exposure's averaging; at 30 fps it repeats every three
  frames, 1, 1 + 0.87 a, 1 − 0.87 a;
- **drift a**: g_t = 1 + a·sin(2π t / 20 s): auto-exposure adapting slowly;
- **step ×g**: g_t = g from the episode's middle frame on (in a pause or inside an action, as it
  falls): a lamp switched on;
- **step ×1.2 + 12**: the same with an offset of 12 grey levels as well (robustness.md's lighting
  change), which a gain alone does not model.

Also, on the 2.5 rad/s episodes, some of the conditions written to an mp4 (``simulate --preview``'s
writer, OpenCV mp4v) and segmented from the file, as a real recording would be: the codec's own errors
change with the brightness.

Writes results/flicker.csv (one row per codec, condition, setting and episode) and results/flicker.md.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

NAME = "flicker"
HELP = "Inc-KSFA when the picture's brightness flickers, drifts or steps, without and with --deflicker"

NOISE, SEED, MARGIN, FLICKER_SEED, FPS = 0.01, 0, 3, 11, 30.0
#: (name, kind, size)
CONDITIONS = (("steady", "steady", 0.0), ("gain noise 0.1 %", "noise", 0.001),
              ("gain noise 0.2 %", "noise", 0.002), ("gain noise 0.5 %", "noise", 0.005),
              ("gain noise 2 %", "noise", 0.02), ("10 Hz beat 1 %", "beat", 0.01),
              ("10 Hz beat 3 %", "beat", 0.03), ("drift 3 %", "drift", 0.03), ("drift 10 %", "drift", 0.1),
              ("step ×1.05", "step", 0.05), ("step ×1.2", "step", 0.2), ("step ×1.2 + 12", "step_offset", 0.2))
#: the conditions also written through the codec, at these speeds
CODEC_CONDITIONS = ("steady", "gain noise 0.5 %", "10 Hz beat 1 %", "10 Hz beat 3 %", "drift 10 %", "step ×1.2")
CODEC_SPEEDS = (2.5,)
FIELDS = ("codec", "condition", "deflicker", "group", "speed", "acc_start", "acc_end", "f1", "err_start", "err_end",
          "segments", "actions", "frames", "median_step_pct", "max_step_pct", "gain_range_pct",
          "gain_error_pct")


def gains(kind: str, size: float, num_frames: int, fps: float = FPS, seed: int = FLICKER_SEED) -> np.ndarray:
    """``(T,)`` the gain each frame is multiplied by under a condition (module docstring)."""
    t = np.arange(num_frames) / fps
    if kind == "steady":
        return np.ones(num_frames)
    if kind == "noise":
        return 1.0 + size * np.random.default_rng(seed).standard_normal(num_frames)
    if kind == "beat":
        return 1.0 + size * np.sin(2 * np.pi * 10.0 * t)
    if kind == "drift":
        return 1.0 + size * np.sin(2 * np.pi * t / 20.0)
    if kind in ("step", "step_offset"):
        return np.where(np.arange(num_frames) >= num_frames // 2, 1.0 + size, 1.0)
    raise ValueError(f"unknown condition {kind!r}")


def apply(frames: np.ndarray, kind: str, size: float, fps: float = FPS) -> np.ndarray:
    """uint8 ``frames`` under a condition: float32 grey levels multiplied by :func:`gains` (and the
    offset of ``step_offset`` added after the step), not yet rounded or clipped (the sensor noise is
    added first: ``sim.add_sensor_noise`` takes them as they are)."""
    g = gains(kind, size, len(frames), fps)
    out = frames.astype(np.float32) * g[:, None, None].astype(np.float32)
    if kind == "step_offset":
        out[len(frames) // 2:] += 12.0
    return out


def _through_codec(frames: np.ndarray, on: bool, tmp: Path) -> dict:
    """``frames`` written to an mp4 with ``simulate --preview``'s writer, then segmented from the file
    as ``selfimitate segment`` reads a video."""
    from selfimitate_jax import frames as fr
    from selfimitate_jax.commands.segment import segment_at_rate
    from selfimitate_jax.commands.simulate import write_preview

    path = write_preview(frames, tmp / "flicker.mp4", FPS)
    stats: dict = {}
    res = segment_at_rate(fr.preprocess_video(path, deflicker=on, stats=stats), FPS, progress=False,
                          near_copies=False)  # as its rows were made (results/lossy_copies.md has the blend)
    res["brightness"] = stats["brightness"]
    return res


def evaluate(speeds=(1.0, 2.5, 4.0), groups=("fixed", "fluid"), conditions=CONDITIONS,
             codec_conditions=CODEC_CONDITIONS, codec_speeds=CODEC_SPEEDS, progress=True) -> list[dict]:
    import tempfile

    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.metrics import score_segments
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, add_sensor_noise, simulate

    eps = [simulate(EpisodeSpec(ACTION_LABELS, s, g, noise=0.0, seed=SEED), progress=progress)
           for g in groups for s in speeds]
    runs = [("raw", c, ep) for ep in eps for c in conditions]
    runs += [("mp4v", c, ep) for ep in eps if ep.spec.speed in codec_speeds for c in conditions
             if c[0] in codec_conditions]
    rows = []
    with pbar(total=len(runs), enabled=progress, desc="flicker", unit="run") as bar, \
            tempfile.TemporaryDirectory() as tmp:
        for codec, (name, kind, size), ep in runs:
            frames = add_sensor_noise(apply(ep.frames, kind, size), NOISE, SEED)
            truth = gains(kind, size, len(frames))
            for on in (False, True):
                res = (segment_frames(frames, deflicker=on, progress=False) if codec == "raw"
                       else _through_codec(frames, on, Path(tmp)))
                sc = score_segments(res["segments"], ep.starts, ep.ends, margin=MARGIN)
                light = res["brightness"]
                measured = np.array([np.nan if v is None else v for v in light["gain"]])
                # the gains are measured against the first frame: compare with the truth's ratio
                err = np.nanmedian(np.abs(measured / (truth / truth[0]) - 1.0))
                rows.append(dict(codec=codec, condition=name, deflicker=on, group=ep.spec.group,
                                 speed=ep.spec.speed, acc_start=sc.acc_start, acc_end=sc.acc_end, f1=sc.f1,
                                 err_start=sc.err_start, err_end=sc.err_end,
                                 segments=len(res["segments"]), actions=len(ep.starts),
                                 frames=len(frames), median_step_pct=100 * light["median_step"],
                                 max_step_pct=100 * light["max_step"],
                                 gain_range_pct=100 * light["range"], gain_error_pct=100 * float(err)))
            bar.update(1)
    return rows


NOTES = """
## Notes

- Nothing was tuned here: the segmentation defaults are Table 3's. The normaliser
  (`frames.normalize_gain`: reference pixels in [0.05, 0.95], a quarter of the frame for a reference,
  the median ratio) was tried first as a prototype on the 2.5 rad/s episodes (the median ratio over
  reference pixels above 0.05) and not changed once the other episodes were scored. The warning's levels
  (`frames.FLICKER_STEP` 0.2 %, `FLICKER_RANGE` 5 %) were set from the steady rows (median step
  0.025 %, range 0.2 %: the sensor noise) and the conditions here.
- The steady rows are Table 3's setting and episodes (the same machine: the same scores); the
  comparison that counts is within this file, every row from the same episodes.
- **The defaults read brightness changes as motion.** A gain moves every pixel of the picture at
  once, in the pauses as much as in the actions, and ζ is measured against the pauses' own level.
  Frame-to-frame gain noise costs 0.01 of score at 0.1–0.2 %, 0.11 at 0.5 % and 0.45 at 2 % (the
  fixed episodes split, 45–63 segments for 30; of the fluid ones 1.0 rad/s splits, 40, and 4.0 rad/s
  merges, 26). Gain noise, independent each frame, turns the picture's change back from frame to frame
  and trips the reversal cue: with the cue off (`--reversal -1`, the same frames) the fixed episodes
  have 35–42 segments at 2 % and the fluid ones merge more (16–24; on the AVX-512 host of README's
  "Across machines" 36–44 and 14–27). The 10 Hz beat costs 0.23 at 1 % and leaves 0.74 of 1.83 at 3 %
  (actions merge: 11–27 segments; 7–13 with the cue off, 7–14 on that host); a slow drift of 3 %
  costs 0.03, of 10 % 0.16 (starts 92 → 85 %); a step of the light during the stream 0.02 (×1.05) and
  0.10 (×1.2), mostly as extra segments at 1.0 rad/s (42 and 45 for 30 in the fixed episode, 37 and 42
  in the fluid one, against 37 and 35 in steady light).
- **`--deflicker`** (`frames.normalize_gain`) divides each 40×30 frame by its gain against the first
  frame: the median, over the reference's mid-grey pixels, of the frame's ratio to it. The
  demonstrator covers a minority of the pixels, so the median follows the wall and the floor (gain
  error 0.015–0.027 %); the reference stays fixed, so errors do not add up over the stream. Every
  gain condition comes back to 1.782–1.829 (steady light, normalised: 1.822), the 10 Hz beat of 3 %
  from 0.736.
- **Through a codec** (mp4v, the 2.5 rad/s episodes) the steady picture loses 0.10 already (1.801
  against 1.898 from the frames) and the normaliser brings the conditions to 1.786–1.826 from
  1.120–1.812 (the 1 % beat, 1.799 coded without it, loses 0.003 with it; the drift and the step gain
  0.001 and 0.027). The codec's errors change with the brightness and are not a gain: normalised, the
  coded conditions score 0.07–0.11 below the same conditions from the frames.
- A gain does not model an offset: under the step ×1.2 + 12 (robustness.md's lighting change) the
  measured gain is off by 5.8 % (the offset read as gain) and that row recovers less (1.775).
- With steady light the normaliser changes the scores by a few thousandths (steady rows: 1.8267 →
  1.8219). It is off by default, so that Table 3 and every result computed with the defaults stay as
  they are; `selfimitate segment` measures the gain either way, reports it in the JSON (`brightness`)
  and says on stderr when it is above the warning's levels with `--deflicker` off.
- The motion and the rendering are Table 3's; only the frames' brightness changes.
"""


def write(rows: list[dict], out: Path, command: str) -> list[Path]:
    from selfimitate_jax.io import write_rows_csv, write_text
    from selfimitate_jax.reproductions._heldout import mean_by, per_episode_lines, rounded

    out.mkdir(parents=True, exist_ok=True)
    rows = rounded(rows)
    csv_path, md_path = write_rows_csv(out / "flicker.csv", rows, FIELDS), out / "flicker.md"
    lines = [
        "# Held-out flicker — Inc-KSFA when the picture's brightness changes",
        "",
        f"Command: `{command}`",
        "",
        "The Table 3 episodes (30 actions × 1.0 / 2.5 / 4.0 rad/s × fixed / fluid), each clean 160×120 frame "
        "multiplied by a gain (module docstring), then sensor noise σ = "
        f"{NOISE} (seed {SEED}) as in Table 3; the package defaults, scored as Table 3 (F1 within "
        f"±{MARGIN} frames). **deflicker**: `segment --deflicker`. median step and range: the median "
        "frame-to-frame change of the gain `segment` measures and its largest over its least, less 1 "
        "(`brightness.median_step`, `brightness.range`; medians over the episodes, the same with the "
        "normaliser off or on: `segment` warns above 0.2 % or 5 % with it off); gain error: with the "
        "normaliser on, its median relative error against the gain applied.",
        "",
        "| condition | deflicker | start % | end % | F1@±3 | score | median step % | range % | gain error % | "
        "segments (true 30): fixed 1.0, 2.5, 4.0, fluid 1.0, 2.5, 4.0 rad/s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    raw = [r for r in rows if r["codec"] == "raw"]
    for s in mean_by(raw, ("condition", "deflicker")):
        sel = [r for r in raw if r["condition"] == s["condition"] and r["deflicker"] == s["deflicker"]]
        step = float(np.median([r["median_step_pct"] for r in sel]))
        span = float(np.median([r["gain_range_pct"] for r in sel]))
        err = f"{float(np.median([r['gain_error_pct'] for r in sel])):.3f}" if s["deflicker"] else "–"
        lines.append(f"| {s['condition']} | {'on' if s['deflicker'] else 'off'} | {s['acc_start']:.2f} | "
                     f"{s['acc_end']:.2f} | {s['f1']:.3f} | {s['score']:.4f} | {step:.3f} | {span:.2f} | {err} | "
                     f"{', '.join(map(str, s['segments']))} |")
    coded = [r for r in rows if r["codec"] != "raw"]
    if coded:
        speeds = sorted({r["speed"] for r in coded})
        same = {(r["condition"], r["deflicker"]): r for r in mean_by(
            [r for r in raw if r["speed"] in speeds], ("condition", "deflicker"))}
        lines += ["", f"Through a codec: the {', '.join(f'{v:g}' for v in speeds)} rad/s episodes (fixed and "
                  "fluid) written to an mp4 (`simulate --preview`'s writer, OpenCV mp4v) and segmented from the "
                  "file; beside, the same episodes' score from the frames themselves.", "",
                  "| codec | condition | deflicker | start % | end % | F1@±3 | score | score from the frames | "
                  "segments (true 30) |", "|---|---|---|---|---|---|---|---|---|"]
        for s in mean_by(coded, ("codec", "condition", "deflicker")):
            ref = same.get((s["condition"], s["deflicker"]))
            lines.append(f"| {s['codec']} | {s['condition']} | {'on' if s['deflicker'] else 'off'} | "
                         f"{s['acc_start']:.2f} | {s['acc_end']:.2f} | {s['f1']:.3f} | {s['score']:.4f} | "
                         f"{'–' if ref is None else format(ref['score'], '.4f')} | "
                         f"{', '.join(map(str, s['segments']))} |")
    lines += per_episode_lines(rows, ("codec", "condition", "deflicker"),
                               lambda r: (r["codec"], r["condition"], "on" if r["deflicker"] else "off"))
    write_text(md_path, "\n".join(lines) + "\n" + NOTES)
    return [csv_path, md_path]


def run(args) -> list[Path]:
    quick = bool(getattr(args, "quick", False))
    rows = evaluate(speeds=(2.5,) if quick else (1.0, 2.5, 4.0), groups=("fixed",) if quick else ("fixed", "fluid"),
                    conditions=CONDITIONS[:1] + CONDITIONS[3:4] if quick else CONDITIONS,
                    codec_conditions=("gain noise 0.5 %",) if quick else CODEC_CONDITIONS)
    command = "selfimitate reproduce flicker" + (" --quick" if quick else "")
    return write(rows, Path(args.out), command)
