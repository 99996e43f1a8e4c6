"""Online action start/end decisions from the significance ratio ζ (seed §3.3, Eq. (18): ζ > τ).

Cheap and separate from :mod:`selfimitate_jax.ksfa`, so a τ sweep computes ζ once per (episode, σ) and
vmaps this over τ. Pure JAX: :func:`decide` is one frame of the rule on a fixed-size
:class:`DecisionState` (:mod:`selfimitate_jax.segmenter` calls it live, after each Inc-KSFA update), and
:func:`detect` scans it over a whole series. Every decision uses only the past, plus the confirmation
delays below, which are reported as decision times (detection latency).

The rule (a four-state machine: still → pending start → action → pending end → still):

- **Noise reference** ν: with sensor noise, ζ in stillness is not small before the first action (δ and
  its running mean are both noise, ζ ≈ O(1)); ν is a geometric running mean (of log ζ, robust to ζ's
  heavy tail) over the frames judged still whose ζ is defined (ζ > 0: before the first slow feature
  exists ζ is exactly 0 and says nothing about the noise), at rate max(``noise_rate``, 1/n) over the
  n such frames so far (a plain mean until 1/``noise_rate`` frames, then an EMA); ``noise_init`` is ν
  before the first of them. ζ counts as high only above ``level = max(τ, noise_gate · ν)``.
- **Hysteresis**: an action starts on ``ζ > level`` and continues while ``ζ > hysteresis · level``.
- **Minimum duration**: a start is confirmed only after ``min_duration`` consecutive frames above the low
  level (flicker is ignored).
- **Onset**: the start reported is traced back from the rising crossing over the preceding frames whose
  ζ stays above the onset level ``onset_gate · ν`` (at most ``HISTORY − 2`` frames, never into the
  previous action): a motion that starts slowly (a velocity ramp) is visible near the noise floor before
  it crosses τ.
- **Start lead**: a start that follows a pause (or opens the stream) is reported ``start_lead`` frames
  before the traced-back one, but never closer than one still frame to the last end: the opening frames
  of a motion that starts on a velocity ramp change the picture less than the noise, so the trace-back
  stops a few frames after the motion began (results/start_calibration.md). A shared boundary (join,
  below) is not moved. The decision is made at the same frame either way.
- **Minimum gap**: an end is confirmed only after ``min_gap`` consecutive frames below the low level (a
  dip where the motion slows, e.g. the top of an arc, does not split an action); the end reported is the
  last frame before them (the falling crossing), carried forward over the following frames that stay
  above the onset level (a motion that stops on a velocity ramp).
- **Reversal** (``reversal``, −0.5 by default, −1 = off): a dip shorter than the minimum gap ends the action
  after all when the picture's motion reverses across it: the motion cue (:func:`motion_turn`, the cosine
  between the frames' lag-k difference x_t − x_{t−k} and the one before it, x_{t−k} − x_{t−2k}) falls below
  ``reversal`` at a frame of the dip or at the frame that rises out of it. The end reported is the falling
  crossing (carried over the tail as above); the rising frame, if above the level, begins a pending start.
  Where a fast raise meets its lower with no pause (the fluid group), ζ dips for a single frame at the
  top and the minimum gap bridges it; a noise dip inside a slow motion does not turn the picture back.
  The threshold is stage 3 of the calibration (results/reversal_calibration.md). A stream with no
  picture (feature streams, :mod:`selfimitate_jax.streams`) has no cue and runs with it off.
- **Join**: a start confirmed at most ``join_gap`` frames after the last end makes the two actions
  share one boundary (adjacent actions with no pause, the fluid group). With ``join_at_min`` the shared
  boundary b is the frame of least ζ in the gap, the traced-back start included: two fluid actions meet
  where the demonstrator moves slowest (the velocity passes through zero there), while the rising
  crossing of the next action lags that instant by its velocity ramp. Otherwise b is the traced-back
  start. The earlier action ends at b − 1, the later starts at b.
- **Bridge** (``bridge``, 0 = off, the default): a start confirmed after a gap longer than the join
  gap continues the action before it when the picture never rested during the gap: the motion energy
  (:func:`motion_energy`, the RMS of x_t − r·x_{t−k}, k = :data:`BRIDGE_LAG`, r the ratio of the two
  frames' mean brightness) stayed above ``bridge`` ×
  its still reference (a running mean over the frames judged still whose picture was still) on all but
  fewer than ``bridge_rest`` frames in a row, counted from the frame that fell into the gap. Such a
  start reopens the earlier action (``Decision.resumed``: its end, ``moved_end``, is withdrawn) rather
  than beginning a new one. It is meant for motions whose middle is quiet in ζ though the picture keeps
  changing (a kick's leg lifted toward the camera: results/table3.md); before the reference has a
  frame, no gap is bridged. A stream with no picture has no energy and runs with it off.

δ_t compares frame t with t−k (k = ``KSFAConfig.lag``, 2 by default), so the first frame of motion t₀ that
the picture shows is the first with a high ζ: the trace-back ends at t₀, and the start lead reports the
start before it. ζ stays high k − 1 frames past the last moving frame,
but a motion that stops on a velocity ramp falls below the low level first; the reported end is the last
frame above it, not shifted (end errors have median 0 at lag 1 and 2: results/table3.md).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from selfimitate_jax._batch import broadcast_together, check_params, is_whole
from selfimitate_jax.errors import InputError

STILL, PENDING_START, ACTION, PENDING_END = 0, 1, 2, 3
HISTORY = 32  # frames of ζ kept to trace a confirmed start back to its onset
#: frames between the two pictures the bridge's motion energy compares (:func:`motion_energy`)
BRIDGE_LAG = 8
#: a mean pixel value at or below which a frame is black to the motion energy: no brightness ratio is taken
ENERGY_DARK = 1e-3
INT_FIELDS = ("min_duration", "min_gap", "smooth", "join_gap", "start_lead",
              "bridge_rest")  # BoundaryParams fields held as int32
BOOL_FIELDS = ("join_at_min",)  # ... and as bool; the others are floats


class BoundaryParams(NamedTuple):
    """Traced decision parameters (a leading axis on each = one sweep point)."""

    tau: Array  # () threshold τ on ζ
    hysteresis: Array  # () low level = hysteresis · high level, in (0, 1]
    noise_gate: Array  # () ζ must also exceed noise_gate · ν (ν: running ζ in stillness)
    noise_rate: Array  # () EMA rate of ν, in (0, 1]
    noise_init: Array  # () ν before the first still frame with ζ > 0
    onset_gate: Array  # () onset level = onset_gate · ν: a start is traced back while ζ stays above it
    min_duration: Array  # () int32 ≥ 1, frames above the low level to confirm a start
    min_gap: Array  # () int32 ≥ 1, frames below the low level to confirm an end
    smooth: Array  # () int32 in [1, HISTORY−2]: decisions use the mean ζ of the last `smooth` frames
    join_gap: Array  # () int32 ≥ 0: a start this close after the last end (frames between) joins it
    join_at_min: Array  # () bool: a joined boundary goes to the frame of least ζ in the gap (the
    #   motion's slowest instant), not to the traced-back start
    start_lead: Array  # () int32 in [0, HISTORY−2]: a start after a pause is reported this many frames
    #   before the traced-back one (never within a frame of the last end); a shared boundary is not moved
    reversal: Array  # () in [−1, 1]: a dip shorter than min_gap is an end where the motion cue falls below
    #   this within it (−1: never, the rule without the cue)
    bridge: Array  # () ≥ 0: a gap longer than the join gap whose motion energy stays above this × its
    #   still reference is bridged (0: never, the default)
    bridge_rest: Array  # () int32 ≥ 1: still-picture frames in a row that make a gap a rest (not bridged)


class BoundaryInfo(NamedTuple):
    """Per-frame outputs of :func:`detect`, all ``(T,)``."""

    in_action: Array  # bool: frame lies in a confirmed action [start, end] (adjacent actions that
    #   share a boundary are contiguous here: read segments with segments_from_info, not from this mask)
    is_start: Array  # bool: a confirmed action starts at this frame
    is_end: Array  # bool: a confirmed action ends at this frame
    start_decided: Array  # int32: for a start frame, the frame at which it was confirmed (else −1)
    end_decided: Array  # int32: for an end frame, the frame at which it was confirmed (else −1)
    level: Array  # float: the high level max(τ, noise_gate·ν) used at each frame
    noise: Array  # float: ν at each frame


def default_params(dtype=jnp.float32) -> BoundaryParams:
    """The decision parameters chosen once for all episodes: with Inc-KSFA's σ / admit / J / rank / lag by
    ``selfimitate reproduce segmentation_calibration`` (stage 1, results/segmentation_calibration.md),
    then with the start lead and the onset gate by ``selfimitate reproduce start_calibration`` (stage 2,
    results/start_calibration.md), then the reversal threshold by ``selfimitate reproduce
    reversal_calibration`` (stage 3, results/reversal_calibration.md). :func:`detect` needs the frames'
    motion cue with them (``turn``)."""
    return make_params(dtype=dtype)


def replace_params(params: BoundaryParams, **values) -> BoundaryParams:
    """``params`` (one decision point) with ``values`` in place of its own, checked as
    :func:`make_params` checks them (InputError names the bad value)."""
    return make_params(**{**to_python(params), **values})


#: A decision point for a noisier camera (sensor noise σ ≳ 0.02 on [0, 1] pixels), not the default, stated
#: whole: chosen before the start lead, on stage 1's decision point (every start at its trace-back), as
#: the best over 1.0 / 2.5 / 4.0 rad/s at σ 0.01 in a decision-only grid, within the calibration's
#: margin of stage 1's point there, ahead of it from σ 0.015 on held-out episodes (results/table3.md,
#: "Other sensor-noise levels", which scores it beside the defaults). :func:`noisy_camera_flags` gives
#: the same rule to ``selfimitate segment``. Its reversal cue is off: with min gap 1 every dip already ends
#: an action, and the cue acts only on dips shorter than the min gap (so it needs no ``turn``).
NOISY_CAMERA = {"tau": 0.2, "hysteresis": 0.3, "noise_gate": 4.0, "onset_gate": 1.0, "min_gap": 1, "smooth": 2,
                "join_gap": 16, "start_lead": 0, "reversal": -1.0}


#: The reversal threshold ``selfimitate reproduce reversal_calibration`` chose (stage 3,
#: results/reversal_calibration.md), the package default (``make_params(reversal=-1)``: off).
REVERSAL_THRESHOLD = -0.5


def noisy_camera_flags() -> str:
    """:data:`NOISY_CAMERA` as ``selfimitate segment`` flags."""
    return " ".join(f"--{k.replace('_', '-')} {v:g}" for k, v in NOISY_CAMERA.items())


def noisy_camera_params(dtype=jnp.float32) -> BoundaryParams:
    """:func:`default_params` with :data:`NOISY_CAMERA`'s values."""
    return make_params(**NOISY_CAMERA, dtype=dtype)


