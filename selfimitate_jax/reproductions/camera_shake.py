"""Held-out camera shake: the Table 3 episodes seen by an observer whose head moves a little, segmented
with the defaults, without and with ``selfimitate segment --stabilize``, in the scene's bare room and in
one with texture.

The demonstrator's recorded motion (``Episode.qpos``) is re-rendered with the observer's head pan and
tilt moving frame by frame (``sim.render_frames(..., head=)``):

- **steady**: the head still;
- **servo jitter**: pan and tilt each off by an independent Gaussian angle every frame, of standard
  deviation 0.088°, one position step of the DARwIn-OP's MX-28 servos (4096 per turn): a servo holding
  its position hunts by about a step;
- **sway**: pan 0.5°·sin(2π·0.3 t + 1) and tilt 0.5°·sin(2π·0.5 t), the slow sway of a robot standing.

Every frame is rendered with 4 × 4 samples per pixel (``supersample=4``), as a camera's pixel integrates
the light over its area: with one sample at each pixel's centre (the scene's own setting, Table 3's
frames) a shake of a hundredth of a pixel flips whole rows of edge pixels at once. Rooms: **bare** (the
scene: plain wall and floor) and **textured** (``sim.load_model(textured=True)``: a marked wall and a
tiled floor). Sensor noise σ = 0.01 (seed 0) on the 160×120 frames as in Table 3. The shake's seed is
fixed (7), the same for every episode and room. Also, on the fixed 2.5 rad/s episode in the textured
room: servo jitter of other sizes, to show where the defaults start to see it.

Writes results/camera_shake.csv (one row per room, shake, stabiliser setting and episode) and
results/camera_shake.md.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

NAME = "camera_shake"
HELP = "Inc-KSFA when the observer's head jitters or sways, without and with --stabilize; bare and textured room"

NOISE, SEED, MARGIN, SHAKE_SEED = 0.01, 0, 3, 7
SUPERSAMPLE = 4
SERVO_STEP_DEG = 360.0 / 4096  # 0.088°: one MX-28 position step
SWAY_DEG = 0.5
#: (name, kind, amplitude °)
SHAKES = (("steady", "steady", 0.0), ("servo jitter 0.088°", "jitter", SERVO_STEP_DEG),
          ("sway 0.5°", "sway", SWAY_DEG))
#: jitter sizes on the fixed 2.5 rad/s episode, textured room (the 0.088° row is in the main grid)
JITTER_SIZES = (0.01, 0.02, 0.05, 0.2)
ROOMS = ("bare", "textured")
FIELDS = ("room", "shake", "amplitude_deg", "stabilize", "group", "speed", "acc_start", "acc_end", "f1",
          "err_start", "err_end", "segments", "actions", "frames", "failed", "median_shift_px", "max_shift_px",
          "shift_error_px")


def head_motion(kind: str, amplitude_deg: float, num_frames: int, fps: float = 30.0,
                seed: int = SHAKE_SEED) -> np.ndarray:
    """``(T, 2)`` head pan and tilt (radians) of a shake: ``steady``, ``jitter`` (independent Gaussian,
    standard deviation ``amplitude_deg``, each frame) or ``sway`` (pan at 0.3 Hz, tilt at 0.5 Hz, peak
    ``amplitude_deg``)."""
    a, t = math.radians(amplitude_deg), np.arange(num_frames) / fps
    if kind == "steady":
        return np.zeros((num_frames, 2))
    if kind == "jitter":
        return a * np.random.default_rng(seed).standard_normal((num_frames, 2))
    if kind == "sway":
        return a * np.stack([np.sin(2 * np.pi * 0.3 * t + 1.0), np.sin(2 * np.pi * 0.5 * t)], axis=1)
    raise ValueError(f"unknown shake {kind!r}")


def torso_point(model, qpos: np.ndarray) -> np.ndarray:
    """The demonstrator's torso centre (world, m) in the pose ``qpos``."""
    import mujoco

    from selfimitate_jax.sim.model import TORSO

    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    return data.xpos[model.body(TORSO).id].copy()


