"""Segment a frame stream into action episodes online with Inc-KSFA and its significance ratio ζ.

INPUT is an episode .npz (``frames`` (T,H,W[,3]) uint8 or float in [0,1]; ``starts``/``ends`` if it has
ground truth, as written by ``selfimitate simulate``; ``times_ms`` (T,) if its frames have times, each
frame's in milliseconds, placed on the camera's clock as a video's) or a video file OpenCV can read (any
size), or a feature stream (.dat/.txt/.csv/.npy: joint angles or any (T, C) signal, a time column being
the frames' times, not a channel: --time-column; see selfimitate_jax.streams; a stream that repeats
most of its values exactly, as a robot's joint log does, is told on stderr the rule chosen for one). Every
frame input is converted the same way (grayscale, INTER_AREA resize to the Inc-KSFA frame size, [0,1]).
INPUT ``-`` (standard input) or a named pipe is read to its end into a temporary file, taken by its
first bytes as an .npz, an .npy, a text stream or a video (said on stderr; the JSON names INPUT as
given); a stream's rate then comes from --fps, a comment or its time column (no sidecar beside it).
With --live, INPUT is a camera (an index, a device), a URL or a video file, segmented as its frames
come, each decision a JSON line when it is made (selfimitate_jax.live).

The JSON written holds ``segments`` ([[start, end], ...] inclusive frame indices), the frames at which
each start and end was decided online, the ζ series, the settings used (frame size, dictionary, rank,
σ, τ, ...), the dictionary counters, for a video the frames read and the frames its container reports
(fewer read: decoding stopped early, also said on stderr), the frames' global brightness (``brightness``:
each frame's gain against a reference frame and its frame-to-frame change; a flickering picture is said on
stderr, and --deflicker divides it out), and — for an .npz with ground truth — the
metrics (accuracy of starts and ends, |error| in frames, F1 within ±3 frames, detection latency).

Defaults are the values chosen once for all episodes (see results/segmentation_calibration.md for how);
the third example is the rule for a noisier camera (results/table3.md). They were chosen at 30 fps: frames
of a faster camera are averaged in groups of round(fps / 30) (a 60 fps video: pairs) and the defaults'
frame counts scaled to the rate then seen (selfimitate_jax.rate); segments, decision frames and metrics
stay in the input's frames, ζ has one value per group. Frames that repeat the one before them exactly (a
10 fps camera's file at 30 fps repeats each picture three times; a recorder pads the frames it dropped)
are held frames in a live camera's picture, whose noise changes almost every value between pictures,
and in any picture that changes only every k > 2 frames: each is blended from the pictures either side
(said on stderr; the JSON's ``repeats`` counts them: results/repeated_frames.md). In a picture without
noise at the file's pace a copy is a still scene, and stays. In a video file, whose lossy encoder codes
such copies again, a frame that nearly repeats the one before while the scene moves on both sides is
blended too (results/lossy_copies.md). A video whose frames come unevenly in time (a variable frame
rate: a phone or a recorder that dropped frames and wrote the others with their own times) is placed on
its camera's clock, the missing frames blended from the frames either side, and segmented at the
clock's rate (said on stderr; the JSON's ``clock`` says what was done: results/variable_rate.md); for
every video the JSON's ``segment_times`` gives each segment in seconds. --native-rate keeps every frame
as it is and the counts as stated; --fps overrides the rate a video or .npz gives.

examples:
  selfimitate segment ep.npz --out seg.json
  selfimitate segment demo.mp4 --tau 0.3 --sigma 0.05 --out seg.json
  selfimitate segment noisy.mp4 --tau 0.2 --noise-gate 4 --smooth 2 --join-gap 16 --out seg.json
  selfimitate segment phone_60fps.mp4 --out seg.json
  selfimitate segment far_camera.mp4 --crop 640,200,640,480 --out seg.json
  selfimitate segment robot_head.mp4 --stabilize --out seg.json
  selfimitate segment lab_lights.mp4 --deflicker --out seg.json
  selfimitate segment walk.csv --fps 30 --units deg --out seg.json
  selfimitate segment robot_joints.csv --tau 0.002 --min-gap 1 --lags 1 --out seg.json
  ffmpeg -i cam.mp4 -f matroska - | selfimitate segment - --out - | jq .segments
  selfimitate segment 0 --live --out seg.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from selfimitate_jax.commands._segment_say import (
    say_bridge_gaps, say_brightness, say_clock, say_rate, say_repeats, say_too_short, say_upscaled)
from selfimitate_jax.errors import InputError
from selfimitate_jax.io import check_file, npz_frame_rate, read_npz, write_text

NAME = "segment"
HELP = "segment frames (episode .npz or video) into actions online with Inc-KSFA (ζ > τ)"

CHUNK = 256  # frames per compiled call (progress granularity); the state carries across chunks


def add_arguments(p: argparse.ArgumentParser) -> None:
    from selfimitate_jax import boundaries, ksfa, streams

    kp, bp = ksfa.default_params(), boundaries.default_params()
    so = streams.StreamSegmentOptions()
    p.add_argument("input", type=Path, metavar="INPUT",
                   help="episode .npz, video file or feature stream (.dat/.txt/.csv/.npy); '-': standard "
                        "input (a pipe, read to its end first)")
    # None = not given: frames and feature streams have their own defaults (a stream's are pinned)
    p.add_argument("--tau", type=float, default=None,
                   help=f"threshold τ on ζ (default: {float(bp.tau):g}; a feature stream's {so.tau:g})")
    p.add_argument("--sigma", type=float, default=None,
                   help=f"RBF kernel width σ, RMS pixel difference in [0,1] units, or for a feature "
                        f"stream RMS per-channel difference of the stream divided by its RMS amplitude "
                        f"(default: {float(kp.sigma):g}; a feature stream's {so.sigma:g})")
    p.add_argument("--noise-gate", type=float, default=None,
                   help=f"ζ must also exceed this many times its running level in stillness "
                        f"(default: {float(bp.noise_gate):g}; a feature stream's {so.noise_gate:g}; for "
                        f"camera noise σ ≳ 0.02, {boundaries.noisy_camera_flags()} holds better: "
                        "results/table3.md)")
    p.add_argument("--hysteresis", type=float, default=None,
                   help=f"low level = this fraction of the high level max(τ, noise gate · ν); an "
                        f"action ends below it "
                        f"(default: {float(bp.hysteresis):g}; a feature stream's {so.hysteresis:g})")
    p.add_argument("--min-duration", type=int, default=None, metavar="FRAMES",
                   help=f"a start is confirmed after ζ stays this many frames above the low level "
                        f"(default: {int(bp.min_duration)}; a feature stream's {so.min_duration_s:g} s)")
    p.add_argument("--min-gap", type=int, default=None, metavar="FRAMES",
                   help=f"an end is confirmed after ζ stays this many frames below the low level "
                        f"(default: {int(bp.min_gap)}; a feature stream's {so.min_gap_s:g} s)")
    p.add_argument("--smooth", type=int, default=None, metavar="FRAMES",
                   help=f"decide on the mean ζ over this many frames (default: {int(bp.smooth)}, per-frame ζ)")
    p.add_argument("--join-gap", type=int, default=None, metavar="FRAMES",
                   help=f"an action starting within this many frames of the last one's end shares its "
                        f"boundary (default: {int(bp.join_gap)}; a feature stream's {so.join_gap_s:g} s); a "
                        f"shorter pause is read as a fluid boundary: 0 for a demonstrator who always "
                        f"holds still between actions, even briefly (results/pauses.md)")
    p.add_argument("--onset-gate", type=float, default=None,
                   help=f"a start is traced back from the crossing while ζ stays above this many times "
                        f"its running level in stillness (default: {float(bp.onset_gate):g}; a feature "
                        f"stream's {so.onset_gate:g})")
    p.add_argument("--start-lead", type=int, default=None, metavar="FRAMES",
                   help=f"a start after a pause is reported this many frames before the traced-back one: "
                        f"the first frames of a motion that starts on a velocity ramp change the picture "
                        f"less than the noise (default: {int(bp.start_lead)}; a feature stream's 0)")
    p.add_argument("--reversal", type=float, default=None, metavar="COS",
                   help=f"a dip of ζ shorter than the minimum gap is an end where the picture's motion "
                        f"turns back across it (cosine of successive frame differences below COS; "
                        f"default: {float(bp.reversal):g}, chosen by `selfimitate reproduce reversal_calibration`; "
                        f"-1: off; not for feature streams, which have no picture and run with it off)")
    p.add_argument("--bridge", type=float, default=None, metavar="FACTOR",
                   help=f"a start after a gap longer than the join gap continues the action before it when "
                        f"the picture never rested in the gap: its change over {boundaries.BRIDGE_LAG} frames "
                        f"(at 30 fps; scaled with the rate; a change of the whole picture's brightness is no "
                        f"change) stayed above FACTOR × its level in stillness (a "
                        f"kick's quiet middle: results/table3.md; default: {float(bp.bridge):g}, off; not for "
                        f"feature streams)")
    p.add_argument("--bridge-rest", type=int, default=None, metavar="FRAMES",
                   help=f"still-picture frames in a row that make a gap a rest, not bridged "
                        f"(default: {int(bp.bridge_rest)})")
    p.add_argument("--native-rate", action="store_true",
                   help="segment every frame with the frame counts as stated, whatever the frame rate "
                        "(default: frames of a camera at 45 fps or more are averaged in groups of "
                        "round(fps / 30), and the defaults' frame counts, stated at 30 fps, are scaled to "
                        "the rate seen, and frames that repeat the one before them, held by a slower "
                        "camera or a recorder (in a video also those its encoder coded again), are blended "
                        "from the pictures either side, and a video of a variable frame rate is placed on its "
                        "camera's clock; counts you give are in the input's frames)")
    p.add_argument("--crop", default=None, metavar="X,Y,W,H",
                   help="segment only this region of each frame (pixels of the input: left, top, width, "
                        "height), resized to the Inc-KSFA frame size; for a demonstrator that fills "
                        "little of the picture (results/camera_placement.md). Default: the whole frame")
    p.add_argument("--stabilize", action="store_true",
                   help="steady a camera that shakes (a robot's head, a hand) before segmenting: each "
                        "frame registered to a fixed reference by tracked corners and warped back; the "
                        "defaults see 0.02° of shake as motion (results/camera_shake.md). Default: off")
    p.add_argument("--deflicker", action="store_true",
                   help="divide each frame by its global brightness gain against a reference frame (the "
                        "median over its mid-grey pixels), against flickering lights and auto-exposure; "
                        "the defaults see a 0.5 %% frame-to-frame flicker as motion "
                        "(results/flicker.md). Default: off (the gain is measured and reported either way)")
    p.add_argument("--live", action="store_true",
                   help="segment INPUT as its frames come: a camera index (0), a device (/dev/video0), a URL "
                        "or a video file; each start and end is one JSON line on stdout when it is decided "
                        "(stderr with --out -), Ctrl-C ends it, and --out gets the JSON "
                        "(selfimitate_jax.live). Held copies are not blended nor frame times placed on a "
                        "clock, which need frames not yet seen; --stabilize is not taken")
    p.add_argument("--margin", type=int, default=None, metavar="FRAMES",
                   help="F1 tolerance in the input's frames (default: ±0.1 s, 3 frames at 30 fps)")
    p.add_argument("--out", type=Path, required=True, metavar="SEG.json",
                   help="output JSON ('-': standard output, the summary line then on stderr)")
    g = streams.add_stream_arguments(p, fps_help="; for a video or an episode .npz, the rate it was "
                                     "recorded at, in place of what the file says (a video that says none: 30)")
    g.add_argument("--lags", type=int, default=None, metavar="N",
                   help="frames 0.2 s apart stacked into one feature vector (a short stretch of motion, "
                        f"not a pose; default: {streams.StreamSegmentOptions().lags}; 1: none; a robot's "
                        "joint log: results/joint_streams.md)")


# Each flag that sets a value of the Inc-KSFA kernel or the decision rule: what it must be. None = not given.
FLAG_RULES = {
    "tau": ("a finite number ≥ 0", lambda v: v >= 0),
    "sigma": ("a finite number > 0", lambda v: v > 0),
    "noise_gate": ("a finite number ≥ 0", lambda v: v >= 0),
    "hysteresis": ("a number in (0, 1]", lambda v: 0 < v <= 1),
    "min_duration": ("at least 1 frame", lambda v: v >= 1),
    "min_gap": ("at least 1 frame", lambda v: v >= 1),
    "smooth": ("1 to 30 frames", lambda v: 1 <= v <= 30),
    "join_gap": ("at least 0 frames", lambda v: v >= 0),
    "onset_gate": ("a finite number ≥ 0", lambda v: v >= 0),
    "start_lead": ("0 to 30 frames", lambda v: 0 <= v <= 30),
    "reversal": ("a cosine in [-1, 1]", lambda v: -1 <= v <= 1),
    "bridge": ("a finite factor ≥ 0 (0: off)", lambda v: v >= 0),
    "bridge_rest": ("at least 1 frame", lambda v: v >= 1),
}
RULE_FLAGS = tuple(k for k in FLAG_RULES if k != "sigma")  # the decision rule's: boundaries.make_params'
# rule flags for frame inputs only (the picture's cues)
FRAME_RULE_FLAGS = ("reversal", "bridge", "bridge_rest")


def load_input(path: Path, size: tuple[int, int] | None = None, stats: dict | None = None,
               crop: tuple[int, int, int, int] | None = None, stabilize: bool = False,
               deflicker: bool = False) -> tuple[np.ndarray, dict | None, float]:
    """Inc-KSFA's input ``(T, height·width)`` (:func:`selfimitate_jax.frames.preprocess` to ``size``,
    default the Inc-KSFA frame size, steadied where ``stabilize``, of the region ``crop`` = (x, y,
    width, height) where given, brightness-normalised where ``deflicker``), the ground truth dict
    (starts, ends, labels) or None, and the frame rate. A video is converted chunk by chunk as it is
    read (never held at its own size); its frame counts go to ``stats``
    (:func:`selfimitate_jax.frames.iter_video`), and ``fps_reported``: whether
    its container gives a frame rate (where it does not, 30 is returned); the stabiliser's report to
    ``stats["stabilize"]``, the gains measured (:func:`selfimitate_jax.frames.gain_report`) to
    ``stats["brightness"]``, the input's frame size (width, height) to ``stats["source_size"]``."""
    from selfimitate_jax import frames as fr
    from selfimitate_jax import ksfa

    size = size or ksfa.default_config().frame_size

    check_file(path, "input")  # not a folder: an episode .npz, a video or a stream file
    if path.suffix.lower() == ".npz":
        data, names = read_npz(path, what="an episode .npz",
                               keys=("frames", "starts", "ends", "labels", "fps", "times_ms"))
        if "frames" not in data:
            raise InputError(f"{path} has no 'frames' array (keys: {', '.join(names)})")
        frames = np.asarray(data["frames"])
        truth = None
        if "starts" in data and "ends" in data:
            from selfimitate_jax.metrics import check_ground_truth

            starts, ends, labels = check_ground_truth(data["starts"], data["ends"], data.get("labels"),
                                                      len(frames), path)
            truth = {"starts": starts.tolist(), "ends": ends.tolist(), "labels": labels}
        times = _frame_times(data["times_ms"], len(frames), path) if "times_ms" in data else None
        if "fps" in data:
            fps = npz_frame_rate(data["fps"], path)
        elif times is not None and len(times) > 1:  # the rate the times show
            from selfimitate_jax.rate import clock

            fps = round(clock(times).fps, 6)
        else:
            fps = 30.0
        if stats is not None and times is not None:
            stats["times_ms"] = times
        if stats is not None and frames.ndim >= 3:
            stats["source_size"] = [int(frames.shape[2]), int(frames.shape[1])]  # width, height
        return fr.preprocess(frames, size, crop, stabilize, stats, deflicker), truth, fps
    fps = fr.video_fps(path, default=0.0)
    if stats is not None:
        stats["fps_reported"] = fps > 0
    xs = fr.preprocess_video(path, size, stats=stats, crop=crop, stabilize=stabilize, deflicker=deflicker)
    if stats is not None and "width" in stats:
        stats["source_size"] = [stats["width"], stats["height"]]
    return xs, None, fps if fps > 0 else 30.0


