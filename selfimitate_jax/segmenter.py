"""Online segmentation, one frame at a time: Inc-KSFA's ζ and the start/end rule in one constant-size state.

The paper's segmenter runs live on the observer's camera: each new frame updates the slow features,
gives δ_t and ζ_t (Eqs. (16)–(18), :mod:`selfimitate_jax.ksfa`) and, from ζ, the decision whether an
action has started or ended (:mod:`selfimitate_jax.boundaries`). :func:`update` is that step, a pure
function of a fixed-size :class:`SegmenterState` (memory constant in the stream's length):

.. code-block:: python

    cfg, kparams, bparams = ksfa.default_config(), ksfa.default_params(), boundaries.default_params()
    step = jax.jit(functools.partial(segmenter.update, cfg))
    state = segmenter.init(cfg, kparams, bparams)
    for image in camera:                  # any size, uint8; gray or RGB (OpenCV's BGR: cvtColor first)
        x = frames.preprocess(image[None], cfg.frame_size)[0]  # the (m,) vector Inc-KSFA reads
        state, info = step(kparams, bparams, state, x)
        if info.decision.started: ...   # an action began at frame info.decision.start (known now)
        if info.decision.ended: ...     # the open action ended at frame info.decision.end
    last = segmenter.finish(state)      # an action still open at the end of the stream

A camera that holds frames (one slower than its stream, or a recorder that pads the frames it dropped)
repeats pictures exactly; feed its frames through :class:`selfimitate_jax.rate.HeldFrames` as
``selfimitate segment`` blends them (results/repeated_frames.md), at a latency of the copies held:
``held = rate.HeldFrames()``, then ``for x in held.push(x): state, info = step(kparams, bparams, state, x)``
for each frame, and ``held.flush()`` at the end. A camera whose driver drops frames while the caller is
busy gives each frame's time (OpenCV's ``CAP_PROP_POS_MSEC``); feed its frames through
:class:`selfimitate_jax.rate.ClockFrames` as ``selfimitate segment`` places a variable-rate video on its
clock (results/variable_rate.md): ``clock = rate.ClockFrames(fps)``, then
``for x in clock.push(x, time_ms): ...``, each missing frame blended from the frames either side, and
``clock.flush()`` at the end; ``rate.ClockFrames()`` without the fps holds the first 30 frames back and
measures the period on them (``clock.fps`` is then the rate to plan the counts at).

Under flickering light, divide each frame by its brightness gain first, carrying the normaliser's state
as the segmenter's: ``x, _, gstate = frames.normalize_gain(x[None], gstate); x = x[0]`` (``gstate = None``
before the first frame; what ``selfimitate segment --deflicker`` does).

A decision may name an earlier frame than the one it is made at (a start is confirmed after the minimum
duration and traced back to its onset; an end after the minimum gap); the difference is the detection
latency. A start that ``joined`` the action before it (no pause between them) also moves that action's
end, from ``moved_end`` to ``start − 1``; one that ``resumed`` it (the rule's bridge, off by default)
withdraws that action's end at ``moved_end`` and starts nothing. :func:`segments` replays the decisions
into ``[start, end]`` pairs, exactly those of :func:`selfimitate_jax.boundaries.detect` on the same ζ
series (tested).

For whole recordings, :func:`run` scans :func:`update` over an episode with a ``valid`` mask; the
``selfimitate segment`` command and the sweeps compute ζ first and decide afterwards instead, so that a
grid over τ reuses one ζ series.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from selfimitate_jax import boundaries, ksfa


class SegmenterState(NamedTuple):
    """Inc-KSFA's state, the decision rule's and its motion cue's and energy's, all fixed in size."""

    ksfa: ksfa.KSFAState
    decision: boundaries.DecisionState
    turn: boundaries.TurnState
    energy: boundaries.EnergyState


class SegmenterInfo(NamedTuple):
    """Per-frame outputs, never carried: Inc-KSFA's (δ_t, μ_{t−1}, ζ_t, dictionary events) and the
    decision made at this frame."""

    ksfa: ksfa.KSFAInfo
    decision: boundaries.Decision


def init(cfg: ksfa.KSFAConfig, kparams: ksfa.KSFAParams, bparams: boundaries.BoundaryParams,
         energy_lag: int = boundaries.BRIDGE_LAG) -> SegmenterState:
    """The state before the first frame. ``energy_lag``: the frames the bridge's motion energy spans
    (:data:`~selfimitate_jax.boundaries.BRIDGE_LAG` at 30 fps; at another rate
    :func:`selfimitate_jax.rate.match_energy_lag`, as ``cfg`` takes :func:`~selfimitate_jax.rate.match_config`)."""
    dt = ksfa._dtype(cfg)
    return SegmenterState(ksfa.init(cfg, kparams), boundaries.init_decision(bparams, dt),
                          boundaries.init_turn(cfg.lag, cfg.input_dim, dt),
                          boundaries.init_energy(energy_lag, cfg.input_dim, dt))


def update(cfg: ksfa.KSFAConfig, kparams: ksfa.KSFAParams, bparams: boundaries.BoundaryParams,
           state: SegmenterState, x: Array) -> tuple[SegmenterState, SegmenterInfo]:
    """One frame ``x`` (``(m,)``, preprocessed: :func:`selfimitate_jax.frames.preprocess`): Inc-KSFA's
    update (Eqs. (11)–(18)), then the start/end decision on its ζ_t (and the frame's motion cue and
    energy, :func:`selfimitate_jax.boundaries.turn_step`, :func:`~selfimitate_jax.boundaries.energy_step`).

    A frame with NaN/inf pixels leaves Inc-KSFA's state unchanged (counted there) and reaches the rule
    as ζ = 0, as in ``selfimitate segment``.
    """
    kstate, kinfo = ksfa.update(cfg, kparams, state.ksfa, x)
    tstate, turn = boundaries.turn_step(state.turn, x, cfg.lag)
    estate, energy = boundaries.energy_step(state.energy, x)
    dstate, dec = boundaries.decide(bparams, state.decision, kinfo.zeta, True, turn, energy)
    return SegmenterState(kstate, dstate, tstate, estate), SegmenterInfo(kinfo, dec)


def settings_json(cfg: ksfa.KSFAConfig, kparams: ksfa.KSFAParams, bparams: boundaries.BoundaryParams,
                  energy_lag: int) -> dict:
    """The settings a segmentation ran with, as ``selfimitate segment``'s JSON holds them."""
    return {"ksfa_config": {"frame_size": list(cfg.frame_size), "capacity": cfg.capacity, "rank": cfg.rank,
                            "num_slow": cfg.num_slow, "kernel": cfg.kernel, "full_policy": cfg.full_policy,
                            "delta_with": cfg.delta_with, "lag": cfg.lag},
            "energy_lag": int(energy_lag),
            "ksfa_params": {k: float(v) for k, v in kparams._asdict().items()},
            "boundary_params": boundaries.to_python(bparams)}


