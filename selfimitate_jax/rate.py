"""Frame rate: the segmentation defaults are stated at 30 fps; a camera at another rate is matched to it.

The defaults were chosen on 30 fps episodes, and several of them are frame counts: the temporal
difference of Inc-KSFA over ``lag`` = 2 frames (67 ms), and the rule's minimum duration (6 frames,
0.2 s), join gap (12, 0.4 s), start lead (3, 0.1 s), minimum gap and ζ smoothing. Read at another
rate they mean other times, and per-frame changes are another size against the sensor noise. Held out
(results/frame_rates.md), the Table 3 episodes recorded at 60 fps and segmented frame by frame fragment
(F1 0.713 against 0.887 at 30 fps), and at 15 fps fluid actions merge. So before Inc-KSFA a frame input is matched:

- a faster camera (``fps`` ≥ 45) has its frames averaged in consecutive groups of ``k = round(fps / 30)``
  (area resampling in time, as :func:`selfimitate_jax.frames.preprocess` resamples in space; a trailing
  part group is the mean of the frames it has): 60 and 120 fps are seen at 30, 50 fps at 25;
- the defaults' frame counts are scaled to the rate Inc-KSFA then sees, ``round(n · seen_fps / 30)``
  (at least 1; a join gap or a start lead of 0 stays 0): at 15 fps lag 1, minimum duration 3, minimum
  gap 1, join gap 6, start lead 2, and the bridge's rest 2 and motion-energy lag 4 (the bridge is off
  by default); at 30 fps (and 60, 120) every count is unchanged, so 30 fps results are exactly those of
  the unmatched rule;
- counts the user gives (``--min-duration`` …) are in the input's frames and are divided by ``k``.

Segments, the frames at which they were decided, and metrics are in the input's frames; ζ has one value
per group. :func:`plan` with ``native=True`` turns all of it off (every frame, the counts as stated).

The sensor-noise rate of the rule's running level ν (``noise_rate``, per frame) is not a count and is
left as it is. Matched against frame by frame, the calibration's score goes 1.435 → 1.792 at 100 fps,
1.626 → 1.794 at 60, 1.671 → 1.753 at 50, 1.771 → 1.769 at 25, 1.665 → 1.722 at 20 and 1.168 → 1.668
at 15 (1.814 at 30 fps; designed on 60 and 15, the others scored after).

A camera slower than its file repeats each picture (a 10 fps camera at 30 fps: three times), and a
recorder pads the frames it dropped with copies; where the runs are longer than δ spans, δ compares a
picture with its own copy. :func:`find_repeats` reads the copies. Where they are held frames,
:func:`fill_held` blends each from the pictures either side, and every frame is segmented at the file's
rate: in a live camera's picture (its noise changes almost every value from one picture to the next,
so an exact copy can only be a held frame), and in any picture whose copies come in a slower camera's
rhythm (the runs longer than δ spans). A picture without noise at the file's own pace is segmented as
it is: there a copy is a still scene. :class:`HeldFrames` does it online for a live camera, for a live
segmenter. With ``blend`` off, a slower camera's stream keeps one frame of each picture instead,
segmented at the picture's rate (as a camera at that rate is), and :func:`from_kept` maps the result
back (results/repeated_frames.md).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from selfimitate_jax.errors import InputError

#: The frame rate the segmentation defaults were chosen at (the simulated camera's).
REFERENCE_FPS = 30.0

#: The decision rule's frame counts, with the least value each may take.
RULE_COUNTS = {"min_duration": 1, "min_gap": 1, "smooth": 1, "join_gap": 0, "start_lead": 0, "bridge_rest": 1}


class RatePlan(NamedTuple):
    """How frames at ``fps`` are matched to :data:`REFERENCE_FPS` (see the module docstring)."""

    fps: float     # the input's frame rate
    group: int     # consecutive input frames averaged into one frame that Inc-KSFA sees
    native: bool   # True: no matching (group 1, counts as stated)

    @property
    def seen_fps(self) -> float:
        """The rate of the frames Inc-KSFA sees."""
        return self.fps / self.group

    @property
    def scale(self) -> float:
        """Factor on the defaults' frame counts (1 at 30 fps and where ``native``)."""
        return 1.0 if self.native else self.seen_fps / REFERENCE_FPS

    def to_json(self) -> dict:
        return {"input_fps": self.fps, "group": self.group, "seen_fps": self.seen_fps,
                "count_scale": self.scale, "native": self.native}


def _positive_fps(fps, what: str = "the frame rate") -> float:
    """``fps`` as a float (InputError naming ``what`` and the value if it is not a finite number > 0)."""
    try:
        ok = math.isfinite(float(fps)) and float(fps) > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise InputError(f"{what} must be a positive number of frames per second, got {fps!r}")
    return float(fps)


def plan(fps: float, native: bool = False) -> RatePlan:
    """The :class:`RatePlan` of a frame input at ``fps`` frames per second (InputError if not > 0)."""
    fps = _positive_fps(fps)
    group = 1 if native else max(1, _round(fps / REFERENCE_FPS))
    return RatePlan(fps=fps, group=group, native=bool(native))