def _frame_times(value, num_frames: int, path) -> np.ndarray:
    """An episode .npz's ``times_ms``: each frame's time in milliseconds, finite and increasing."""
    t = np.asarray(value)
    if not (np.issubdtype(t.dtype, np.number) and not np.issubdtype(t.dtype, np.complexfloating)) \
            or t.shape != (num_frames,):
        raise InputError(f"{path}: 'times_ms' must be {num_frames} numbers (one a frame), got {t.dtype} "
                         f"{t.shape}")
    from selfimitate_jax.rate import check_times

    return check_times(t, f"{path}: 'times_ms'")


def segment_frames(frames: np.ndarray, *, fps: float = 30.0, native_rate: bool = False,
                   sigma: float | None = None, tau: float | None = None, cfg=None, kparams=None,
                   bparams=None, crop: tuple[int, int, int, int] | None = None, stabilize: bool = False,
                   deflicker: bool = False, progress: bool = True, blend_held: bool = True,
                   near_copies: bool = False):
    """Preprocess ``frames`` (T,H,W[,3]) at ``fps`` (steadied where ``stabilize``: the result then
    holds the stabiliser's report as ``stabilize``; their region ``crop`` = (x, y, width, height) where
    given) to the Inc-KSFA frame size, divided by each frame's brightness gain where ``deflicker``
    (the result holds the gains measured as ``brightness`` either way), then :func:`segment_at_rate`."""
    from selfimitate_jax import frames as fr, ksfa

    cfg = cfg or ksfa.default_config()
    stats: dict = {}
    res = segment_at_rate(fr.preprocess(frames, cfg.frame_size, crop, stabilize, stats, deflicker), fps,
                          native=native_rate, sigma=sigma, rule=None if tau is None else {"tau": tau},
                          cfg=cfg, kparams=kparams, bparams=bparams, progress=progress, blend_held=blend_held,
                          near_copies=near_copies)
    if stabilize:
        res["stabilize"] = stats["stabilize"]
    res["brightness"] = stats["brightness"]
    return res