def evaluate(speeds=(1.0, 2.5, 4.0), groups=("fixed", "fluid"), rooms=ROOMS, shakes=SHAKES,
             jitter_sizes=JITTER_SIZES, progress=True) -> list[dict]:
    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.metrics import score_segments
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, add_sensor_noise, load_model, render_frames, simulate
    from selfimitate_jax.sim.render import head_shift

    eps = [simulate(EpisodeSpec(ACTION_LABELS, s, g, noise=0.0, seed=SEED), progress=progress)
           for g in groups for s in speeds]
    runs = [(room, shake, ep) for room in rooms for shake in shakes for ep in eps]
    extra = [e for e in eps if (e.spec.group, e.spec.speed) == ("fixed", 2.5)]
    if "textured" in rooms:
        runs += [("textured", (f"servo jitter {a:g}°", "jitter", a), ep) for a in jitter_sizes for ep in extra]
    rows = []
    models = {room: load_model(textured=room == "textured") for room in rooms}
    with pbar(total=len(runs), enabled=progress, desc="camera shake", unit="episode") as bar:
        for room, (name, kind, amp), ep in runs:
            head = head_motion(kind, amp, len(ep.qpos))
            frames = render_frames(models[room], ep.qpos, supersample=SUPERSAMPLE,
                                   head=None if kind == "steady" else head)
            frames = add_sensor_noise(frames, NOISE, SEED)
            true_shift = head_shift(models[room], head, torso_point(models[room], ep.qpos[0]))
            true_shift -= true_shift[0]  # the stabiliser's reference is the first frame
            for steady in (False, True):
                res = segment_frames(frames, stabilize=steady, progress=False)
                sc = score_segments(res["segments"], ep.starts, ep.ends, margin=MARGIN)
                row = dict(room=room, shake=name, amplitude_deg=amp, stabilize=steady, group=ep.spec.group,
                           speed=ep.spec.speed, acc_start=sc.acc_start, acc_end=sc.acc_end, f1=sc.f1,
                           err_start=sc.err_start, err_end=sc.err_end, segments=len(res["segments"]),
                           actions=len(ep.starts), frames=len(frames), failed="", median_shift_px="", max_shift_px="",
                           shift_error_px="")
                if steady:
                    rep = res["stabilize"]
                    err = np.asarray(rep["shift"]) - true_shift
                    row.update(failed=rep["failed"], median_shift_px=rep["median_shift_px"],
                               max_shift_px=rep["max_shift_px"],
                               shift_error_px=float(np.median(np.hypot(err[:, 0], err[:, 1]))))
                rows.append(row)
            bar.update(1)
    return rows


def summary(rows: list[dict]) -> list[dict]:
    """Means over the episodes of each (room, shake, stabilize)."""
    from selfimitate_jax.reproductions._heldout import mean_by

    return mean_by(rows, ("room", "shake", "stabilize"))