def finish(state: SegmenterState) -> boundaries.Decision:
    """The end of the stream: the decision that closes an action still open (``ended`` False if none)."""
    return boundaries.close(state.decision)


@functools.partial(jax.jit, static_argnames="cfg")
def run(cfg: ksfa.KSFAConfig, kparams: ksfa.KSFAParams, bparams: boundaries.BoundaryParams, xs: Array,
        valid: Array, state: SegmenterState | None = None) -> tuple[SegmenterState, SegmenterInfo]:
    """:func:`update` scanned over an episode ``xs`` ``(T, m)``; padded frames (``valid`` False) leave
    Inc-KSFA's state alone and are no-ops for the rule (frame indices still count them, as in
    :func:`selfimitate_jax.boundaries.detect`). Every info leaf has a leading ``(T,)`` axis. Vmappable
    over episodes and over both parameter sets."""
    if state is None:
        state = init(cfg, kparams, bparams)

    def step(st, inp):
        x, ok = inp
        kst, kinfo = ksfa.update_valid(cfg, kparams, st.ksfa, x, ok)
        tst, turn = boundaries.turn_step(st.turn, x, cfg.lag)
        tst = jax.tree.map(lambda a, b: jnp.where(ok, a, b), tst, st.turn)
        est, energy = boundaries.energy_step(st.energy, x)
        est = jax.tree.map(lambda a, b: jnp.where(ok, a, b), est, st.energy)
        dst, dec = boundaries.decide(bparams, st.decision, kinfo.zeta, ok, turn, energy)
        return SegmenterState(kst, dst, tst, est), SegmenterInfo(kinfo, dec)

    xs = jnp.asarray(xs, ksfa._dtype(cfg))
    return jax.lax.scan(step, state, (xs, jnp.asarray(valid, bool)))


def segments(decisions: boundaries.Decision, final: boundaries.Decision | None = None
             ) -> list[tuple[int, int]]:
    """Replay a stream's decisions (leaves with a leading ``(T,)`` axis, e.g. ``run(...)[1].decision``)
    and the closing one (:func:`finish`) into inclusive ``[(start, end), ...]`` frame pairs (NumPy).

    Raises ``RuntimeError`` if the decisions are inconsistent (an end without a start, a join or a resume
    that does not name the last end), which the rule never produces.
    """
    return decided_segments(decisions, final)[0]


def decided_segments(decisions: boundaries.Decision, final: boundaries.Decision | None = None
                     ) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """:func:`segments`, and for each the frame at which its start and its end were decided: a start when
    it was confirmed, an end when it was confirmed or moved by a joining start; an end closed by
    ``final``, at the last frame."""
    d = jax.tree.map(np.asarray, decisions)
    starts: list[int] = []
    ends: list[int] = []
    at_start: list[int] = []
    at_end: list[int] = []
    for t in np.nonzero(d.started | d.ended | d.resumed)[0]:
        if d.resumed[t]:  # a bridged gap: the last action goes on, its end withdrawn
            if not ends or ends[-1] != int(d.moved_end[t]):
                raise RuntimeError(f"frame {t}: a resume withdraws end {int(d.moved_end[t])}, "
                                   f"but the last end is {ends[-1] if ends else None}")
            ends.pop()
            at_end.pop()
        if d.started[t]:
            if d.joined[t]:
                if not ends or ends[-1] != int(d.moved_end[t]):
                    raise RuntimeError(f"frame {t}: a join moves end {int(d.moved_end[t])}, "
                                       f"but the last end is {ends[-1] if ends else None}")
                ends[-1], at_end[-1] = int(d.start[t]) - 1, int(t)
            starts.append(int(d.start[t]))
            at_start.append(int(t))
        if d.ended[t]:
            ends.append(int(d.end[t]))
            at_end.append(int(t))
    if final is not None and bool(np.asarray(final.ended)):
        ends.append(int(np.asarray(final.end)))
        at_end.append(len(d.started) - 1)
    if len(starts) != len(ends) or any(e < s for s, e in zip(starts, ends)):
        raise RuntimeError(f"decisions gave {len(starts)} starts and {len(ends)} ends")
    return list(zip(starts, ends)), list(zip(at_start, at_end))