def segment_at_rate(xs: np.ndarray, fps: float, *, native: bool = False, sigma: float | None = None,
                    rule: dict | None = None, cfg=None, kparams=None, bparams=None, progress: bool = True,
                    blend_held: bool = True, near_copies: bool = False):
    """:func:`segment_features` of preprocessed frames ``xs`` (T, m) recorded at ``fps``, matched to the
    30 fps the defaults were chosen at (:mod:`selfimitate_jax.rate`): frames averaged in groups, the
    lag and the rule's frame counts scaled; ``rule``'s frame counts are in the input's frames.

    Returns :func:`segment_features`' dict with ``segments`` and ``decided`` in the input's frames,
    ``num_frames`` the input's, ``zeta`` one value per group, and ``rate`` (:meth:`RatePlan.to_json`
    and ``num_seen``, the frames Inc-KSFA saw; ``counts`` the frame counts used, on the seen frames,
    and ``counts_stated`` those asked for: the defaults' or ``cfg``/``bparams``', and ``rule``'s in the
    input's frames), and ``repeats`` (:meth:`selfimitate_jax.rate.Repeats.to_json`). Frames that repeat
    the one before them exactly (a slower camera in a faster file, a recorder padding dropped frames;
    :func:`selfimitate_jax.rate.find_repeats`; neither with ``native``): in a live camera's picture
    (its noise changes almost every value between pictures), and where the picture repeats in runs
    longer than Inc-KSFA's temporal difference spans, each held copy is blended from the pictures either
    side (:func:`selfimitate_jax.rate.fill_held`) and every frame segmented. With ``blend_held`` False,
    where the runs are longer than δ spans, one frame of each picture is segmented at the picture's rate
    instead, and ``rate`` also holds ``picture_fps``. With ``near_copies`` (``segment`` sets it for a
    video file; not with ``native`` nor without ``blend_held``), the near copies a lossy encoder makes of
    a recorder's padding or a slower camera's pictures are blended too, as exact ones
    (:func:`selfimitate_jax.rate.fill_near`; ``repeats["near"]`` counts them).
    """
    from selfimitate_jax import ksfa, rate

    p = rate.plan(fps, native)
    rep = rate.find_repeats(xs, rate.match_config(cfg or ksfa.default_config(), p).lag * p.group, blend_held)
    if native or rep.kept is None:
        if native:
            rep = rep._replace(kept=None, filled=0)
        else:
            if rep.filled:
                xs = rate.fill_held(xs)
            if near_copies and blend_held:
                runs = rate.find_near_copies(xs)
                if len(runs[0]):
                    xs = rate.fill_near(xs, runs)
                    rep = rep._replace(near=int(np.sum(runs[1] - 1)))
        res = _at_rate(xs, fps, native, sigma, rule, cfg, kparams, bparams, progress)
        res["repeats"] = rep.to_json()
        return res
    # the rule's counts given in the input's frames, in the picture's
    seen_rule = {k: rate.scale_count(v, 1.0 / rep.every, rate.RULE_COUNTS[k]) if k in rate.RULE_COUNTS else v
                 for k, v in (rule or {}).items()}
    res = _at_rate(np.asarray(xs)[rep.kept], fps / rep.every, native, sigma, seen_rule, cfg, kparams, bparams,
                   progress)
    res["segments"], res["decided"] = rate.from_kept(rep.kept, len(xs), res["segments"], res["decided"])
    res["num_frames"] = len(xs)
    stated = {k: int(v) for k, v in (rule or {}).items() if k in rate.RULE_COUNTS}
    res["rate"] = {**res["rate"], "input_fps": float(fps), "picture_fps": float(fps) / rep.every,
                   "counts_stated": {**res["rate"]["counts_stated"], **stated}}
    res["repeats"] = rep.to_json()
    return res