def _round(x: float) -> int:
    return int(math.floor(x + 0.5))  # half up, not to even: the same count for the same rate everywhere


def scale_count(n: int, scale: float, least: int = 1) -> int:
    """``round(n · scale)``, at least ``least`` (a count of 0 stays 0 where ``least`` is 0)."""
    return max(int(least), _round(int(n) * scale))


def margin_frames(fps: float, seconds: float = 0.1) -> int:
    """The F1 tolerance of ±``seconds`` in whole frames at ``fps`` (±3 at 30 fps, ±6 at 60), at least 1."""
    return max(1, math.floor(seconds * float(fps) + 1e-9))


def counts(cfg, bparams, energy_lag: int | None = None) -> dict:
    """The frame counts that :func:`match_config`, :func:`match_rule` and :func:`match_energy_lag` set, by
    name (``energy_lag`` None: the stated :data:`selfimitate_jax.boundaries.BRIDGE_LAG`)."""
    from selfimitate_jax.boundaries import BRIDGE_LAG

    return {"lag": int(cfg.lag), **{k: int(getattr(bparams, k)) for k in RULE_COUNTS},
            "energy_lag": int(BRIDGE_LAG if energy_lag is None else energy_lag)}


def match_energy_lag(p: RatePlan) -> int:
    """The bridge's motion-energy lag (:data:`selfimitate_jax.boundaries.BRIDGE_LAG`, 8 frames at 30 fps)
    at the seen rate: the same span of time, ``round(8 · seen_fps / 30)`` frames (4 at 15 fps)."""
    from selfimitate_jax.boundaries import BRIDGE_LAG

    return scale_count(BRIDGE_LAG, p.scale)