def to_python(params: BoundaryParams) -> dict:
    """The parameters of one decision point as plain Python values of their kind (JSON, reports)."""
    def value(k, v):
        v = np.asarray(v)
        return bool(v) if k in BOOL_FIELDS else int(v) if k in INT_FIELDS else float(v)
    return {k: value(k, v) for k, v in params._asdict().items()}


def short_join_gap(bridge: float, bridge_rest: int, join_gap: int, energy_lag: int = BRIDGE_LAG) -> str | None:
    """Why a rule with the bridge on and this join gap can merge fluid actions, or None where it cannot.

    The motion energy of a gap's first ``energy_lag`` frames still reaches back to the frames before it, so
    a gap of fewer than energy lag + rest frames holds no rest unless the picture was still before it
    already; the join gap (which joins shorter gaps anyway) must cover them (results/bridge_calibration.md)."""
    lo, hi = int(join_gap) + 1, int(energy_lag) + int(bridge_rest) - 1
    if not float(bridge) > 0 or lo > hi:
        return None
    return (f"with the bridge and join gap {int(join_gap)}, a gap of {lo}–{hi} frames is bridged unless the "
            f"picture was still before it (its motion energy over {int(energy_lag)} frames reaches back past "
            f"it, so it shows no {int(bridge_rest)} still frames): fluid actions may merge; a join gap of at "
            f"least {hi} avoids it (results/bridge_calibration.md)")