def segment_on_clock(xs: np.ndarray, times_ms, fps: float, *, fps_given: bool = False, native: bool = False,
                     **kw):
    """:func:`segment_at_rate` of a video's preprocessed frames ``xs`` (n, m) whose times are ``times_ms``
    (:func:`selfimitate_jax.frames.iter_video`'s ``stats["times_ms"]``, or an episode .npz's ``times_ms``),
    at ``fps`` (the file's or the user's, ``fps_given``). Where the times say the frame rate varies
    (:func:`selfimitate_jax.rate.clock`: a phone or a recorder that dropped frames and wrote the others
    with their own times), the frames are
    placed on the camera's clock, its empty slots blended from the frames either side
    (:func:`selfimitate_jax.rate.on_clock`), the clock segmented at its own rate (the period the times
    show, or ``1000 / fps`` where ``fps_given``) and segments and decisions mapped back to the video's
    frames (:func:`selfimitate_jax.rate.from_clock`); ``zeta``, ``rate``'s counts and ``repeats`` (the
    copies found and blended after) are then the clock's, one frame a slot. Not with
    ``native``, which takes every frame as it comes. ``kw``: :func:`segment_at_rate`'s.

    The result also holds ``clock`` (:meth:`selfimitate_jax.rate.Clock.to_json` and ``placed``) and
    ``segment_times``, each segment's start and end in seconds from the first frame
    (:func:`selfimitate_jax.rate.segment_times`; at ``fps`` where the file gives no usable times).
    """
    from selfimitate_jax import rate

    clk = rate.clock(times_ms, fps if fps_given else None)
    placed = clk.slots is not None and not native
    if placed:
        res = segment_at_rate(rate.on_clock(xs, clk), fps if fps_given else round(clk.fps, 6), **kw)
        res["segments"], res["decided"] = rate.from_clock(clk, res["segments"], res["decided"])
        res["num_frames"] = len(xs)
    else:
        res = segment_at_rate(xs, fps, native=native, **kw)
    if clk.times == "used":
        times, period = np.asarray(times_ms, np.float64), clk.period_ms
    else:
        times, period = np.arange(len(xs)) * 1000.0 / fps, 1000.0 / fps
    res["segment_times"] = rate.segment_times(times, res["segments"], period) if len(xs) else []
    res["clock"] = {**clk.to_json(), "placed": placed}
    return res


