"""Plain Python start/end rule on ζ, written from :mod:`selfimitate_jax.boundaries`' description.

The paper decides "an action is in progress while ζ > τ" (§3.3, Eq. (18)); the rule around that
threshold (noise reference ν, hysteresis, minimum duration and gap, onset trace-back, join) is ours and
documented in :mod:`selfimitate_jax.boundaries`. This is its oracle: a frame-by-frame state machine that
keeps the whole ζ history in a list (no ring buffer), in float64, with each rule written as the module
docstring states it. Padded frames are not modelled: pass the valid frames only.
"""

from __future__ import annotations

import math

import numpy as np

STILL, PENDING_START, ACTION, PENDING_END = "still", "pending start", "action", "pending end"


def detect(zeta, tau=0.1, hysteresis=0.7, noise_gate=1.5, noise_rate=0.05, noise_init=1.0, onset_gate=3.0,
           min_duration=6, min_gap=2, smooth=1, join_gap=12, join_at_min=True, start_lead=3, history=32,
           reversal=-0.5, turn=None, bridge=0.0, bridge_rest=3, energy=None):
    """Segments ``[(start, end), ...]`` (inclusive) and, for each, the frames at which its start and its
    end were decided, of one ζ series.

    ``history``: how far back (frames) the rule may look — the onset trace-back and the join's search
    cover frames newer than ``t − history`` and at most ``history − 2`` frames back from the crossing.
    ``turn``: the motion cue of each frame (:func:`motion_turn`; None: 1 everywhere, no reversal).
    ``energy``: the motion energy of each frame (:func:`motion_energy`; None: 0 everywhere, no bridge).
    """
    z = [0.0 if not math.isfinite(float(v)) else float(v) for v in np.asarray(zeta, np.float64)]
    u = [1.0] * len(z) if turn is None else [
        1.0 if not math.isfinite(float(v)) else float(v) for v in np.asarray(turn, np.float64)]
    en = [0.0] * len(z) if energy is None else [
        0.0 if not math.isfinite(float(v)) else float(v) for v in np.asarray(energy, np.float64)]
    mode, run, cand, tail, tail_open = STILL, 0, 0, -1, False
    noise, noise_n, last_end = float(noise_init), 0, -1
    energy_ref, energy_n, rest, rested, prev_end = 0.0, 0, 0, True, -1
    starts, ends = [], []  # [frame, decided at]
    for t, zt in enumerate(z):
        et = en[t]
        # the bridge's picture: still unless the energy is above bridge × the still reference
        pic_still = energy_n == 0 or et <= bridge * energy_ref
        rest = rest + 1 if pic_still else 0
        level = max(tau, noise_gate * noise)
        onset = min(onset_gate * noise, level)
        low = hysteresis * level
        window = z[max(0, t - smooth + 1):t + 1]
        zs = sum(window) / len(window)
        new_mode = mode

        if mode == STILL and zs > level:
            new_mode, run, cand = PENDING_START, 1, t
            if min_duration <= 1:
                new_mode = ACTION
        elif mode == PENDING_START:
            if zs > low:
                run += 1
                if run >= min_duration:
                    new_mode = ACTION
            else:
                new_mode, run = STILL, 0
        elif mode == ACTION and not zs > low:
            new_mode, run, cand = PENDING_END, 1, t
            tail = t if zt > onset else t - 1
            tail_open = zt > onset
            rested = rest >= bridge_rest  # a dip begins: has the picture rested since?
            if min_gap <= 1:
                new_mode = STILL
                prev_end, last_end = last_end, t - 1
                ends.append([last_end, t])
        elif mode == PENDING_END:
            if zs > low and min(u[cand:t + 1]) < reversal:
                # the motion reversed across the dip: the end now, at the falling crossing (or its
                # tail); the rising frame, if above the level, begins a pending start
                prev_end, last_end = last_end, max(cand - 1, tail)
                ends.append([last_end, t])
                tail_open = False
                if zs > level:
                    new_mode, run, cand = PENDING_START, 1, t
                else:
                    new_mode, run = STILL, 0
            elif zs > low:
                new_mode, run = ACTION, 0
                tail_open = False
            else:
                run += 1
                if tail_open and zt > onset:
                    tail = t
                else:
                    tail_open = False
                if run >= min_gap:
                    new_mode = STILL
                    prev_end, last_end = last_end, max(cand - 1, tail)
                    ends.append([last_end, t])
        elif mode == ACTION:
            run = 0
        if not (mode == ACTION and not zs > low):  # (a dip that begins reset it above)
            rested = rested or rest >= bridge_rest

        if new_mode == ACTION and mode in (STILL, PENDING_START):  # a confirmed start
            rise = t if mode == STILL else cand
            start = rise
            while (rise - start + 1 <= history - 2 and start - 1 >= 0 and start - 1 > last_end
                   and start - 1 > t - history and z[start - 1] > onset):
                start -= 1
            if last_end >= 0 and start - last_end - 1 <= join_gap and start - 1 > last_end:
                if join_at_min:  # the frame of least ζ in (last end, start], the latest of equals
                    gap = [f for f in range(start, start - (history - 2), -1)
                           if f > last_end and f > t - history and f >= 0]
                    start = min(gap, key=lambda f: z[f])
                ends[-1] = [start - 1, t]
                starts.append([start, t])
            elif last_end >= 0 and start - last_end - 1 > join_gap and bridge > 0 and not rested:
                # a gap longer than the join gap that the picture never rested in: the last action goes
                # on, its end withdrawn
                ends.pop()
                last_end = prev_end
            else:  # after a pause: start_lead frames earlier, keeping a still frame after the last end
                start = min(start, max(start - start_lead, last_end + 2 if last_end >= 0 else 0))
                starts.append([start, t])
            run = 0

        # the energy's still reference: a plain mean over the first 1/noise_rate frames judged still,
        # then an EMA over those whose picture is still (its energy within bridge × the reference)
        if new_mode == STILL and mode == STILL and et > 0 and (
                energy_n * noise_rate < 1 or (energy_n > 0 and et <= bridge * energy_ref)):
            energy_n += 1
            energy_ref += max(noise_rate, 1.0 / energy_n) * (et - energy_ref)
        if new_mode == STILL and mode == STILL and zt > 0:  # ν over still frames with ζ defined
            noise_n += 1
            rate = max(noise_rate, 1.0 / noise_n)
            log_nu = math.log(max(noise, 1e-12))
            noise = math.exp(log_nu + rate * (math.log(min(max(zt, 1e-12), max(level, 1e-12))) - log_nu))
        mode = new_mode

    if mode in (ACTION, PENDING_END) and z:  # the end of the stream closes an open action
        ends.append([max(cand - 1, tail) if mode == PENDING_END else len(z) - 1, len(z) - 1])
    if len(starts) != len(ends):
        raise RuntimeError(f"{len(starts)} starts, {len(ends)} ends")
    return ([(s[0], e[0]) for s, e in zip(starts, ends)], [(s[1], e[1]) for s, e in zip(starts, ends)])