def make_params(tau=0.1, hysteresis=0.7, noise_gate=1.5, noise_rate=0.05, noise_init=1.0,
                onset_gate=3.0, min_duration=6, min_gap=2, smooth=1, join_gap=12, join_at_min=True,
                start_lead=3, reversal=REVERSAL_THRESHOLD, bridge=0.0, bridge_rest=3,
                dtype=jnp.float32) -> BoundaryParams:
    """Build :class:`BoundaryParams`, checking ranges (InputError names the bad value). Array values make
    a grid: every field is broadcast to one common shape, so ``jax.vmap`` maps each along its leading
    axis (``jax.vmap(lambda p: detect(zeta, valid, p, turn))(make_params(tau=jnp.array([...])))``)."""
    last = HISTORY - 2
    check_params((
        ("tau", tau, lambda a: a >= 0, "a finite number ≥ 0"),
        ("hysteresis", hysteresis, lambda a: (a > 0) & (a <= 1), "in (0, 1]"),
        ("noise_gate", noise_gate, lambda a: a >= 0, "a finite number ≥ 0"),
        ("noise_rate", noise_rate, lambda a: (a > 0) & (a <= 1), "in (0, 1]"),
        ("noise_init", noise_init, lambda a: a >= 0, "a finite number ≥ 0"),
        ("onset_gate", onset_gate, lambda a: a >= 0, "a finite number ≥ 0"),
        ("min_duration", min_duration, lambda a: is_whole(a) & (a >= 1), "≥ 1 frame (a whole number)"),
        ("smooth", smooth, lambda a: is_whole(a) & (a >= 1) & (a <= last), f"in [1, {last}] frames (a whole number)"),
        ("join_gap", join_gap, lambda a: is_whole(a) & (a >= 0), "≥ 0 frames (a whole number)"),
        ("min_gap", min_gap, lambda a: is_whole(a) & (a >= 1), "≥ 1 frame (a whole number)"),
        ("start_lead", start_lead, lambda a: is_whole(a) & (a >= 0) & (a <= last),
         f"in [0, {last}] frames (a whole number)"),
        ("reversal", reversal, lambda a: (a >= -1) & (a <= 1), "a cosine in [-1, 1] (-1: off)"),
        ("bridge", bridge, lambda a: a >= 0, "a finite factor ≥ 0 (0: off)"),
        ("bridge_rest", bridge_rest, lambda a: is_whole(a) & (a >= 1), "≥ 1 frame (a whole number)"),
    ))
    f = lambda v: jnp.asarray(v, dtype)  # noqa: E731
    i = lambda v: jnp.asarray(v, jnp.int32)  # noqa: E731
    fields = BoundaryParams(f(tau), f(hysteresis), f(noise_gate), f(noise_rate), f(noise_init),
                            f(onset_gate), i(min_duration), i(min_gap), i(smooth), i(join_gap),
                            jnp.asarray(join_at_min, bool), i(start_lead), f(reversal), f(bridge),
                            i(bridge_rest))
    return BoundaryParams(*broadcast_together(fields))


class DecisionState(NamedTuple):
    """The decision rule's memory for one stream: constant size, whatever the stream's length."""

    t: Array  # () int32 index of the next frame (every frame counts, padded ones too)
    mode: Array  # () int32 STILL / PENDING_START / ACTION / PENDING_END
    run: Array  # () int32 frames in the pending state
    cand: Array  # () int32 candidate boundary frame
    start: Array  # () int32 start of the open action
    noise: Array  # () ν
    noise_n: Array  # () int32 informative still frames ν has seen
    last_valid: Array  # () int32
    last_end: Array  # () int32 end of the last confirmed action (−1: none)
    hist: Array  # (HISTORY,) recent ζ (ring buffer, index t % HISTORY)
    tail: Array  # () int32 last frame of the run above the onset level that follows a falling crossing
    tail_open: Array  # () bool that run is still going on
    turn_min: Array  # () least motion cue since the falling crossing (pending end)
    energy_ref: Array  # () the bridge's still reference of the motion energy
    energy_n: Array  # () int32 frames that reference has seen
    rest: Array  # () int32 still-picture frames in a row, up to this one
    rested: Array  # () bool the picture rested (bridge_rest still frames in a row) since the last dip began
    prev_end: Array  # () int32 the end before the last one (−1: none): the last end again once bridged