def group_frames(xs: np.ndarray, group: int) -> np.ndarray:
    """Mean of each ``group`` consecutive rows of ``xs`` ``(T, ...)``; the last, part group the mean of
    the rows it has. ``group`` 1 returns ``xs`` itself."""
    xs = np.asarray(xs)
    if group == 1:
        return xs
    n = len(xs)
    full = n // group * group
    out = xs[:full].reshape(n // group, group, *xs.shape[1:]).mean(axis=1, dtype=np.float64)
    if full < n:
        out = np.concatenate([out, xs[full:].mean(axis=0, dtype=np.float64)[None]])
    return out.astype(xs.dtype if np.issubdtype(xs.dtype, np.floating) else np.float32)


def match_config(cfg, p: RatePlan):
    """``cfg`` (``ksfa.KSFAConfig``) with its temporal-difference lag scaled to the seen rate."""
    lag = scale_count(cfg.lag, p.scale)
    return cfg if lag == cfg.lag else dataclasses.replace(cfg, lag=lag)


def match_rule(bparams, p: RatePlan, given: dict | None = None):
    """``bparams`` (``boundaries.BoundaryParams``) at the seen rate: its frame counts scaled by
    ``p.scale``, then the values in ``given`` (any of ``boundaries.make_params``' arguments; its frame
    counts in the input's frames, divided by ``p.group``) in their place."""
    from selfimitate_jax import boundaries

    if p.scale == 1.0 and not given:
        return bparams
    values = {k: scale_count(int(getattr(bparams, k)), p.scale, least) for k, least in RULE_COUNTS.items()}
    for k, v in (given or {}).items():
        values[k] = scale_count(v, 1.0 / p.group, RULE_COUNTS[k]) if k in RULE_COUNTS else v
    return boundaries.replace_params(bparams, **values)


class Matched(NamedTuple):
    """Inc-KSFA's config, the rule and the bridge's energy lag at a plan's seen rate (:func:`match`), and
    the frame counts asked for (``stated``: the defaults', and a rule's given in the input's frames)."""

    cfg: object
    bparams: object
    energy_lag: int
    stated: dict

    def report(self, p: RatePlan, num_seen: int) -> dict:
        """What ``segment``'s JSON says of the rate: the plan, the frames seen, the counts asked for and
        those used."""
        return {**p.to_json(), "num_seen": int(num_seen), "counts_stated": self.stated,
                "counts": counts(self.cfg, self.bparams, self.energy_lag)}


def match(p: RatePlan, cfg, bparams, rule: dict | None = None) -> Matched:
    """:func:`match_config`, :func:`match_rule` (with ``rule``'s values, its counts in the input's frames)
    and :func:`match_energy_lag` at once."""
    stated = {**counts(cfg, bparams), **{k: int(v) for k, v in (rule or {}).items() if k in RULE_COUNTS}}
    return Matched(match_config(cfg, p), match_rule(bparams, p, rule), match_energy_lag(p), stated)


def to_input_frames(p: RatePlan, num_frames: int, segments, decided):
    """Segments ``[[start, end], ...]`` and their decision frames ``[[at_start, at_end], ...]`` on the
    seen frames, in the input's ``num_frames`` frames: a start at the first frame of its group, an end
    and a decision at the last (a decision is known once its group is complete)."""
    k, last = p.group, int(num_frames) - 1
    if k == 1:
        return [list(map(int, s)) for s in segments], [list(map(int, d)) for d in decided]
    segs = [[int(a) * k, min(last, int(b) * k + k - 1)] for a, b in segments]
    dec = [[int(x) if int(x) < 0 else min(last, int(x) * k + k - 1) for x in d] for d in decided]  # −1: none
    return segs, dec


# --- repeated pictures -----------------------------------------------------------------------------

#: Runs of identical frames a stream must have before its typical run is read as its picture's rate.
MIN_RUNS = 8

#: A picture is a live camera's where, from one fresh picture to the next, more than this share of its
#: preprocessed values change (the median over the pictures): its sensor noise changes most of them, a
#: picture without noise only where something moves. Table 3's fixed 2.5 rad/s episode at 40×30: 0.98
#: at σ = 0.01, 0.95 at σ = 0.003, 0.03 without noise. Read back from files at 160×120 (the fixed
#: 1.0 rad/s episode): FFV1 0.98, MJPEG 0.87, x264 CRF 18 0.88, mp4v 0.49 (it skips still blocks); x264
#: CRF 23 0.12 and CRF 28 0.04, x265 CRF 28 0.07, which take the noise out, are read as pictures without
#: noise, and their exact copies (up to 643 of 3,106 frames: the encoder's skipped frames) as still
#: scenes. In a live picture an exact copy is a held frame, not a still scene.
LIVE_CHANGE = 0.25


class Repeats(NamedTuple):
    """Frames that repeat the frame before them exactly, and what is done about them
    (:func:`find_repeats`)."""

    repeated: int              # frames identical to the frame before them
    runs: int                  # runs of identical consecutive frames (a frame unlike both neighbours: 1)
    every: float               # the camera's pace: the picture changes every `every` frames
    span: int                  # input frames δ_t spans (Inc-KSFA's lag × the rate plan's group)
    kept: np.ndarray | None    # (n,) the input frame of each frame segmented; None: every frame is
    changed: float = 0.0       # median share of values that change from one fresh picture to the next
    filled: int = 0            # held copies :func:`fill_held` blends (a live or a slow picture's)
    near: int = 0              # near copies :func:`fill_near` blends (a lossy file's; off by default)

    @property
    def slow(self) -> bool:
        """The picture changes less often than δ_t spans."""
        return self.runs >= MIN_RUNS and self.every > self.span

    @property
    def live(self) -> bool:
        """A live camera's picture (:data:`LIVE_CHANGE`): its copies are held frames."""
        return self.changed > LIVE_CHANGE

    def to_json(self) -> dict:
        return {"repeated": self.repeated, "runs": self.runs, "every": self.every, "span": self.span,
                "slow": self.slow, "kept": None if self.kept is None else len(self.kept),
                "changed": round(self.changed, 4), "live": self.live, "filled": self.filled, "near": self.near}


def _runs(xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The first frame and the length of each run of identical consecutive frames of ``xs`` (T ≥ 1)."""
    n = len(xs)
    flat = xs.reshape(n, -1)
    same = np.all(flat[1:] == flat[:-1], axis=1)
    firsts = np.concatenate([[0], np.flatnonzero(~same) + 1])
    return firsts, np.diff(np.concatenate([firsts, [n]]))


def _paced_runs(lengths: np.ndarray) -> np.ndarray:
    """Which runs are at most twice the median run and one: the camera's pace (a longer one is a picture
    that stood still: a pause without noise, or a stall)."""
    return lengths <= 2 * np.median(lengths) + 1


def _held_runs(lengths: np.ndarray) -> np.ndarray:
    """Which runs hold their picture for a camera or a recorder: more than one frame, at the camera's pace
    (:func:`_paced_runs`), with a picture after it."""
    held = (lengths > 1) & _paced_runs(lengths)
    held[-1:] = False
    return held


def find_repeats(xs: np.ndarray, span: int, blend: bool = True) -> Repeats:
    """The frames of ``xs`` ``(T, ...)`` that repeat the frame before them exactly, and what to segment
    instead.

    A camera slower than its file (a 10 fps webcam saved at 30 fps) repeats each picture: in runs of 3
    at 10 fps in 30; a recorder that drops frames pads them with copies. δ_t (eq. 16) compares frame t
    with the frame ``span`` input frames before it (the lag, times the rate plan's group); in runs of
    k > ``span`` it compares a picture with its own copy on k − ``span`` of every k frames, ζ is 0 there
    and the actions fall apart, and shorter runs make δ uneven (results/repeated_frames.md). The
    camera's pace ``every`` is the mean run, leaving out runs longer than twice the median and one (a
    picture that stood still: a pause without noise), so runs of 2 and 3 (12 fps in 30) are every 2.5
    frames.

    - With ``blend``, in a live camera's picture (:attr:`Repeats.live`), whatever the pace, and in any
      picture whose pace exceeds ``span`` (:attr:`Repeats.slow`: a slower camera's rhythm), each held
      copy (:func:`_held_runs`) is blended from the pictures either side (:func:`fill_held`; ``filled``
      counts them), and every frame is segmented.
    - Without ``blend``, where the pace exceeds ``span``, each run of length L keeps
      max(1, round(L / every)) of its frames, evenly from its first, and the stream is segmented at the
      picture's rate, ``fps / every`` (:func:`from_kept` maps the result back).
    - Otherwise every frame is segmented as it is (a picture without noise at the file's pace, whose
      copies are still scenes)."""
    xs = np.asarray(xs)
    n = len(xs)
    if n == 0:
        return Repeats(0, 0, 1.0, int(span), None)
    firsts, lengths = _runs(xs)
    every = float(np.mean(lengths[_paced_runs(lengths)]))
    fresh = xs[firsts].reshape(len(firsts), -1)
    changed = float(np.median(np.mean(fresh[1:] != fresh[:-1], axis=1))) if len(firsts) > 1 else 0.0
    rep = Repeats(int(n - len(firsts)), int(len(lengths)), every, int(span), None, changed)
    if blend and (rep.live or rep.slow):
        held = _held_runs(lengths)
        return rep._replace(filled=int(np.sum(lengths[held] - 1)))
    if rep.slow:
        keep = np.maximum(1, np.floor(lengths / every + 0.5)).astype(np.int64)  # half up, as _round
        rep = rep._replace(kept=np.concatenate([f + (np.arange(m) * L) // m
                                                for f, L, m in zip(firsts, lengths, keep)]))
    return rep


def fill_held(xs: np.ndarray) -> np.ndarray:
    """``xs`` ``(T, ...)`` with each held copy blended from the pictures either side: in a run of L
    frames from picture a to the next picture b, its j-th copy (j = 1 … L − 1) is (1 − j/L)·a + (j/L)·b,
    as the scene moved between the two; runs :func:`_held_runs` leaves out stay as they are. A float
    array (float32 unless ``xs`` is float64)."""
    xs = np.asarray(xs)
    if len(xs) < 2:
        return _fill_runs(xs, (), ())
    firsts, lengths = _runs(xs)
    held = _held_runs(lengths)
    return _fill_runs(xs, firsts[held], lengths[held])


def _fill_runs(xs: np.ndarray, firsts, lengths) -> np.ndarray:
    """``xs`` as a float array (float32 unless ``xs`` is float64) with the copies a + 1 … a + L − 1 of
    each run (``firsts`` a, ``lengths`` L) blended (:func:`_blend`) from its picture a and the next
    picture b = a + L, both as they came in ``xs`` (a picture of one run may be a copy of another)."""
    out = np.array(xs, dtype=np.float64 if xs.dtype == np.float64 else np.float32)
    for a, L in zip(firsts, lengths):
        out[a + 1:a + L] = _blend(xs[a].astype(out.dtype), xs[a + L].astype(out.dtype), int(L))
    return out


#: A lossy encoder re-codes a copy it is given: a recorder's padding (or a slower camera's picture) in an
#: H.264 or H.265 file is mostly a near copy, not an exact one (Table 3's and six held-out episodes with
#: 10 % of their 30 fps frames padded, 2,064 copies: 18 read back exact from x264 CRF 23, 207 from CRF 28,
#: 673 from x265 CRF 28). Frame t nearly repeats the picture before it where the step into it (the mean
#: absolute difference from frame t − 1, on the preprocessed frames) is under this share of the jump out
#: of it: a padded frame in motion steps 0.02–0.04 of the two steps around it (the median of r = into /
#: (into + out); x264 CRF 23 and 28, x265 CRF 28, renders), a fresh one 0.49 (its 5th percentile
#: 0.23–0.32), so r < 0.1: into < out / 9.
NEAR_STEP = 1.0 / 9.0

#: … and where the scene is moving on both sides: the jump after the copies and the step into their
#: picture each exceed this many times the median step of the stream (its stillness: the encoder's or
#: the sensor's floor). Without the step before, a still frame before an onset reads as a copy (on those
#: files 8 to 80 times as many frames not padded are flagged: 154–712 against 2–88).
NEAR_MOVING = 3.0

#: The longest run of near copies blended (as :class:`HeldFrames`' ``max_hold``).
NEAR_HOLD = 8


def find_near_copies(xs: np.ndarray, max_hold: int = NEAR_HOLD) -> tuple[np.ndarray, np.ndarray]:
    """The runs of near copies in ``xs`` ``(T, ...)``: ``(firsts, lengths)``, each run's picture a and
    its length L (frames a … a + L − 1), where frames a + 1 … a + L − 1 each step less than
    :data:`NEAR_STEP` of the jump from frame a + L − 1 to the next picture b = a + L, both that jump and
    the step into a are larger than :data:`NEAR_MOVING` times the stream's median step, and L ≤
    ``max_hold``. Exact copies in motion are near copies too; a still scene, a stall and a copy at a
    motion's onset are not (the scene does not move on both sides)."""
    xs = np.asarray(xs)
    n = len(xs)
    empty = np.zeros(0, np.int64)
    if n < 4:
        return empty, empty
    flat, d = xs.reshape(n, -1), np.empty(n - 1)  # d[s]: the step s → s + 1
    for i in range(0, n - 1, 4096):  # in chunks: an hour at 30 fps is 108,000 frames
        j = min(n - 1, i + 4096)
        d[i:j] = np.mean(np.abs(flat[i + 1:j + 1].astype(np.float64) - flat[i:j]), axis=1)
    moving = d > NEAR_MOVING * np.median(d)
    firsts, lengths = [], []
    for t in np.flatnonzero(moving[1:]) + 1:  # a jump out of frame t; the step into it
        k = 0
        while k + 1 < max_hold and t - k - 1 >= 0 and d[t - k - 1] < NEAR_STEP * d[t]:
            k += 1
        a = t - k
        if k and a >= 1 and moving[a - 1]:
            firsts.append(a)
            lengths.append(k + 1)
    return np.asarray(firsts, np.int64), np.asarray(lengths, np.int64)


def fill_near(xs: np.ndarray, runs: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """``xs`` with each run of near copies (``runs``, default :func:`find_near_copies`) blended as
    :func:`fill_held` blends exact copies: in a run of L frames from picture a to the next picture b,
    its j-th copy is (1 − j/L)·a + (j/L)·b. A float array (float32 unless ``xs`` is float64)."""
    xs = np.asarray(xs)
    return _fill_runs(xs, *(find_near_copies(xs) if runs is None else runs))


def _blend(a: np.ndarray, b: np.ndarray, length: int) -> np.ndarray:
    """The ``length`` − 1 frames between picture ``a`` and the next, ``b``: (1 − j/L)·a + (j/L)·b.

    A blend holds less sensor noise than a picture ((1 − w)² + w² of its variance), so in a still scene
    the kernel feature of Inc-KSFA's one atom swings between pictures and blends: on a 30 fps episode with
    31 % of its frames dropped, its variance before the first motion rose from 1.2·10⁻⁷ to 1.5·10⁻⁶, past
    the whitening's noise floor (10⁻⁶, :func:`selfimitate_jax.ksfa.default_params`), and ζ rose from 0 to
    0.1–3 there (a spurious segment before the first action at 31–50 % dropped; at 10 fps held copies
    the first start came 2 frames early). Two blends that keep the noise were tried on Table 3's six
    and the six held-out episodes, as 15 / 10 fps held copies, 10 % padded copies, 20 % dropped and
    20 fps over the middle third, on the clock (no encoder): the blend plus seeded noise of variance
    2w(1 − w)·s² (s from the 10th percentile of the frame steps) and a per-pixel dither (each pixel a's
    or b's, b's with probability w). Neither wins: mean scores ((start % + end %)/200 + F1) against this
    blend, noise −0.021 … −0.004 and dither −0.091 … +0.002 on Table 3's six, noise −0.019 … +0.012 and
    dither −0.065 … +0.026 held out; the dither loses most at 10 fps. The linear blend stays."""
    w = np.arange(1, length, dtype=a.dtype) / a.dtype.type(length)
    w = w.reshape((-1,) + (1,) * a.ndim)
    return (1 - w) * a + w * b


class HeldFrames:
    """:func:`fill_held` online, for a live camera's frames fed one at a time to
    :func:`selfimitate_jax.segmenter.update`: :meth:`push` each preprocessed frame and feed the frames it
    returns, in order (none while a picture is held; the blended copies and the new picture when the
    next picture comes); :meth:`flush` at the end of the stream.

    A copy is held back only where the picture is a live camera's (a slower camera's copies in a
    picture without noise are fed as they are: its pace is not known online): more than half of the pairs of
    consecutive pictures seen so far change more than :data:`LIVE_CHANGE` of their values (the median
    share of :func:`find_repeats`). A run longer than ``max_hold`` frames is a stall or a still scene: its
    copies are fed as they are (so a copy waits at most ``max_hold`` − 1 frames), as are the copies after
    the last picture and those before the first change. Frame indices are unchanged: every frame is fed
    once. ``filled`` counts the copies blended, ``passed`` those fed as they are. Host-side (NumPy), not
    jitted."""

    def __init__(self, max_hold: int = 8):
        if not (isinstance(max_hold, (int, np.integer)) and max_hold >= 1):
            raise InputError(f"max_hold must be a whole number of frames ≥ 1, got {max_hold!r}")
        self.max_hold = int(max_hold)
        self.last: np.ndarray | None = None   # the last new picture
        self.held = 0                         # its copies held back since
        self.still = False                    # its copies are being fed as they are
        self.pairs = self.live_pairs = 0      # consecutive pictures seen, and those that changed most values
        self.filled = self.passed = 0

    @property
    def live(self) -> bool:
        """More than half of the pairs of pictures so far changed more than :data:`LIVE_CHANGE`."""
        return 2 * self.live_pairs > self.pairs

    def push(self, x) -> list[np.ndarray]:
        """The frames to feed now, given the next frame ``x`` (an array of one frame's shape)."""
        x = np.array(x, dtype=np.float64 if np.asarray(x).dtype == np.float64 else np.float32)
        if self.last is not None and x.shape == self.last.shape and np.array_equal(x, self.last):
            if self.live and not self.still and self.held + 1 < self.max_hold:
                self.held += 1
                return []
            out = [x] * (self.held + 1)  # a still scene, a stall, or no live picture: as they are
            self.passed += self.held + 1
            self.held, self.still = 0, True
            return out
        self.still = False
        out = []
        if self.last is not None:
            if self.held:
                out = list(_blend(self.last, x.astype(self.last.dtype), self.held + 1))
                self.filled += self.held
                self.held = 0
            self.pairs += 1
            self.live_pairs += bool(np.mean(x != self.last) > LIVE_CHANGE)
        self.last = x
        return out + [x]

    def flush(self) -> list[np.ndarray]:
        """The copies still held at the end of the stream, as they are (no picture after them)."""
        out = [self.last] * self.held
        self.passed += self.held
        self.held = 0
        return out


# --- a variable frame rate --------------------------------------------------------------------------

#: Frames a gap on the clock may lack and be blended (as :data:`NEAR_HOLD` bounds a run of near copies):
#: a longer gap is a stall, and its empty slots hold the frame before it, as a recorder pads a stall.
CLOCK_BLEND = NEAR_HOLD - 1

#: Intervals within this share of the typical single interval are one frame period (the others span gaps).
CLOCK_SINGLE = 0.25

#: The percentile of the intervals that finds the single ones: at most this share of the intervals are
#: shorter than one period (a burst).
CLOCK_LOW = 10.0


class Clock(NamedTuple):
    """The frames of a video placed on its camera's clock (:func:`clock`)."""

    slots: np.ndarray | None   # (n,) each frame's slot (frame period) from the first; None: evenly spaced
    period_ms: float           # the camera's frame period (NaN: no usable times)
    filled: int = 0            # empty slots in gaps of at most CLOCK_BLEND: blended from the frames either side
    held: int = 0              # empty slots in longer gaps (stalls): copies of the frame before
    late: int = 0              # frames a slot after their time's, because a frame before them took theirs
    times: str = "used"        # "used", or why not: "none" (fewer than 2 frames), "not increasing"

    @property
    def num_slots(self) -> int | None:
        """The frames of the clock (None: the frames as they come)."""
        return None if self.slots is None else int(self.slots[-1]) + 1

    @property
    def fps(self) -> float:
        return 1000.0 / self.period_ms

    def to_json(self) -> dict:
        ok = np.isfinite(self.period_ms)
        return {"variable": self.slots is not None, "times": self.times,
                "period_ms": round(float(self.period_ms), 6) if ok else None,
                "fps": round(self.fps, 6) if ok else None, "num_slots": self.num_slots, "filled": self.filled,
                "held": self.held, "late": self.late,
                "slots": None if self.slots is None else self.slots.tolist()}


def check_times(times: np.ndarray, what: str, hint: str = "") -> np.ndarray:
    """``times`` (n,) as float64 where every one is finite and each is after the one before; else an
    InputError naming ``what`` (``"{path}: time column 'stamp'"``), the first bad frame and ``hint``."""
    t = np.asarray(times, np.float64)
    bad = np.flatnonzero(~np.isfinite(t))
    if len(bad):
        raise InputError(f"{what} has {len(bad)} non-finite values (first at frame {int(bad[0])}){hint}")
    back = np.flatnonzero(np.diff(t) <= 0)
    if len(back):
        k = int(back[0])
        raise InputError(f"{what} does not increase at frame {k + 1} ({t[k]:.15g} then {t[k + 1]:.15g})"
                         + hint)
    return t


def clock(times_ms, fps: float | None = None) -> Clock:
    """Where each frame of a video lies on its camera's clock, from the frames' times ``times_ms``
    (``(n,)`` milliseconds, as OpenCV's ``CAP_PROP_POS_MSEC`` gives them): a phone or a recorder that
    drops frames writes the frames it kept with their own times, a variable frame rate, and the file's
    frames then come unevenly in time.

    The period is ``1000 / fps`` where ``fps`` is given; else the mean of the intervals within
    :data:`CLOCK_SINGLE` of the single interval (the median of those up to 1.5 times the
    :data:`CLOCK_LOW` th percentile: a camera may drop more than half its frames), refined to the whole
    span over the slots it then spans.
    Frame i's slot is the slot of the last frame that came on time plus the periods since, rounded (not
    its time since the first frame over the period: times rounded to whole milliseconds put the mean
    interval off by about 1e-5, a slot in an hour), and at least one after the slot of the frame before
    (``late`` counts the frames so moved: a burst faster than the clock). Where no slot is empty the
    frames are evenly spaced and ``slots`` is None (also where there are no usable times: ``times`` says
    why).
    """
    t = np.asarray(times_ms, np.float64).reshape(-1)
    given = None if fps is None else 1000.0 / float(fps)
    if len(t) < 2:
        return Clock(None, given or math.nan, times="none")
    d = np.diff(t)
    if not (np.all(np.isfinite(t)) and np.all(d > 0)):
        return Clock(None, given or math.nan, times="not increasing")
    t = t - t[0]

    def place(period):
        slots, late, anchor = np.zeros(len(t), np.int64), 0, (0.0, 0)
        for i in range(1, len(t)):
            slots[i], on_time = _next_slot(anchor, int(slots[i - 1]), t[i], period)
            if on_time:
                anchor = (t[i], int(slots[i]))
            else:
                late += 1
        return slots, late

    if given is None:
        slots, _ = place(_period(d))
        period = float(t[-1] / slots[-1])
    else:
        period = given
    slots, late = place(period)
    if slots[-1] == len(t) - 1:
        return Clock(None, period, late=late)
    gaps = np.diff(slots) - 1
    short = gaps <= CLOCK_BLEND
    return Clock(slots, period, filled=int(np.sum(gaps[short])), held=int(np.sum(gaps[~short])), late=late)


def _period(d: np.ndarray) -> float:
    """The frame period of intervals ``d`` (ms, positive): the mean of those within :data:`CLOCK_SINGLE` of
    the single interval, the median of those up to 1.5 times the :data:`CLOCK_LOW` th percentile (not
    the median interval, which is two periods where a camera drops more than half its frames, or slows
    for most of the stream)."""
    low = float(np.percentile(d, CLOCK_LOW))
    one = float(np.median(d[d <= 1.5 * low]))
    return float(np.mean(d[np.abs(d - one) <= CLOCK_SINGLE * one]))


def _next_slot(anchor: tuple[float, int], last: int, t: float, period: float) -> tuple[int, bool]:
    """The slot of a frame at time ``t`` after a frame at slot ``last``, and whether it came on time: the
    slot of the last frame that came on time (``anchor``: its time and slot) plus the periods since,
    rounded, where that is after ``last``; else ``last`` + 1 (a burst faster than the clock). Counted
    from the anchor, not from the first frame: a period off by 1e-5 (times rounded to whole
    milliseconds) would put a frame a slot off after 50,000 frames."""
    at = anchor[1] + math.floor((t - anchor[0]) / period + 0.5)
    return (at, True) if at > last else (last + 1, False)


def on_clock(xs: np.ndarray, clk: Clock) -> np.ndarray:
    """``xs`` ``(n, ...)`` on the clock ``clk`` (:func:`clock`): ``(num_slots, ...)``, each frame at its slot,
    each empty slot of a gap of at most :data:`CLOCK_BLEND` blended from the frames either side as
    :func:`fill_held` blends a held copy, those of a longer gap a copy of the frame before it. A float
    array (float32 unless ``xs`` is float64); ``xs`` itself where ``clk.slots`` is None."""
    xs = np.asarray(xs)
    if clk.slots is None:
        return xs
    if len(clk.slots) != len(xs):
        raise InputError(f"the clock places {len(clk.slots)} frames, and there are {len(xs)}")
    slots = clk.slots
    full = np.zeros((clk.num_slots,) + xs.shape[1:], xs.dtype)
    full[slots] = xs
    lengths = np.diff(slots)
    firsts = slots[:-1][lengths > 1]
    lengths = lengths[lengths > 1]
    short = lengths <= CLOCK_BLEND + 1
    for a, L in zip(firsts[~short], lengths[~short]):  # a stall: the frame before held
        full[a + 1:a + L] = full[a]
    return _fill_runs(full, firsts[short], lengths[short])


def from_clock(clk: Clock, segments, decided):
    """Segments and their decision frames on the clock's slots, in the video's frames: a start at the
    first frame at or after its slot, an end at the last frame at or before its slot (its picture lasts
    until the next frame), a decision at the first frame at or after its slot (a blended slot is known
    once the frame after it has come). A segment whose slots hold no frame of the video keeps one frame."""
    slots = clk.slots
    if slots is None:
        return [list(map(int, s)) for s in segments], [list(map(int, d)) for d in decided]
    last = len(slots) - 1
    segs = []
    for a, b in segments:
        first = min(last, int(np.searchsorted(slots, int(a), "left")))
        segs.append([first, max(first, int(np.searchsorted(slots, int(b), "right")) - 1)])
    dec = [[int(x) if int(x) < 0 else min(last, int(np.searchsorted(slots, int(x), "left"))) for x in d]
           for d in decided]  # −1: none
    return segs, dec


def segment_times(times_ms, segments, period_ms: float) -> list[list[float]]:
    """``[[start_s, end_s], ...]`` of segments in the frames whose times are ``times_ms``: a start at its
    frame's time, an end when the frame after the end comes (the last frame's picture lasts one
    ``period_ms``), in seconds from the first frame."""
    t = (np.asarray(times_ms, np.float64) - float(times_ms[0])) / 1000.0
    after = np.concatenate([t[1:], [t[-1] + float(period_ms) / 1000.0]])
    return [[round(float(t[a]), 6), round(float(after[b]), 6)] for a, b in segments]


#: The frames :class:`ClockFrames` holds back to measure the period where no fps is given: a second at
#: 30 fps (:func:`clock`'s estimate over their intervals).
CLOCK_WARMUP = 30


class ClockFrames:
    """:func:`on_clock` online, for a live camera whose frames come with their times (a driver that drops
    frames while the caller is busy; OpenCV's ``CAP_PROP_POS_MSEC`` of each): :meth:`push` each
    preprocessed frame with its time and feed :func:`selfimitate_jax.segmenter.update` the frames it
    returns, in order: first those of the slots missed since the frame before (a gap of at most
    :data:`CLOCK_BLEND` blended from the two frames, a longer one, a stall, the frame before held), then
    the frame itself; at the end, :meth:`flush`. The slots are :func:`clock`'s (from the last frame that
    came on time; a frame that comes no later than a slot after the one before takes the next slot, and
    ``late`` counts it) at the camera's ``fps`` where it is given. Where it is not, the first ``warmup``
    frames are held back and released together once the period is measured on their intervals as
    :func:`clock` measures it (:attr:`fps` is known from then: the rate to plan the segmenter's counts
    at); online the period is not refined over the whole stream as offline, which the anchoring on the
    last frame on time makes harmless. ``filled`` and ``held`` count the frames made. Host-side (NumPy),
    not jitted."""

    def __init__(self, fps: float | None = None, warmup: int = CLOCK_WARMUP):
        self.period = None if fps is None else 1000.0 / _positive_fps(fps, "the camera's frame rate")
        if int(warmup) != warmup or warmup < 2:
            raise InputError(f"the frames held back to measure the period must be a whole number >= 2, "
                             f"got {warmup!r}")
        self.warmup = int(warmup)
        self.waiting: list[tuple[np.ndarray, float]] = []  # frames held back until the period is known
        self.last: np.ndarray | None = None  # the last frame
        self.slot = 0                         # its slot
        self.anchor = (0.0, 0)                # the time and slot of the last frame that came on time
        self.prev_time = -math.inf
        self.filled = self.held = self.late = 0

    @property
    def fps(self) -> float | None:
        """The camera's frame rate: given, or measured (None until the first frames are released)."""
        return None if self.period is None else 1000.0 / self.period

    def push(self, x, time_ms: float) -> list[np.ndarray]:
        """The frames to feed now, given the next frame ``x`` and its time ``time_ms`` (milliseconds)."""
        t = float(time_ms)
        if not math.isfinite(t):
            raise InputError(f"a frame's time must be a finite number of milliseconds, got {time_ms!r}")
        x = np.array(x, dtype=np.float64 if np.asarray(x).dtype == np.float64 else np.float32)
        if self.period is None:
            self.waiting.append((x, t))
            return self._release() if len(self.waiting) >= self.warmup else []
        return self._place(x, t)

    def flush(self) -> list[np.ndarray]:
        """The frames still held back where the stream ends before ``warmup`` frames came: placed at the
        period their intervals show (as they came where no two times differ)."""
        return self._release() if self.waiting else []

    def _release(self) -> list[np.ndarray]:
        times = np.array([t for _, t in self.waiting])
        d = np.diff(times)
        if self.period is None and np.any(d > 0):
            self.period = _period(d[d > 0])
        waiting, self.waiting = self.waiting, []
        if self.period is None:  # one frame, or no two times apart: nothing to measure a period on
            return [x for x, _ in waiting]
        return [y for x, t in waiting for y in self._place(x, t)]

    def _place(self, x: np.ndarray, t: float) -> list[np.ndarray]:
        if self.last is None:
            self.last, self.anchor, self.prev_time = x, (t, 0), t
            return [x]
        slot, on_time = _next_slot(self.anchor, self.slot, t, self.period)
        if on_time and t > self.prev_time:
            self.anchor = (t, slot)
        else:
            slot = self.slot + 1
            self.late += 1
        gap = slot - self.slot - 1
        out: list[np.ndarray] = []
        if 0 < gap <= CLOCK_BLEND:
            out = list(_blend(self.last, x.astype(self.last.dtype), gap + 1))
            self.filled += gap
        elif gap:
            out = [self.last] * gap
            self.held += gap
        self.last, self.slot, self.prev_time = x, slot, t
        return out + [x]


def from_kept(kept: np.ndarray, num_frames: int, segments, decided):
    """Segments and their decision frames on the kept frames of :func:`find_repeats`, in the input's
    ``num_frames`` frames: a start at its kept frame, an end at the last frame before the next kept one
    (the end's picture lasts until then), a decision at the kept frame it was made on."""
    kept = np.asarray(kept, np.int64)
    until = np.concatenate([kept[1:] - 1, [int(num_frames) - 1]])
    segs = [[int(kept[a]), int(until[b])] for a, b in segments]
    dec = [[int(x) if int(x) < 0 else int(kept[x]) for x in d] for d in decided]  # −1: none
    return segs, dec