def motion_energy(xs, lag=8, dark=1e-3):
    """The bridge's motion energy of frames ``xs`` (T, m), frame by frame in float64: the RMS over pixels
    of x_t − r·x_{t−lag}, r = mean(x_t) / mean(x_{t−lag}) (1 where mean(x_{t−lag}) ≤ ``dark`` or a mean
    is not finite); 0 for t < lag and where it is not finite."""
    xs = np.asarray(xs, np.float64)
    out = np.zeros(len(xs))
    for t in range(lag, len(xs)):
        m, mb = float(np.mean(xs[t])), float(np.mean(xs[t - lag]))
        r = m / mb if mb > dark and math.isfinite(m) and math.isfinite(mb) else 1.0
        d = xs[t] - r * xs[t - lag]
        v = math.sqrt(float(d @ d) / d.size)
        out[t] = v if math.isfinite(v) else 0.0
    return out


def motion_turn(xs, lag=2):
    """The reversal rule's motion cue of frames ``xs`` (T, m), frame by frame in float64: the cosine of
    x_t − x_{t−lag} and x_{t−lag} − x_{t−2·lag}; 1 for t < 2·lag and where a difference is zero or not
    finite."""
    xs = np.asarray(xs, np.float64)
    out = np.ones(len(xs))
    for t in range(2 * lag, len(xs)):
        a, b = xs[t] - xs[t - lag], xs[t - lag] - xs[t - 2 * lag]
        den = math.sqrt(float(a @ a) * float(b @ b))
        c = min(1.0, max(-1.0, float(a @ b) / den)) if den > 0 else 1.0
        out[t] = c if math.isfinite(c) and den > 0 else 1.0
    return out