class Decision(NamedTuple):
    """What the rule decided at one frame (scalars; a leading axis when scanned or batched).

    Frame indices are those of the stream (0 = its first frame); a decision at frame ``t`` may name an
    earlier frame (the traced-back start, the falling crossing): ``t − start`` is the latency.
    """

    started: Array  # bool: a start was confirmed at this frame ...
    start: Array  # int32 ... at this earlier (or the same) frame; −1 when not started
    joined: Array  # bool: that start shares its boundary with the previous action, whose end moves
    moved_end: Array  # int32 ... from this frame to ``start − 1`` (or, resumed, is withdrawn); else −1
    resumed: Array  # bool: a start confirmed here continues the previous action (bridge): no new start,
    #   and that action's end at ``moved_end`` is withdrawn
    ended: Array  # bool: an end was confirmed at this frame ...
    end: Array  # int32 ... at this frame or an earlier one; −1 when not ended
    in_action: Array  # bool: a confirmed action is open after this frame (it may still end earlier)
    level: Array  # float: the high level max(τ, noise_gate·ν) used at this frame
    noise: Array  # float: ν at this frame (before it)


def _typed(params: BoundaryParams, dt) -> BoundaryParams:
    kind = lambda k: bool if k in BOOL_FIELDS else jnp.int32 if k in INT_FIELDS else dt  # noqa: E731
    return BoundaryParams(**{k: jnp.asarray(v, kind(k)) for k, v in params._asdict().items()})


def init_decision(params: BoundaryParams, dtype=jnp.float32) -> DecisionState:
    """The rule's state before the first frame (``dtype``: that of the ζ values it will see)."""
    izero = jnp.zeros((), jnp.int32)
    return DecisionState(t=izero, mode=izero, run=izero, cand=izero, start=izero,
                         noise=jnp.asarray(params.noise_init, dtype), noise_n=izero,
                         last_valid=jnp.asarray(-1, jnp.int32), last_end=jnp.asarray(-1, jnp.int32),
                         hist=jnp.zeros((HISTORY,), dtype), tail=jnp.asarray(-1, jnp.int32),
                         tail_open=jnp.zeros((), bool), turn_min=jnp.ones((), dtype),
                         energy_ref=jnp.zeros((), dtype), energy_n=izero, rest=izero,
                         rested=jnp.ones((), bool), prev_end=jnp.asarray(-1, jnp.int32))