NOTES = """
## Notes

- Nothing was chosen here: the segmentation defaults are Table 3's, and the stabiliser's settings
  (`frames.stabilize_frames`: corners, tracking window, the 0.3-pixel agreement, renewal after 30
  failures) were set on the fixed 2.5 rad/s episode in both rooms, before the other five episodes
  were scored.
- **The defaults see shake as motion.** A shake moves every edge of the picture; in the pauses nothing
  else moves, and ζ is measured against the pauses' own level. On the fixed 2.5 rad/s episode in the
  textured room (steady: 93.22 / 87.85 / 0.902, score 1.807, 31 segments) servo jitter of 0.01° (0.025
  pixels of 160) already adds segments (33; its score, 1.828, is no lower), 0.02° splits it more (36,
  1.747) and 0.05° (0.13 pixels) breaks the stream (44 segments for 30, 1.607); one servo step (0.088°)
  and the slow sway leave little of Table 3 (scores 0.44–1.23 over the six episodes). The jitter,
  independent each frame, turns the picture's motion back from frame to frame, and the reversal cue
  splits it: at one servo step 290 and 267 segments for 180 (bare, textured room), so more actions are
  matched by some piece (starts 70.4 and 57.7 %) while F1 stays at 0.54 and 0.44; with the cue off
  (`--reversal -1`, the same frames) 153 and 125 segments, the fluid episodes merged, and starts of
  36.9 and 28.5 % (scores 0.659 and 0.526 against 1.228 and 1.002; on the AVX-512 host of README's
  "Across machines" 158 and 124 segments, starts 35.8 and 29.0 % against 68.8 and 57.1 %). The slow
  sway it hardly changes (146 and 114 segments, 144 and 110 with the cue off; on that host 144 and
  110, and 142 and 107).
- **`--stabilize`** tracks corners of the first frame (pyramidal Lucas–Kanade), keeps the tracks that
  agree within 0.3 pixels of their median displacement (those on the demonstrator's moving parts do
  not) and warps each frame back by their mean. The reference stays the first frame, so its errors do
  not add up over the stream (registering each frame to the previous steadied one, tried first, was off
  by 2.5–3.5 pixels RMS over the fixed 2.5 rad/s episode, up to 9). It brings the shaken episodes back
  to 1.70–1.76 (steady 1.769–1.790), and every jitter size on the fixed 2.5 rad/s episode to 1.79–1.80
  (at 0.01° below the 1.828 it scores without). What it leaves is a median 0.04 pixels of the jitter,
  about the size the defaults begin to see: the fixed 1.0 rad/s episode, with the most frames of pause,
  splits a little more (textured and bare room: under the sway 41 and 40 segments for 30, the jitter
  38 and 40, against 37 and 36 steady).
- In the textured room the stabiliser works on the wall and the floor (about 170 corners): it never
  fails, and with the head still the shifts it finds are at most 0.03 pixels. The shift error under
  the sway (0.10 pixels) is measured at the demonstrator's torso, nearer than the wall: the camera
  travels a little round the neck's pivot (parallax), and a rotation moves the picture's edges about
  30 % more than its centre (perspective), which a translation does not undo. A homography (tried
  with stage 1's decision rule, textured room, fixed 2.5 rad/s: score 1.78 against 1.72 with a
  translation) would, but in the bare
  room, with corners only on the demonstrator, it was worse (1.57 against 1.77), so the stabiliser fits
  a translation.
- **In the bare room it is misled by the demonstrator.** The plain wall and floor have no corners;
  the ~30 it finds are on the demonstrator, and while it moves as a whole (squats, kicks that shift
  the weight, the bow) the agreeing tracks follow its body: 13–15 % of the frames are not registered
  and the shift it applies reaches 16 pixels (the 10 %-of-width limit) with the head still. On the
  fixed 2.5 rad/s episode, steady head, every frame off by more than a pixel (373, on both hosts of
  README's "Across machines") lies in or just after SQD, SQU, RKE and LKE (38, 59, 138, 138).
  Renewing the reference after 30 failures, there in the middle of such a motion, adds to it (without
  renewal: 253 frames, at most 6.7 pixels; with it 11 renewals, at most 13.5). The scores hold all the same
  (those frames are inside actions, which they do not split), but the shifts there are not the
  camera's; `segment` warns of the frames it could not steady.
- With the head steady, `--stabilize` changes the scores by at most 0.006 (bare 1.7904 → 1.7847,
  textured 1.7689 → 1.7707). It costs about 1 ms a 160×120 frame on one CPU core (the rest of the conversion:
  0.06 ms). It is off by default, so that the paper's setting (Table 3) is computed on the frames as
  they are.
- The motion is the recorded one (no new physics); only the picture changes.
- Made on Table 3's host (the EPYC without AVX-512 of README's "Across machines", on an empty episode
  cache); the cue-off comparisons were re-measured there on the same frames (steadied, the cue scores
  +0.011 to +0.108 above the rule without it on the six main rows, −0.004 to +0.050 on the jitter
  steps), and the 373 and 253 frames off by more than a pixel (with and without renewal) counted again:
  the same as on the AVX-512 host. The homography and previous-frame registration trials and the
  comparisons with stage 1's rule were made earlier, on the AVX-512 host.
"""