def _at_rate(xs, fps, native, sigma, rule, cfg, kparams, bparams, progress):
    """:func:`segment_at_rate` of every frame of ``xs``."""
    from selfimitate_jax import boundaries, ksfa, rate

    p = rate.plan(fps, native)
    m = rate.match(p, cfg or ksfa.default_config(), bparams or boundaries.default_params(), rule)
    res = segment_features(rate.group_frames(xs, p.group), sigma=sigma, cfg=m.cfg, kparams=kparams,
                           bparams=m.bparams, energy_lag=m.energy_lag, progress=progress)
    res["rate"] = m.report(p, res["num_frames"])
    res["segments"], res["decided"] = rate.to_input_frames(p, len(xs), res["segments"], res["decided"])
    res["num_frames"] = len(xs)
    return res


def segment_features(xs: np.ndarray, *, sigma: float | None = None, cfg=None, kparams=None,
                     bparams=None, energy_lag: int | None = None, progress: bool = True):
    """Run Inc-KSFA over preprocessed frames ``xs`` (T, m) in chunks (progress bar) and decide the
    boundaries with ``bparams`` (default: the package defaults), frame for frame: a rule given by name
    and a frame rate are :func:`segment_at_rate`'s.

    Returns a dict with ``segments``, ``decided``, ``zeta``, ``turn`` and ``energy`` (the frames' motion
    cue and motion energy, :func:`selfimitate_jax.boundaries.motion_turn` / ``motion_energy`` over
    ``energy_lag`` frames, default :data:`~selfimitate_jax.boundaries.BRIDGE_LAG`), the KSFA state
    counters and the settings.
    """
    from selfimitate_jax import boundaries, ksfa, segmenter
    from selfimitate_jax.io import progress as pbar

    cfg = cfg or ksfa.default_config()
    kparams = kparams or ksfa.default_params()
    bparams = bparams or boundaries.default_params()
    if sigma is not None:
        kparams = ksfa.replace_params(kparams, sigma=sigma)
    xs = np.asarray(xs, np.float32)
    ksfa.check_frames(cfg, xs)
    num = len(xs)
    bar_kw = {} if progress else {"disable": True}
    with pbar(total=num, unit="frame", desc="Inc-KSFA", **bar_kw) as bar:
        state, zeta = ksfa.run_chunked(cfg, kparams, xs, chunk=CHUNK, on_chunk=bar.update)
    energy_lag = boundaries.BRIDGE_LAG if energy_lag is None else int(energy_lag)
    # the reversal cue (bparams.reversal) and the bridge's (bparams.bridge)
    turn, energy = boundaries.motion_cues(xs, cfg.lag, energy_lag)
    segs, decided = boundaries.segment_series(zeta, bparams, turn, energy)
    return {
        "segments": [list(s) for s in segs],
        "decided": [list(d) for d in decided],
        "zeta": zeta,
        "turn": np.asarray(turn),
        "energy": np.asarray(energy),
        "num_frames": num,
        "dictionary": {"num_active": int(state.num_active), "num_admitted": int(state.num_admitted),
                       "num_replaced": int(state.num_replaced), "num_refused": int(state.num_refused),
                       "num_nonfinite": int(state.num_nonfinite)},
        "settings": segmenter.settings_json(cfg, kparams, bparams, energy_lag),
    }