def decide(params: BoundaryParams, c: DecisionState, z: Array, ok: Array = True, turn: Array = 1.0,
           energy: Array = 0.0) -> tuple[DecisionState, Decision]:
    """One frame of the rule: ζ of frame ``c.t`` (``ok`` False: a padded frame, a no-op that still
    advances the frame index), its motion cue ``turn`` (:func:`motion_turn`; 1, the default, never
    reverses) and its motion energy ``energy`` (:func:`motion_energy`; 0, the default, never bridges).
    Pure and constant-size; :func:`detect` scans it over a series."""
    dt = c.hist.dtype
    p = _typed(params, dt)
    ok = jnp.asarray(ok, bool)
    t = c.t
    z = jnp.asarray(z, dt)
    z = jnp.where(jnp.isfinite(z), z, 0.0)
    turn = jnp.asarray(turn, dt)
    turn = jnp.where(jnp.isfinite(turn), turn, 1.0)
    e = jnp.asarray(energy, dt)
    e = jnp.where(jnp.isfinite(e), e, 0.0)
    hist = c.hist.at[t % HISTORY].set(z)
    level = jnp.maximum(p.tau, p.noise_gate * c.noise)
    onset = jnp.minimum(p.onset_gate * c.noise, level)
    low = p.hysteresis * level
    # decisions on the mean ζ of the last `smooth` frames (per-frame ζ is heavy-tailed)
    j = jnp.arange(HISTORY, dtype=jnp.int32)
    w = ((j < p.smooth) & (t - j >= 0)).astype(dt)
    zs = jnp.sum(hist[(t - j) % HISTORY] * w) / jnp.maximum(jnp.sum(w), 1.0)
    high_now = zs > level
    above_low = zs > low

    mode, run, cand, start = c.mode, c.run, c.cand, c.start

    # a dip (pending end) the motion reverses across: the end is confirmed on the frame rising out of it
    act = mode == ACTION
    pe = mode == PENDING_END
    go_pend_end = act & ~above_low
    turn_min = jnp.where(go_pend_end, turn, jnp.where(pe, jnp.minimum(c.turn_min, turn), c.turn_min))
    flip = pe & above_low & (turn_min < p.reversal)
    # the bridge's picture: still unless its motion energy is above bridge × the still reference (and
    # still while that reference has no frame yet); a rest is bridge_rest such frames in a row
    known = c.energy_n > 0
    pic_still = ~known | (e <= p.bridge * c.energy_ref)
    rest = jnp.where(pic_still, c.rest + 1, 0)
    rested = jnp.where(go_pend_end, rest >= p.bridge_rest, c.rested | (rest >= p.bridge_rest))

    # still -> pending start (also the frame that rises out of a reversed dip; confirmed later)
    go_pending = ((mode == STILL) | flip) & high_now
    # pending start: confirm, continue, or drop
    ps = mode == PENDING_START
    ps_cont = ps & above_low
    ps_confirm = ps_cont & (run + 1 >= p.min_duration)
    ps_drop = ps & ~above_low
    # an action of min_duration 1 is confirmed on the rising frame itself
    instant = go_pending & (p.min_duration <= 1) & ~flip
    # pending end: confirm the end, continue, or resume the action (or end it: flip)
    pe_cont = pe & ~above_low
    pe_confirm = pe_cont & (run + 1 >= p.min_gap)
    pe_resume = pe & above_low & ~flip
    instant_end = go_pend_end & (p.min_gap <= 1)

    rise = jnp.where(instant, t, cand)
    # trace the start back from the rising crossing while ζ stays above the onset level
    back = jnp.arange(1, HISTORY - 1, dtype=jnp.int32)  # frames rise-1, rise-2, ...
    f = rise - back
    above = (hist[f % HISTORY] > onset) & (f > c.last_end) & (f >= 0) & (f > t - HISTORY)
    start_frame = rise - jnp.sum(jnp.cumprod(above.astype(jnp.int32)), dtype=jnp.int32)
    new_start = instant | ps_confirm
    # join: a start right after the last end (no real pause between, as between adjacent actions)
    # makes the two share one boundary b: the old action ends at b − 1, the new one starts at b
    join = new_start & (c.last_end >= 0) & (start_frame - c.last_end - 1 <= p.join_gap) \
        & (start_frame - 1 > c.last_end)
    # bridge: a start after a gap longer than the join gap that the picture never rested in continues
    # the action before it
    bridged = new_start & (c.last_end >= 0) & (start_frame - c.last_end - 1 > p.join_gap) \
        & (p.bridge > 0) & ~rested
    # b is the traced-back start, or (join_at_min) the frame of least ζ in (last end, start]
    gap = start_frame - jnp.arange(0, HISTORY - 2, dtype=jnp.int32)
    in_gap = (gap > c.last_end) & (gap > t - HISTORY) & (gap >= 0)
    slowest = gap[jnp.argmin(jnp.where(in_gap, hist[gap % HISTORY], jnp.inf))]
    # a start after a pause: start_lead frames earlier, but at least one still frame after the last end
    led = jnp.maximum(start_frame - p.start_lead, jnp.where(c.last_end >= 0, c.last_end + 2, 0))
    start_frame = jnp.where(join, jnp.where(p.join_at_min, slowest, start_frame),
                            jnp.minimum(start_frame, led))
    # the end: the falling crossing, carried forward over the frames that stay above the onset level
    # (a motion that stops slowly is visible near the noise floor after it falls below the low level)
    on_tail = (go_pend_end | (pe & c.tail_open)) & (z > onset)
    tail = jnp.where(on_tail, t, jnp.where(go_pend_end, t - 1, c.tail))
    tail_open = on_tail
    end_frame = jnp.where(instant_end, t - 1,
                          jnp.maximum(cand - 1, jnp.where(flip, c.tail, tail)))
    new_end = instant_end | pe_confirm | flip

    new_mode = mode
    new_mode = jnp.where(go_pending, jnp.where(instant, ACTION, PENDING_START), new_mode)
    new_mode = jnp.where(ps_confirm, ACTION, new_mode)
    new_mode = jnp.where(ps_drop, STILL, new_mode)
    new_mode = jnp.where(go_pend_end, jnp.where(instant_end, STILL, PENDING_END), new_mode)
    new_mode = jnp.where(pe_confirm, STILL, new_mode)
    new_mode = jnp.where(pe_resume, ACTION, new_mode)
    new_mode = jnp.where(flip, jnp.where(high_now, PENDING_START, STILL), new_mode)
    new_run = jnp.where(go_pending | go_pend_end, 1, jnp.where(ps_cont | pe_cont, run + 1, 0))
    new_cand = jnp.where(go_pending | go_pend_end, t, cand)
    new_start_open = jnp.where(new_start & ~bridged, start_frame, start)

    # ν: geometric running mean of ζ over frames judged still whose ζ is defined (> 0), robust to
    # the heavy tail of ζ; clipped at the level so that an onset cannot drag it up; rate 1/n at first
    still_now = (new_mode == STILL) & (mode == STILL) & (z > 0)
    tiny = jnp.asarray(1e-12, dt)
    log_nu = jnp.log(jnp.maximum(c.noise, tiny))
    log_z = jnp.log(jnp.clip(z, tiny, jnp.maximum(level, tiny)))
    noise_n = c.noise_n + still_now.astype(jnp.int32)
    rate = jnp.maximum(p.noise_rate, 1.0 / jnp.maximum(noise_n, 1).astype(dt))
    noise = jnp.where(still_now, jnp.exp(log_nu + rate * (log_z - log_nu)), c.noise)
    last_end = jnp.where(new_end, end_frame, jnp.where(bridged, c.prev_end, c.last_end))
    prev_end = jnp.where(new_end, c.last_end, c.prev_end)
    # the still reference of the motion energy: a plain mean over the first 1/noise_rate still frames
    # (ζ's verdict) whose energy is defined, then an EMA at noise_rate over those whose picture is still
    n_e = c.energy_n
    judged_still = (new_mode == STILL) & (mode == STILL) & (e > 0)
    learn = judged_still & ((n_e.astype(dt) * p.noise_rate < 1.0) | (known & (e <= p.bridge * c.energy_ref)))
    energy_n = n_e + learn.astype(jnp.int32)
    rate_e = jnp.maximum(p.noise_rate, 1.0 / jnp.maximum(energy_n, 1).astype(dt))
    energy_ref = jnp.where(learn, c.energy_ref + rate_e * (e - c.energy_ref), c.energy_ref)

    new = DecisionState(t=t + 1, mode=new_mode.astype(jnp.int32), run=new_run.astype(jnp.int32),
                        cand=new_cand.astype(jnp.int32), start=new_start_open.astype(jnp.int32),
                        noise=noise, noise_n=noise_n.astype(jnp.int32), last_valid=t,
                        last_end=last_end.astype(jnp.int32), hist=hist, tail=tail.astype(jnp.int32),
                        tail_open=tail_open, turn_min=turn_min, energy_ref=energy_ref,
                        energy_n=energy_n.astype(jnp.int32), rest=rest.astype(jnp.int32), rested=rested,
                        prev_end=prev_end.astype(jnp.int32))
    new = jax.tree.map(lambda a, b: jnp.where(ok, a, b), new, c)._replace(t=t + 1)
    started, joined, ended = new_start & ~bridged & ok, join & ok, new_end & ok
    resumed = bridged & ok
    none = jnp.asarray(-1, jnp.int32)
    dec = Decision(started=started, start=jnp.where(started, start_frame, none).astype(jnp.int32),
                   joined=joined, moved_end=jnp.where(joined, jnp.maximum(c.last_end, 0),
                                                      jnp.where(resumed, c.last_end, none)).astype(jnp.int32),
                   resumed=resumed,
                   ended=ended, end=jnp.where(ended, end_frame, none).astype(jnp.int32),
                   in_action=(new.mode == ACTION) | (new.mode == PENDING_END),
                   level=level, noise=c.noise)
    return new, dec


