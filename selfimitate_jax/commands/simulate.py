"""Simulate a DARwIn-OP demonstration episode and save it as an .npz (and optionally an mp4 preview).

The demonstrator performs the actions of the paper's Table 3 in MJX; the observer's head camera is
rendered by MuJoCo at 160x120 grayscale, 30 fps; the 20 joint angles are recorded at the same 30 Hz.

The .npz holds: frames (T,120,160) uint8, joints (T,20) float32 rad (columns = joint_names), labels (A,),
starts/ends (A,) first/last frame of each action's commanded motion, fps, plus commanded (T,20),
moving (T,), qpos (T,27), torso_height (T,), torso_tilt (T,) and spec (JSON).

Episodes are cached by their configuration (noise is added on the way out), so a rerun is instant.

examples:
  selfimitate simulate --actions all --speed 1.0 --group fixed --out ep.npz
  selfimitate simulate --actions RAR180,RAL180,RKE --speed 2.5 --group fluid --noise 0.01 \\
      --out ep.npz --preview ep.mp4
  selfimitate simulate --actions all --speed 2.5 --pause 0.3 --pause-max 3 --seed 1 --out ep.npz
  selfimitate simulate --actions all --speed 1.0 --speed-max 4.0 --group fluid --seed 1 --out ep.npz
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from selfimitate_jax.errors import InputError

NAME = "simulate"
HELP = "simulate a DARwIn-OP demonstration episode (MJX + observer camera) into an .npz"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--actions", required=True, metavar="LIST",
                   help="comma-separated Table 3 labels in the order performed (e.g. RAR180,RAL180), or "
                        "'all' for the 30 in Table 3 order; a 'lower' action must follow its 'raise'")
    p.add_argument("--speed", type=float, required=True, metavar="RAD_S",
                   help="peak joint speed in rad/s (> 0; the paper uses 1.0, 2.5 and 4.0); a move too "
                        "short to reach it within its velocity ramps peaks lower, and the command "
                        "names those actions")
    p.add_argument("--group", choices=("fixed", "fluid"), default="fixed",
                   help="'fixed': 1.0 s (or --pause) still between actions; 'fluid': no pause "
                        "(default: fixed)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the sensor noise and of --shuffle (default: 0)")
    p.add_argument("--noise", type=float, default=0.0, metavar="STD",
                   help="Gaussian sensor noise std on the [0,1] intensity scale (default: 0)")
    p.add_argument("--shuffle", action="store_true",
                   help="perform the actions in a seeded random order of raise/lower pairs")
    p.add_argument("--speed-max", type=float, default=None, metavar="RAD_S",
                   help="draw each action's peak speed uniformly from [speed, speed-max] rad/s, seeded by "
                        "--seed (a demonstrator who does not keep one pace)")
    p.add_argument("--pause", type=float, default=None, metavar="S",
                   help="seconds still between actions in the fixed group (default: 1.0)")
    p.add_argument("--pause-max", type=float, default=None, metavar="S",
                   help="with --pause, draw each pause uniformly from [pause, pause-max] s, seeded by "
                        "--seed (a demonstrator who does not keep time)")
    p.add_argument("--out", type=Path, required=True, metavar="PATH.npz",
                   help="output episode file (written atomically: nothing partial is left on failure)")
    p.add_argument("--preview", type=Path, default=None, metavar="PATH.mp4",
                   help="also write an mp4 of the observer's view")
    p.add_argument("--no-cache", action="store_true",
                   help="simulate even if the episode is cached (and do not cache it)")


def parse_actions(text: str) -> tuple[str, ...]:
    from selfimitate_jax.sim import ACTION_LABELS

    if text.strip().lower() == "all":
        return ACTION_LABELS
    labels = tuple(s.strip() for s in text.split(",") if s.strip())
    if not labels:
        raise InputError("--actions is empty; valid labels: " + ",".join(ACTION_LABELS))
    return labels


#: Containers OpenCV writes the preview's mp4v video into ("": an .mp4 without the suffix).
PREVIEW_SUFFIXES = (".mp4", ".m4v", ".mov", ".avi", ".mkv", "")


def write_preview(frames, path: Path, fps: float, fourcc: str = "mp4v") -> Path:
    """A video of grayscale frames (OpenCV writer; each frame's grey level in B, G and R, as a colour
    camera's file holds it), written atomically. ``fourcc``: OpenCV's code of the encoder (default
    mp4v, the preview's); the container follows ``path``'s suffix (``.mp4`` when it has none)."""
    import cv2

    from selfimitate_jax.io import atomic_path

    with atomic_path(path, suffix=Path(path).suffix or ".mp4") as tmp:
        height, width = frames.shape[1:]
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*fourcc), fps, (width, height))
        if not writer.isOpened():
            raise InputError(f"OpenCV cannot write {fourcc} video at {path}")
        try:
            for frame in frames:
                writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
        finally:
            writer.release()
        # OpenCV opens a writer for some names it then cannot fill (an image suffix: one warning a frame
        # on stderr, a file of no video): read the first frame back before the file takes the name.
        cap = cv2.VideoCapture(str(tmp))
        readable = cap.isOpened() and cap.read()[0]
        cap.release()
        if len(frames) and not readable:
            raise InputError(f"OpenCV wrote no readable {fourcc} video at {path} (its suffix "
                             f"{Path(path).suffix!r}); name it .mp4 or .avi")
    return path


def capped_speed_note(schedule, speed) -> str | None:
    """One line naming the actions whose moves are too short to reach ``speed`` (one for all, or one per
    action) (None if all do)."""
    from selfimitate_jax.sim.actions import RAMP_TIME

    peaks = schedule.peak_speeds()
    asked = np.broadcast_to(np.asarray(speed, np.float64), peaks.shape)
    slow = [(label, p) for label, p, a in zip(schedule.labels, peaks, asked) if p < a * (1 - 1e-6)]
    if not slow:
        return None
    shown = ", ".join(f"{label} {p:.2f}" for label, p in slow[:6]) + (" ..." if len(slow) > 6 else "")
    target = f"{float(asked[0]):g} rad/s" if np.ndim(speed) == 0 else "their own speeds"
    return (f"note: {len(slow)} of {len(peaks)} actions peak below {target} (rad/s: {shown}): "
            f"a move of d rad with its two {RAMP_TIME:g} s velocity ramps cannot exceed d / {RAMP_TIME:g} s")


def run(args: argparse.Namespace) -> int:
    from selfimitate_jax.io import check_writable
    from selfimitate_jax.sim import EpisodeSpec, save_episode, simulate
    from selfimitate_jax.sim.model import load_model

    spec = EpisodeSpec(parse_actions(args.actions), args.speed, args.group, seed=args.seed,
                       noise=args.noise, shuffle=args.shuffle, pause=args.pause, pause_max=args.pause_max,
                       speed_max=args.speed_max)
    schedule = spec.schedule()  # reject bad orders before any long work
    check_writable(args.out)
    if args.out.suffix.lower() != ".npz":  # `segment` and `learn` read an episode by its suffix
        raise InputError(f"--out {args.out}: an episode is an .npz archive, read as one by its suffix; "
                         f"name it {args.out.with_suffix('.npz').name}")
    if args.preview is not None:
        if args.preview.suffix.lower() not in PREVIEW_SUFFIXES:
            raise InputError(f"--preview {args.preview}: the preview is an mp4v video; name it "
                             f"{' / '.join(s for s in PREVIEW_SUFFIXES if s)} (no suffix: .mp4)")
        check_writable(args.preview, outputs=[args.out])
    load_model()  # a missing or broken asset fails here, in one line
    episode = simulate(spec, cache=not args.no_cache, progress=True)
    save_episode(episode, args.out)
    gaps = spec.pauses()
    paused = "" if gaps is None or not len(gaps) else (
        f", pauses {gaps[0]:g} s" if spec.pause_max is None else f", pauses {gaps.min():.2f}-{gaps.max():.2f} s")
    speeds = spec.speeds()
    pace = f"{spec.speed}" if np.ndim(speeds) == 0 else f"{np.min(speeds):.2f}-{np.max(speeds):.2f}"
    print(f"wrote {args.out}: {episode.num_frames} frames ({episode.num_frames / episode.fps:.1f} s), "
          f"{len(episode.labels)} actions, speed {pace} rad/s, group {spec.group}{paused}")
    capped = capped_speed_note(schedule, speeds)
    if capped:
        print(capped)
    if args.preview is not None:
        write_preview(episode.frames, args.preview, episode.fps)
        print(f"wrote {args.preview}")
    return 0