def run(args: argparse.Namespace) -> int:
    """``segment``; an INPUT of ``-`` (standard input) or a named pipe is read into a temporary file first
    (:func:`selfimitate_jax.io.spooled_input`), and the JSON names it as given."""
    from selfimitate_jax.io import spooled_input

    if args.live:
        return _run_live(args)
    given = args.input
    with spooled_input(given) as (path, note):
        if note is None:
            return _run(args)
        print(f"selfimitate segment: {note}", file=sys.stderr)
        args.input, args.input_given = path, str(given)
        return _run(args)


def _check_flags(args: argparse.Namespace) -> None:
    """The values of the rule's and the kernel's flags, --margin and --fps (one line naming a bad one)."""
    for name, (rule, ok) in FLAG_RULES.items():
        value = getattr(args, name)
        if value is not None and not (np.isfinite(value) and ok(value)):  # None: not given
            raise InputError(f"--{name.replace('_', '-')} must be {rule}, got {value}")
    if args.margin is not None and args.margin < 0:
        raise InputError(f"--margin must be ≥ 0, got {args.margin}")
    if args.fps is not None and not (np.isfinite(args.fps) and args.fps > 0):
        raise InputError(f"--fps must be a positive number of frames per second, got {args.fps}")


def _run(args: argparse.Namespace) -> int:
    from selfimitate_jax.io import check_writable
    from selfimitate_jax.metrics import score_segments

    _check_flags(args)
    from selfimitate_jax import frames as fr

    crop = None if args.crop is None else fr.parse_crop(args.crop)
    from selfimitate_jax import ksfa, streams
    from selfimitate_jax.stream_units import wraps_note
    from selfimitate_jax.stream_text import metadata_file

    is_stream = streams.is_stream_path(args.input)
    if not _to_stdout(args):
        check_writable(args.out, inputs=[args.input, metadata_file(args.input) if is_stream else None])

    streams.check_stream_flags(args, [args.input], frames_take=("fps",))
    if is_stream:  # joint angles or any feature stream, not frames
        frame_only = [f for f, on in (("--native-rate", args.native_rate), ("--crop", crop),
                                      ("--stabilize", args.stabilize), ("--deflicker", args.deflicker),
                                      *((f"--{k.replace('_', '-')}", getattr(args, k) is not None)
                                        for k in FRAME_RULE_FLAGS))
                      if on]
        if frame_only:  # a stream's rule is stated in seconds already; it has no pixels
            raise InputError(f"{', '.join(frame_only)} appl{'ies' if len(frame_only) == 1 else 'y'} to "
                             f"frame inputs (a video, an episode .npz) only, and {args.input} is a "
                             "feature stream")
        out = streams.segment_to_json(args)
        _write_json(args, out)
        if (note := wraps_note(out["stream"], args.input)) is not None:
            print(f"selfimitate segment: {note}", file=sys.stderr)
        if "clock" in out:
            say_clock(args.input, out["clock"], out["num_frames"], False,
                       out["stream"]["fps_from"] == "given", stream=True)
        n = out["num_frames"]
        lag, min_duration = int(ksfa.KSFAConfig.lag), int(out["settings"]["boundary_params"]["min_duration"])
        if out["settings"]["rms_scale"] == 0:
            print(f"selfimitate segment: warning: {args.input} never changes (every channel constant over its "
                  f"{n} frames): no action in it", file=sys.stderr)
        elif n < lag + min_duration:
            say_too_short(args.input, n, out["fps"], lag, min_duration)
        elif (hint := streams.joint_log_hint(out, args.input)) is not None:
            print(f"selfimitate segment: {hint}", file=sys.stderr)
        column = out["stream"]["time_column"]
        print(f"{len(out['segments'])} segments in {out['num_frames']} frames "
              f"({out['stream']['duration_s']:.1f} s at {out['fps']:g} fps"
              + (f", times from column {column!r} in {out['stream']['time_unit']}" if column else "")
              + f") -> {_where(args)}", file=_summary_stream(args))
        return 0
    video: dict = {}
    xs, truth, fps = load_input(args.input, stats=video, crop=crop, stabilize=args.stabilize,
                                deflicker=args.deflicker)
    steady = video.pop("stabilize", None)
    light = video.pop("brightness")
    say_upscaled(args.input, video.pop("source_size", None), crop)
    times = video.pop("times_ms", None)  # what is left in video: a video file's stats ({} for an .npz)
    if args.fps is not None:
        fps = args.fps
    elif video and not video["fps_reported"]:
        print(f"selfimitate segment: warning: {args.input} reports no frame rate; taking {fps:g} fps "
              "(--fps sets it)", file=sys.stderr)
    rule = {k: v for k in RULE_FLAGS if (v := getattr(args, k)) is not None}
    if video or times is not None:  # a video file, or an .npz with times: placed on the camera's clock
        result = segment_on_clock(xs, times, fps, fps_given=args.fps is not None, native=args.native_rate,
                                  sigma=args.sigma, rule=rule, near_copies=bool(video))  # an encoder wrote it
        clk = result["clock"]
        if clk["placed"]:
            if video:
                video["fps_file"] = fps
            fps = result["rate"]["input_fps"]
    else:
        result = segment_at_rate(xs, fps, native=args.native_rate, sigma=args.sigma, rule=rule)
        clk = None
    # fewer frames read than the container reports: decoding stopped early, unless the frames the file
    # lacks are those of a variable frame rate (a container that reports its duration at a nominal rate)
    read = video.get("frames_read", 0)
    if video.get("frames_reported", -1) > (clk["num_slots"] + 1 if clk is not None and clk["variable"] else read):
        print(f"selfimitate segment: warning: read {video['frames_read']} of the "
              f"{video['frames_reported']} frames {args.input} reports (decoding stopped early); "
              f"segmenting those", file=sys.stderr)
    if clk is not None:
        say_clock(args.input, clk, video.get("frames_read", len(xs)), args.native_rate, args.fps is not None)
    flags = (*FLAG_RULES, "fps", "native_rate", "crop", "stabilize", "deflicker")
    result["settings"]["given"] = sorted("--" + k.replace("_", "-") for k in flags
                                         if getattr(args, k) not in (None, False))
    result["settings"]["crop"] = None if crop is None else list(crop)
    result["settings"]["stabilize"] = bool(args.stabilize)
    result["settings"]["deflicker"] = bool(args.deflicker)
    if steady is not None and steady["failed"]:
        first = ", ".join(map(str, steady["failed_frames"][:5]))
        print(f"selfimitate segment: warning: {steady['failed']} of {steady['frames']} frames could not "
              f"be steadied (too few still corners agree: a flat or changed picture, or a bare room "
              f"where the demonstrator moves as a whole; first {first}); each kept the shift before it"
              + (f"; the reference was renewed {steady['renewed']} times" if steady["renewed"] else ""),
              file=sys.stderr)
    say_brightness(light)
    rate = result["rate"]
    if rate["num_seen"] < rate["counts"]["lag"] + rate["counts"]["min_duration"]:
        say_too_short(args.input, rate["num_seen"], rate["seen_fps"], rate["counts"]["lag"],
                       rate["counts"]["min_duration"])
    if rate["group"] > 1 or rate["counts"] != rate["counts_stated"]:
        say_rate(fps, rate)
    if clk is not None and clk["placed"]:  # the copies were looked for on the clock's frames
        say_repeats(f"the clock of {args.input}", result["repeats"], clk["num_slots"])
    else:
        say_repeats(args.input, result["repeats"], result["num_frames"])
    say_bridge_gaps(result["settings"]["boundary_params"], rate["counts"])
    out = {"input": str(args.input), "fps": fps, "num_frames": result["num_frames"],
           "segments": result["segments"], "decided": result["decided"], "rate": rate,
           "repeats": result["repeats"],
           **({"segment_times": result["segment_times"], "clock": clk} if clk is not None else {}),
           "zeta": [float(z) for z in result["zeta"]], "zeta_fps": rate["seen_fps"],
           "settings": result["settings"], "dictionary": result["dictionary"]}
    if video:
        out["video"] = video
    if steady is not None:
        out["stabilize"] = steady
    out["brightness"] = light
    if truth is not None:
        from selfimitate_jax.rate import margin_frames

        margin = margin_frames(fps) if args.margin is None else args.margin
        sc = score_segments(result["segments"], truth["starts"], truth["ends"], margin=margin,
                            decided_at=[d[0] for d in result["decided"]])
        out["metrics"] = sc.as_dict()
        out["metrics"]["margin"] = margin
        out["truth"] = truth
    _write_json(args, out)
    msg = f"{len(result['segments'])} segments in {result['num_frames']} frames -> {_where(args)}"
    if truth is not None:
        m = out["metrics"]
        msg += (f"; accuracy start {m['acc_start']:.2f}% end {m['acc_end']:.2f}%, "
                f"F1@±{margin} {m['f1']:.3f}")
    print(msg, file=_summary_stream(args))
    return 0