def close(state: DecisionState) -> Decision:
    """The end of the stream: an action still open ends at the last valid frame (or, while its end
    was pending, at the falling crossing); a start still pending is dropped. ``ended`` is False when
    no action was open. Decided at the last valid frame."""
    c = state
    open_act = (c.mode == ACTION) | (c.mode == PENDING_END)
    at = jnp.where(c.mode == PENDING_END, jnp.maximum(c.cand - 1, c.tail), c.last_valid)
    none = jnp.asarray(-1, jnp.int32)
    false = jnp.zeros((), bool)
    return Decision(started=false, start=none, joined=false, moved_end=none, resumed=false, ended=open_act,
                    end=jnp.where(open_act, at, none).astype(jnp.int32), in_action=false,
                    level=jnp.zeros((), c.hist.dtype), noise=c.noise)


def detect(zeta: Array, valid: Array, params: BoundaryParams, turn: Array | None = None,
           energy: Array | None = None) -> BoundaryInfo:
    """Segmentation of one ζ series ``(T,)`` (padded frames: ``valid`` False) into actions: :func:`decide`
    scanned over it, its decisions written into per-frame flags. ``turn``: the motion cue of each frame
    (:func:`motion_turn` of the frames ζ came from), needed where ``params.reversal`` > −1. None: no
    reversal anywhere, allowed only for concrete params with ``reversal`` −1 (InputError otherwise, and
    for traced params, whose threshold cannot be checked: pass ``turn``, all ones for no reversal).
    ``energy``: the motion energy of each frame (:func:`motion_energy`), needed where ``params.bridge``
    > 0 (InputError for concrete params without it); None: zeros, under which no gap is bridged.

    An action still open at the last valid frame ends there (decided there); a start still pending
    there is dropped (:func:`close`). Vmappable over episodes and over params.
    """
    if turn is None:
        try:
            r = np.asarray(params.reversal)
        except jax.errors.TracerArrayConversionError:  # traced (under vmap or jit): cannot be checked
            raise InputError("detect with traced params needs the motion cue: pass turn=boundaries.motion_turn("
                             "frames, lag) (or jnp.ones(T) for no reversal)") from None
        if np.any(r > -1):
            raise InputError(f"reversal {np.asarray(r).tolist()} needs the motion cue: pass turn="
                             "boundaries.motion_turn(frames, lag) (or reversal=-1)")
        turn = jnp.ones(jnp.shape(zeta), jnp.result_type(zeta) if jnp.issubdtype(
            jnp.result_type(zeta), jnp.floating) else jnp.float32)
    if energy is None:
        try:
            b = np.asarray(params.bridge)
        except jax.errors.TracerArrayConversionError:  # traced: zeros bridge nothing, as documented
            b = np.zeros(())
        if np.any(b > 0):
            raise InputError(f"bridge {np.asarray(b).tolist()} needs the motion energy: pass energy="
                             "boundaries.motion_energy(frames) (or bridge=0)")
        energy = jnp.zeros(jnp.shape(zeta), jnp.result_type(turn))
    return _detect(zeta, valid, params, turn, energy)


@jax.jit
def _detect(zeta: Array, valid: Array, params: BoundaryParams, turn: Array, energy: Array) -> BoundaryInfo:
    zeta = jnp.asarray(zeta)
    dt = zeta.dtype if jnp.issubdtype(zeta.dtype, jnp.floating) else jnp.float32
    zeta = zeta.astype(dt)
    valid = jnp.asarray(valid, bool)
    num = zeta.shape[0]
    flags = (jnp.zeros((num,), bool), jnp.zeros((num,), bool), jnp.full((num,), -1, jnp.int32),
             jnp.full((num,), -1, jnp.int32))

    def step(carry, inp):
        state, (is_start, is_end, sdec, edec) = carry
        t, z, ok, u, e = inp
        state, d = decide(params, state, z, ok, u, e)
        is_start = jnp.where(d.started, is_start.at[d.start].set(True), is_start)
        sdec = jnp.where(d.started, sdec.at[d.start].set(t), sdec)
        # a bridged gap: the earlier action's end is withdrawn, and that action goes on
        is_end = jnp.where(d.resumed, is_end.at[d.moved_end].set(False), is_end)
        edec = jnp.where(d.resumed, edec.at[d.moved_end].set(-1), edec)
        is_end = jnp.where(d.joined, is_end.at[d.moved_end].set(False).at[d.start - 1].set(True), is_end)
        edec = jnp.where(d.joined, edec.at[d.moved_end].set(-1).at[d.start - 1].set(t), edec)
        is_end = jnp.where(d.ended, is_end.at[d.end].set(True), is_end)
        edec = jnp.where(d.ended, edec.at[d.end].set(t), edec)
        return (state, (is_start, is_end, sdec, edec)), (d.level, d.noise)

    ts = jnp.arange(num, dtype=jnp.int32)
    (state, (is_start, is_end, sdec, edec)), (levels, noises) = jax.lax.scan(
        step, (init_decision(params, dt), flags), (ts, zeta, valid, jnp.asarray(turn, dt), jnp.asarray(energy, dt)))

    # close an action still open at the last valid frame
    d = close(state)
    close_at = jnp.clip(d.end, 0, num - 1)
    is_end = jnp.where(d.ended, is_end.at[close_at].set(True), is_end)
    end_decided = jnp.where(d.ended, edec.at[close_at].set(state.last_valid), edec)

    # in_action: between a start and its end, inclusive
    inc = jnp.cumsum(is_start.astype(jnp.int32)) - jnp.cumsum(is_end.astype(jnp.int32))
    in_action = ((inc > 0) | is_end) & valid
    return BoundaryInfo(in_action=in_action, is_start=is_start, is_end=is_end,
                        start_decided=sdec, end_decided=end_decided,
                        level=levels, noise=noises)