def write(rows: list[dict], out: Path, command: str) -> list[Path]:
    from selfimitate_jax.io import write_rows_csv, write_text
    from selfimitate_jax.reproductions._heldout import per_episode_lines, rounded

    rows = rounded(rows)  # as the CSV holds them: the report is the same made from a run or from its CSV
    out.mkdir(parents=True, exist_ok=True)
    # the CSV's 4 decimals, so that the report made from the committed CSV is this one to the byte
    rows = [{k: round(v, 4) if isinstance(v, float) else v for k, v in r.items()} for r in rows]
    csv_path, md_path = write_rows_csv(out / "camera_shake.csv", rows, FIELDS), out / "camera_shake.md"
    steadied: dict = {}
    for r in rows:
        if r["stabilize"]:
            steadied.setdefault((r["room"], r["shake"]), []).append(r)
    lines = [
        "# Held-out camera shake — Inc-KSFA when the observer's head moves",
        "",
        f"Command: `{command}`",
        "",
        "The Table 3 episodes (30 actions × 1.0 / 2.5 / 4.0 rad/s × fixed / fluid), their recorded motion "
        f"re-rendered with the observer's head moving (module docstring), {SUPERSAMPLE} × {SUPERSAMPLE} "
        f"samples per pixel, sensor noise σ = {NOISE} (seed {SEED}) on the 160×120 frames, the package "
        f"defaults, scored as Table 3 (F1 within ±{MARGIN} frames). **stabilize**: `segment --stabilize`. "
        "shift error: the stabiliser's median distance (pixels of 160×120) from the shift the head motion "
        "gives the demonstrator's torso in the picture (`sim.render.head_shift`); not steadied: the frames "
        "it could not register (each kept the shift before it); largest shift: the largest it applied.",
        "",
        "| room | head | stabilize | start % | end % | F1@±3 | score | shift error (px) | not steadied % | "
        "largest shift (px) | segments (true 30): fixed 1.0, 2.5, 4.0, fluid 1.0, 2.5, 4.0 rad/s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary(rows):
        on = steadied.get((s["room"], s["shake"])) if s["stabilize"] else None
        cells = (f"{np.median([r['shift_error_px'] for r in on]):.3f} | "
                 f"{100 * sum(r['failed'] for r in on) / sum(r['frames'] for r in on):.1f} | "
                 f"{max(r['max_shift_px'] for r in on):.1f}") if on else "– | – | –"
        lines.append(f"| {s['room']} | {s['shake']} | {'on' if s['stabilize'] else 'off'} | "
                     f"{s['acc_start']:.2f} | {s['acc_end']:.2f} | {s['f1']:.3f} | {s['score']:.4f} | {cells} | "
                     f"{', '.join(map(str, s['segments']))} |")
    lines += per_episode_lines(rows, ("room", "head", "stabilize"),
                               lambda r: (r["room"], r["shake"], "on" if r["stabilize"] else "off"))
    write_text(md_path, "\n".join(lines) + "\n" + NOTES)
    return [csv_path, md_path]


def run(args) -> list[Path]:
    quick = bool(getattr(args, "quick", False))
    rows = evaluate(speeds=(2.5,) if quick else (1.0, 2.5, 4.0), groups=("fixed",) if quick else ("fixed", "fluid"),
                    shakes=SHAKES[1:2] if quick else SHAKES, jitter_sizes=() if quick else JITTER_SIZES,
                    rooms=("textured",) if quick else ROOMS)
    command = "selfimitate reproduce camera_shake" + (" --quick" if quick else "")
    return write(rows, Path(args.out), command)