def _run_live(args: argparse.Namespace) -> int:
    """``segment --live``: :func:`selfimitate_jax.live.segment_live` of a camera, a URL or a video file."""
    from selfimitate_jax import live, streams
    from selfimitate_jax import frames as fr
    from selfimitate_jax.io import check_writable

    _check_flags(args)
    source = str(args.input)
    if streams.is_stream_path(source) or source.lower().endswith(".npz"):
        raise InputError(f"--live reads a camera, a URL or a video file as its frames come, and {source} is "
                         f"{'a feature stream' if streams.is_stream_path(source) else 'an episode .npz'}: "
                         "segment it without --live")
    refused = [f for f, on in (("--native-rate", args.native_rate), ("--stabilize", args.stabilize),
                               ("--margin", args.margin is not None),
                               *((f"--{k.replace('_', '-')}", getattr(args, k, None) is not None)
                                 for k in (*streams.STREAM_FLAGS, *streams.STREAM_ONLY_FLAGS) if k != "fps"))
               if on]
    if refused:
        raise InputError(f"{', '.join(refused)} {'is' if len(refused) == 1 else 'are'} not taken with --live")
    crop = None if args.crop is None else fr.parse_crop(args.crop)
    if not _to_stdout(args):
        check_writable(args.out, inputs=[args.input])
    cap = live.open_capture(source)
    try:
        fps = args.fps or live.capture_fps(cap)
        if not fps:
            fps = 30.0
            print(f"selfimitate segment: warning: {source} reports no frame rate; taking 30 fps (--fps sets it)",
                  file=sys.stderr)
        events = sys.stderr if _to_stdout(args) else sys.stdout
        print(f"selfimitate segment: live from {source} at {fps:g} fps; each decision a JSON line on "
              f"{'stderr' if events is sys.stderr else 'stdout'}; Ctrl-C ends it", file=sys.stderr)

        def on_event(ev):
            print(json.dumps(ev.to_json()), file=events, flush=True)

        rule = {k: v for k in RULE_FLAGS if (v := getattr(args, k)) is not None}
        res = live.segment_live(live.capture_frames(cap, f"live source {source}"), fps, sigma=args.sigma,
                                rule=rule, crop=crop, deflicker=args.deflicker, on_event=on_event)
    finally:
        cap.release()
    say_brightness(res["brightness"])
    res["settings"]["given"] = sorted("--" + k.replace("_", "-") for k in (*FLAG_RULES, "fps", "crop", "deflicker")
                                      if getattr(args, k) not in (None, False))
    res["settings"]["crop"] = None if crop is None else list(crop)
    res["settings"]["deflicker"] = bool(args.deflicker)
    out = {"input": source, "live": True, "fps": fps, **res, "zeta_fps": res["rate"]["seen_fps"]}
    _write_json(args, out)
    print(f"{len(res['segments'])} segments in {res['num_frames']} frames"
          + (" (interrupted)" if res["interrupted"] else "") + f" -> {_where(args)}", file=_summary_stream(args))
    return 0


def _to_stdout(args) -> bool:
    """``--out -``: the JSON goes to standard output (for a pipe: ``| jq .segments``), the summary to stderr."""
    return str(args.out) == "-"


def _write_json(args, out: dict) -> None:
    given = getattr(args, "input_given", None)  # a pipe's name, not the temporary file read
    if given is not None:
        out = {**out, "input": given}
        if "stream" in out:
            out["stream"] = {**out["stream"], "source": given}
    text = json.dumps(_clean(out), allow_nan=False)
    if _to_stdout(args):
        sys.stdout.write(text + "\n")
        sys.stdout.flush()
        return
    write_text(args.out, text)


def _where(args) -> str:
    return "standard output" if _to_stdout(args) else str(args.out)


def _summary_stream(args):
    return sys.stderr if _to_stdout(args) else sys.stdout


def _clean(v):
    """JSON-safe copy: numpy scalars/arrays to Python, NaN/inf to null."""
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, np.ndarray):
        return _clean(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if np.isfinite(f) else None
    return v