class TurnState(NamedTuple):
    """The motion cue's memory for one stream: the last ``2·lag`` frames (constant size)."""

    frames: Array  # (2·lag, m) ring buffer, frame t at index t % (2·lag)
    n: Array  # () int32 frames seen


def _cosine(a: Array, b: Array) -> Array:
    """cos(a, b) over the last axis; 1 (no reversal) where either is zero or not finite."""
    num = jnp.sum(a * b, axis=-1)
    den = jnp.sqrt(jnp.sum(a * a, axis=-1) * jnp.sum(b * b, axis=-1))
    c = jnp.clip(num / jnp.where(den > 0, den, 1.0), -1.0, 1.0)  # rounding past ±1: −1 must mean "never"
    return jnp.where((den > 0) & jnp.isfinite(c), c, 1.0)


def motion_turn(xs: Array, lag: int = 2) -> Array:
    """The motion cue of the reversal rule, ``(T,)`` for frames ``xs`` ``(T, m)`` (Inc-KSFA's input):
    cos(x_t − x_{t−lag}, x_{t−lag} − x_{t−2·lag}), the direction of the picture's change now against
    ``lag`` frames before; −1 where the motion turns straight back, 1 for the first ``2·lag`` frames and
    where a difference is zero or not finite. ``lag``: Inc-KSFA's (``KSFAConfig.lag``)."""
    xs = jnp.asarray(xs)
    if xs.ndim != 2 or lag < 1:
        raise InputError(f"motion_turn needs frames (T, m) and lag ≥ 1, got shape {xs.shape}, lag {lag}")
    num = xs.shape[0]
    out = jnp.ones((num,), xs.dtype if jnp.issubdtype(xs.dtype, jnp.floating) else jnp.float32)
    if num <= 2 * lag:
        return out
    d = xs[lag:] - xs[:-lag]  # d[i] = x_{i+lag} − x_i
    return out.at[2 * lag:].set(_cosine(d[lag:], d[:-lag]).astype(out.dtype))


class EnergyState(NamedTuple):
    """The motion energy's memory for one stream: the last ``lag`` frames (constant size)."""

    frames: Array  # (lag, m) ring buffer, frame t at index t % lag
    n: Array  # () int32 frames seen


def motion_energy(xs: Array, lag: int = BRIDGE_LAG) -> Array:
    """The bridge's cue, ``(T,)`` for frames ``xs`` ``(T, m)`` (Inc-KSFA's input): how much the picture
    changed over ``lag`` frames beyond a change of its overall brightness, the RMS over pixels of
    x_t − r_t·x_{t−lag} with r_t = m_t / m_{t−lag} the ratio of the two frames' mean pixel values (1 where
    m_{t−lag} ≤ :data:`ENERGY_DARK` or either mean is not finite); 0 for the first ``lag`` frames and where
    it is not finite (0 never bridges).

    Over several frames a slow motion adds up while the sensor noise does not (each frame's is
    independent), so a leg that moves 1–3× the noise per frame shows several times the still frames'
    energy (results/table3.md). The brightness ratio keeps a flickering light (a gain on every pixel) from
    reading as motion that never rests: with the plain difference a 10 Hz beat of 1 % bridged every gap
    (results/bridge_calibration.md); under steady light r_t ≈ 1 and the energy is the plain RMS change."""
    xs = jnp.asarray(xs)
    if xs.ndim != 2 or lag < 1:
        raise InputError(f"motion_energy needs frames (T, m) and lag ≥ 1, got shape {xs.shape}, lag {lag}")
    dt = xs.dtype if jnp.issubdtype(xs.dtype, jnp.floating) else jnp.float32
    out = jnp.zeros((xs.shape[0],), dt)
    if xs.shape[0] <= lag:
        return out
    xs = xs.astype(dt)
    e = jax.vmap(_energy)(xs[lag:], xs[:-lag])
    return out.at[lag:].set(e)


def _energy(x: Array, back: Array) -> Array:
    """:func:`motion_energy` of frame ``x`` against the frame ``back`` ``lag`` frames before it."""
    m, mb = jnp.mean(x), jnp.mean(back)
    r = jnp.where((mb > ENERGY_DARK) & jnp.isfinite(m) & jnp.isfinite(mb), m / mb, 1.0)
    d = x - r * back
    rms = jnp.sqrt(jnp.mean(d * d))
    return jnp.where(jnp.isfinite(rms), rms, 0.0)


def init_energy(lag: int, dim: int, dtype=jnp.float32) -> EnergyState:
    """The motion energy's state before the first frame."""
    return EnergyState(jnp.zeros((lag, dim), dtype), jnp.zeros((), jnp.int32))


def energy_step(state: EnergyState, x: Array, lag: int | None = None) -> tuple[EnergyState, Array]:
    """One frame ``x`` ``(m,)`` of :func:`motion_energy`, online: the new state and this frame's energy
    (the same value as :func:`motion_energy` of the stream gives it). The lag is the one the state was
    made with (:func:`init_energy`); ``lag``, where given, must be it."""
    if lag is None:
        lag = state.frames.shape[0]
    elif lag != state.frames.shape[0]:
        raise InputError(f"energy_step's lag {lag} is not its state's ({state.frames.shape[0]} frames)")
    t = state.n
    x = jnp.asarray(x, state.frames.dtype)
    e = jnp.where(t >= lag, _energy(x, state.frames[t % lag]), 0.0).astype(state.frames.dtype)
    return EnergyState(state.frames.at[t % lag].set(x), t + 1), e


def init_turn(lag: int, dim: int, dtype=jnp.float32) -> TurnState:
    """The motion cue's state before the first frame."""
    return TurnState(jnp.zeros((2 * lag, dim), dtype), jnp.zeros((), jnp.int32))


def turn_step(state: TurnState, x: Array, lag: int = 2) -> tuple[TurnState, Array]:
    """One frame ``x`` ``(m,)`` of :func:`motion_turn`, online: the new state and the cue of this frame
    (the same value as :func:`motion_turn` of the stream gives it)."""
    k = 2 * lag
    t = state.n
    x = jnp.asarray(x, state.frames.dtype)
    back1, back2 = state.frames[(t - lag) % k], state.frames[t % k]
    cue = jnp.where(t >= k, _cosine(x - back1, back1 - back2), 1.0).astype(state.frames.dtype)
    return TurnState(state.frames.at[t % k].set(x), t + 1), cue


def mask_to_segments(in_action: np.ndarray) -> list[tuple[int, int]]:
    """Runs of True in a boolean mask -> inclusive ``[(start, end), ...]`` frame indices.

    Two actions that share a boundary form one run: for :func:`detect`'s segments use
    :func:`flags_to_segments` or :func:`segments_from_info`."""
    m = np.asarray(in_action, bool).astype(np.int8)
    if m.ndim != 1:
        raise InputError(f"in_action must be 1-D, got shape {m.shape}")
    d = np.diff(np.concatenate([[0], m, [0]]))
    starts = np.nonzero(d == 1)[0]
    ends = np.nonzero(d == -1)[0] - 1
    return [(int(s), int(e)) for s, e in zip(starts, ends)]


def flags_to_segments(is_start: np.ndarray, is_end: np.ndarray) -> list[tuple[int, int]]:
    """:func:`detect`'s start/end flags ``(T,)`` -> inclusive ``[(start, end), ...]``, paired in order.

    Unlike :func:`mask_to_segments`, two actions that share a boundary stay two segments."""
    starts = np.nonzero(np.asarray(is_start, bool))[0]
    ends = np.nonzero(np.asarray(is_end, bool))[0]
    if len(starts) != len(ends) or np.any(ends < starts):
        raise RuntimeError(f"boundary decision gave {len(starts)} starts and {len(ends)} ends")
    return [(int(a), int(b)) for a, b in zip(starts, ends)]


def segments_from_info(info: BoundaryInfo) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """Segments and, for each, the frames at which its start and end were decided (numpy)."""
    sdec = np.asarray(info.start_decided)
    edec = np.asarray(info.end_decided)
    segs = flags_to_segments(info.is_start, info.is_end)
    return segs, [(int(sdec[a]), int(edec[b])) for a, b in segs]


#: :func:`detect_whole` pads a series to a multiple of this many frames, so that a process deciding
#: series of many lengths compiles one program per multiple, not one per length (each new length cost
#: ≈ 3.5 s and 22 MB on a 2-core CPU; a loop over a few hundred lengths ran out of memory).
DETECT_MULTIPLE = 256


def _pad_rows(a, size: int, fill):
    """``a`` (NumPy, rows first) followed by rows of ``fill`` up to ``size`` rows; None stays None."""
    if a is None:
        return None
    a = np.asarray(a)
    return np.concatenate([a, np.full((size - len(a),) + a.shape[1:], fill, a.dtype)])


def detect_whole(zeta: Array, params: BoundaryParams, turn: Array | None = None, energy: Array | None = None,
                 multiple: int = DETECT_MULTIPLE) -> BoundaryInfo:
    """:func:`detect` of one whole ζ series ``(T,)`` (every frame valid), run padded to a multiple of
    ``multiple`` frames (padded frames are ``valid`` False, no-ops for the rule; an action open at the last
    frame ends there as without them) and cut back to ``(T,)``: the same flags, a few compiled shapes.
    Padded and cut on the host (NumPy; the flags come back as NumPy arrays): eager JAX ops of a new
    shape would each compile too."""
    zeta = np.asarray(zeta)
    num = int(zeta.shape[0])
    size = max(int(multiple), -(-num // int(multiple)) * int(multiple))
    info = detect(_pad_rows(zeta, size, 0), np.arange(size) < num, params, _pad_rows(turn, size, 1),
                  _pad_rows(energy, size, 0))
    return BoundaryInfo(*(np.asarray(x)[:num] for x in info))


def motion_cues(xs, lag: int, energy_lag: int = BRIDGE_LAG, multiple: int = DETECT_MULTIPLE):
    """:func:`motion_turn` (over ``lag``) and :func:`motion_energy` (over ``energy_lag``) of frames ``xs``
    ``(T, m)``, as NumPy ``(T,)`` each, taken of the frames padded to a multiple of ``multiple`` and cut
    back: both look only back in time, so the padding changes no value, and a new length compiles
    nothing new."""
    xs = np.asarray(xs)
    num = len(xs)
    padded = jnp.asarray(_pad_rows(xs, num + (-num % int(multiple)), 0))
    return (np.asarray(motion_turn(padded, lag))[:num], np.asarray(motion_energy(padded, energy_lag))[:num])


def segment_series(zeta: Array, params: BoundaryParams, turn: Array | None = None,
                   energy: Array | None = None) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """One whole ζ series ``(T,)`` (every frame valid) decided by ``params``: :func:`detect_whole`, then
    :func:`segments_from_info` — the segments and the frames at which each start and end was decided.
    ``turn`` and ``energy``: the frames' motion cue and motion energy, as :func:`detect` takes them. How
    the reproductions decide the same ζ by another rule."""
    return segments_from_info(detect_whole(zeta, params, turn, energy))
