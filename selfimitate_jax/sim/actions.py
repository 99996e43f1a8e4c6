"""The action library of the paper's Table 3 and episode schedules built from it.

Our reading of the labels (DESIGN.md; the paper does not define them). Angles are joint targets in rad,
signs as in ``assets/darwin_op.xml`` (+ShoulderX = arm swings forward/up, +ArmUpperX = abduction,
+ArmLowerX = elbow flexion); every other joint keeps its value.

=========  =====================================================================================
RAR180     right arm sagittal raise to straight overhead: ShoulderR 0 → π; RAL180 returns it to 0
LAR180     the same with the left arm (ShoulderL); LAL180 lowers it
BAR180     both arms overhead together; BAL180 lowers both
RAR90      right arm lateral raise to horizontal: ArmUpperR 0 → π/2 (RAL90 back); LAR90/LAL90 left
BAR90      both arms lateral to horizontal; BAL90 back
RRAF       right arm front to horizontal with the elbow bent 90° (forearm up): ShoulderR π/2, ArmLowerR π/2
RLAF       the same, left arm; RBAF both arms; LRAF / LLAF / LBAF return them
RRAF90     right arm front to horizontal, elbow straight: ShoulderR π/2; RLAF90 left; RBAF90 both;
           LRAF90 / LLAF90 / LBAF90 return them
BOD        bow: both hips flex 1.0 rad; the ankles lean the legs back 0.220 rad so the static centre of
           mass stays over the centre of the soles; BOU returns upright
SQD        squat: hips −0.9, knees 1.8, ankles −0.9 (torso stays upright over the ankles); SQU stands up
RKE        right kick, one full kick-and-return action from standing: shift the weight onto the left foot
           (both hip and ankle rolls 0.25 rad), lift the right foot (hip −0.6, knee 1.2, ankle −0.6),
           extend the kick (hip −0.9, knee 0.2, ankle 0.3), retract to the lifted pose, lower the foot
           to hover ≈ 4 mm above the floor (hip −0.2, knee 0.4, ankle −0.2), then straighten the leg
           while shifting the weight back (a short, hence gentle, segment: the foot never stamps).
           The support ankle pitch keeps the static centre of mass over the support sole's centre in
           every phase (values solved once on the model and checked by a test). LKE mirrors it.
=========  =====================================================================================

Each action is a chain of segments (most have one); in a segment all of its joints move together along
one normalised velocity profile (:func:`profile`): a trapezoid whose ramps are raised cosines of
:data:`RAMP_TIME` s (so acceleration is continuous), cruising at the action's peak speed — 1.0, 2.5 or
4.0 rad/s in the paper — on the joint that moves furthest. A segment too short to reach the peak speed in
two ramps runs ramp-up then ramp-down (its peak is lower); the kick's weight shift is such a segment at
every speed, which keeps it gentle enough to balance.

Schedules: a "fixed" group holds :data:`FIXED_PAUSE` s still between actions (or the pauses given), a
"fluid" group none;
every episode opens with :data:`LEAD_IN` s and closes with :data:`TAIL` s of standing still. Actions come
in pairs (raise then lower, down then up) that must stay in order, because each "lower" action starts
from the pose its "raise" reached; RKE and LKE start and end standing. A seeded shuffle permutes the 16
units (14 pairs and the two kicks), so every action starts from the pose it expects.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from selfimitate_jax.errors import InputError
from selfimitate_jax.sim.model import FPS, JOINT_NAMES, NUM_JOINTS

#: The 30 labels of Table 3, in the table's order.
ACTION_LABELS: tuple[str, ...] = (
    "RAR180", "RAL180", "LAR180", "LAL180", "BAR180", "BAL180", "LAR90", "LAL90", "RAR90", "RAL90",
    "BAR90", "BAL90", "RBAF", "LBAF", "RLAF90", "LLAF90", "RRAF", "LRAF", "RRAF90", "LRAF90",
    "RLAF", "LLAF", "RBAF90", "LBAF90", "BOD", "BOU", "SQD", "SQU", "RKE", "LKE",
)
DESCRIPTIONS: dict[str, str] = dict(zip(ACTION_LABELS, (
    "Right Arm Raise 180°", "Right Arm Lower 180°", "Left Arm Raise 180°", "Left Arm Lower 180°",
    "Both Arms Raise 180°", "Both Arms Lower 180°", "Left Arm Raise 90°", "Left Arm Lower 90°",
    "Right Arm Raise 90°", "Right Arm Lower 90°", "Both Arms Raise 90°", "Both Arms Lower 90°",
    "Raise Both Arms Front", "Lower Both Arms Front", "Raise Left Arm Front 90°",
    "Lower Left Arm Front 90°", "Raise Right Arm Front", "Lower Right Arm Front",
    "Raise Right Arm Front 90°", "Lower Right Arm Front 90°", "Raise Left Arm Front",
    "Lower Left Arm Front", "Raise Both Arms Front 90°", "Lower Both Arms Front 90°", "Bow Down",
    "Bow Up", "Squat Down", "Squat Up", "Right Kick Extend", "Left Kick Extend",
)))

SPEEDS: tuple[float, ...] = (1.0, 2.5, 4.0)
GROUPS: tuple[str, ...] = ("fixed", "fluid")
RAMP_TIME = 0.25   # s, each raised-cosine acceleration / deceleration ramp
FIXED_PAUSE = 1.0  # s of stillness between actions in the "fixed" group
LEAD_IN = 1.5      # s of standing still before the first action
TAIL = 1.0         # s of standing still after the last action
MAX_DURATION = 3600.0  # s: the longest episode a schedule may describe (108,000 frames, ~2 GB of frames)

_J = {name: i for i, name in enumerate(JOINT_NAMES)}
HALF_PI = math.pi / 2

# Balance constants, solved on the model (tests/test_sim_actions.py checks the static centre of mass).
BOW_HIP = -1.0
BOW_ANKLE = 0.2202
SQUAT = 0.9
KICK_SHIFT = 0.25
KICK_LIFT = {"hip": -0.6, "knee": 1.2, "ankle": -0.6, "support_ankle": -0.014}
KICK_EXTEND = {"hip": -0.9, "knee": 0.2, "ankle": 0.3, "support_ankle": 0.052}
KICK_HOVER = {"hip": -0.2, "knee": 0.4, "ankle": -0.2, "support_ankle": -0.020}  # sole ≈ 4 mm up


def standing_pose() -> np.ndarray:
    """The rest pose every episode starts and ends in: all 20 joints at 0 (arms down, legs straight)."""
    return np.zeros(NUM_JOINTS)


def _both(name: str, value: float) -> dict[str, float]:
    return {name + "R": value, name + "L": value}


def _kick_keyframes(side: str) -> list[dict[str, float]]:
    kick, support = side, "L" if side == "R" else "R"
    shift = {f"Pelv{kick}": KICK_SHIFT, f"Foot{kick}": -KICK_SHIFT,
             f"Pelv{support}": -KICK_SHIFT, f"Foot{support}": KICK_SHIFT}

    def leg(p):
        return {f"LegUpper{kick}": p["hip"], f"LegLower{kick}": p["knee"], f"Ankle{kick}": p["ankle"],
                f"Ankle{support}": p["support_ankle"]}

    # The foot comes down to hover just above the floor at the action's speed; it touches down during
    # the short (hence gentle) last segment that also shifts the weight back, so it never stamps.
    settle = {k: 0.0 for k in [*shift, *leg(KICK_HOVER)]}
    return [shift, leg(KICK_LIFT), leg(KICK_EXTEND), leg(KICK_LIFT), leg(KICK_HOVER), settle]


def _raise_keyframes() -> dict[str, dict[str, float]]:
    """The single keyframe each raise/down action moves to."""
    return {
        "RAR180": {"ShoulderR": math.pi}, "LAR180": {"ShoulderL": math.pi},
        "BAR180": _both("Shoulder", math.pi),
        "RAR90": {"ArmUpperR": HALF_PI}, "LAR90": {"ArmUpperL": HALF_PI},
        "BAR90": _both("ArmUpper", HALF_PI),
        "RRAF": {"ShoulderR": HALF_PI, "ArmLowerR": HALF_PI},
        "RLAF": {"ShoulderL": HALF_PI, "ArmLowerL": HALF_PI},
        "RBAF": {**_both("Shoulder", HALF_PI), **_both("ArmLower", HALF_PI)},
        "RRAF90": {"ShoulderR": HALF_PI}, "RLAF90": {"ShoulderL": HALF_PI},
        "RBAF90": _both("Shoulder", HALF_PI),
        "BOD": {**_both("LegUpper", BOW_HIP), **_both("Ankle", BOW_ANKLE)},
        "SQD": {**_both("LegUpper", -SQUAT), **_both("LegLower", 2 * SQUAT), **_both("Ankle", -SQUAT)},
    }


#: raise/down label → its lower/up partner.
PAIRS: dict[str, str] = {
    "RAR180": "RAL180", "LAR180": "LAL180", "BAR180": "BAL180", "LAR90": "LAL90", "RAR90": "RAL90",
    "BAR90": "BAL90", "RBAF": "LBAF", "RLAF90": "LLAF90", "RRAF": "LRAF", "RRAF90": "LRAF90",
    "RLAF": "LLAF", "RBAF90": "LBAF90", "BOD": "BOU", "SQD": "SQU",
}
SINGLES: tuple[str, ...] = ("RKE", "LKE")


@dataclasses.dataclass(frozen=True)
class Action:
    """One labelled action: the poses its joints must start from, and its chain of keyframes."""

    label: str
    start: dict[str, float]              # required values of the joints it moves
    keyframes: tuple[dict[str, float], ...]

    @property
    def joints(self) -> tuple[str, ...]:
        return tuple(sorted({j for k in self.keyframes for j in k}))


def library() -> dict[str, Action]:
    """All 30 actions by label."""
    out: dict[str, Action] = {}
    for up, down in PAIRS.items():
        key = _raise_keyframes()[up]
        out[up] = Action(up, {j: 0.0 for j in key}, (key,))
        out[down] = Action(down, dict(key), ({j: 0.0 for j in key},))
    for label, side in zip(SINGLES, ("R", "L")):
        frames = tuple(_kick_keyframes(side))
        out[label] = Action(label, {j: 0.0 for k in frames for j in k}, frames)
    return {label: out[label] for label in ACTION_LABELS}


# --- velocity profile ------------------------------------------------------------------------------

def segment_duration(distance: float, speed: float, ramp: float = RAMP_TIME) -> float:
    """Duration of a move of ``distance`` rad (the furthest joint) at peak ``speed`` rad/s."""
    if distance <= 0:
        return 0.0
    peak = min(speed, distance / ramp)
    return distance / peak + ramp


def profile(t: np.ndarray, duration: float, ramp: float = RAMP_TIME) -> np.ndarray:
    """Normalised progress s(t) ∈ [0, 1] of a segment of ``duration`` s (0 before, 1 after).

    Velocity ramps up as a raised cosine over ``ramp`` s, cruises, and ramps down symmetrically; the
    cruise speed is ``1 / (duration - ramp)`` in units of the segment's distance per second.
    """
    t = np.clip(np.asarray(t, dtype=np.float64), 0.0, duration)
    cruise = duration - 2 * ramp                     # >= 0 by construction
    vel = 1.0 / (duration - ramp)
    up = 0.5 * vel * (t - ramp / math.pi * np.sin(math.pi * t / ramp))
    mid = vel * (ramp / 2 + (t - ramp))
    td = t - ramp - cruise
    down = vel * (ramp / 2 + cruise) + 0.5 * vel * (td + ramp / math.pi * np.sin(math.pi * td / ramp))
    return np.where(t < ramp, up, np.where(t <= ramp + cruise, mid, down))


# --- schedules -------------------------------------------------------------------------------------

class Segment(NamedTuple):
    t0: float               # s, start of motion
    duration: float         # s
    q0: np.ndarray          # (20,) pose at t0
    q1: np.ndarray          # (20,) pose at t0 + duration


class Schedule(NamedTuple):
    """A commanded episode: what every joint is told to do, and when each action moves."""

    labels: tuple[str, ...]
    t_start: np.ndarray     # (A,) s, first instant of commanded motion of each action
    t_end: np.ndarray       # (A,) s, last instant of commanded motion
    duration: float         # s, whole episode (lead-in and tail included)
    segments: tuple[Segment, ...]
    pose0: np.ndarray       # (20,) pose at t = 0

    @property
    def num_frames(self) -> int:
        """Frames at 30 Hz covering [0, duration] (frame k is the state at time k / 30)."""
        return int(math.floor(self.duration * FPS + 1e-9)) + 1

    def targets(self, times: np.ndarray) -> np.ndarray:
        """Commanded joint angles ``(len(times), 20)`` at ``times`` (s)."""
        times = np.asarray(times, dtype=np.float64)
        q = np.broadcast_to(self.pose0, times.shape + (NUM_JOINTS,)).copy()
        for seg in self.segments:
            active = times >= seg.t0
            if not active.any():
                break
            s = profile(times[active] - seg.t0, seg.duration)
            q[active] = seg.q0 + s[:, None] * (seg.q1 - seg.q0)
        return q

    def frame_bounds(self, fps: float = FPS) -> tuple[np.ndarray, np.ndarray]:
        """``(starts, ends)``: each action's first and last frame (30 Hz, or ``fps``) whose commanded
        velocity ≠ 0.

        Motion is commanded on the open interval (t_start, t_end), so start = the first frame time
        strictly after t_start and end = the last strictly before t_end.
        """
        starts = np.floor(self.t_start * fps + 1e-9).astype(np.int64) + 1
        ends = np.ceil(self.t_end * fps - 1e-9).astype(np.int64) - 1
        return starts, ends

    def peak_speeds(self) -> np.ndarray:
        """``(A,)`` rad/s: the fastest joint speed each action reaches (over its moves).

        A move of ``d`` rad cannot cruise at more than ``d / RAMP_TIME`` (its two raised-cosine ramps
        already cover it, :func:`segment_duration`), so an action made only of moves shorter than
        ``speed · RAMP_TIME`` peaks below the requested speed.
        """
        peaks = np.zeros(len(self.labels))
        for seg in self.segments:
            k = int(np.searchsorted(self.t_start, seg.t0 + 1e-9, side="right")) - 1
            peak = float(np.max(np.abs(seg.q1 - seg.q0))) / (seg.duration - RAMP_TIME)
            peaks[k] = max(peaks[k], peak)
        return peaks

    def moving(self, times: np.ndarray) -> np.ndarray:
        """Whether any joint is commanded to move at ``times`` (bool, same shape)."""
        times = np.asarray(times, dtype=np.float64)
        out = np.zeros(times.shape, dtype=bool)
        for seg in self.segments:
            out |= (times > seg.t0) & (times < seg.t0 + seg.duration)
        return out


def check_labels(labels) -> tuple[str, ...]:
    """Validate a list of labels (InputError names the bad one and lists the valid ones)."""
    labels = tuple(labels)
    if not labels:
        raise InputError("the action list is empty; valid labels: " + ",".join(ACTION_LABELS))
    for label in labels:
        if label not in ACTION_LABELS:
            raise InputError(f"unknown action {label!r}; valid labels: " + ",".join(ACTION_LABELS))
    return labels


def shuffled_units(seed: int, labels=ACTION_LABELS) -> tuple[str, ...]:
    """``labels`` re-ordered by a seeded shuffle of their units (pairs stay raise-then-lower)."""
    labels = check_labels(labels)
    units: list[list[str]] = []
    i = 0
    while i < len(labels):
        if labels[i] in PAIRS and i + 1 < len(labels) and labels[i + 1] == PAIRS[labels[i]]:
            units.append([labels[i], labels[i + 1]])
            i += 2
        else:
            units.append([labels[i]])
            i += 1
    order = np.random.default_rng(seed).permutation(len(units))
    return tuple(label for k in order for label in units[k])


def check_pauses(pauses, group: str, num_actions: int) -> np.ndarray:
    """The still time between consecutive actions, ``(num_actions - 1,)`` float64 s.

    ``pauses`` None: :data:`FIXED_PAUSE` each ("fixed") or none ("fluid"); a number: that each; a
    sequence: one per gap. Only the "fixed" group pauses.

    Raises:
      InputError: a negative or non-finite pause, a sequence of the wrong length, or pauses given to the
        "fluid" group.
    """
    gaps = max(num_actions - 1, 0)
    if pauses is None:
        return np.full(gaps, FIXED_PAUSE if group == "fixed" else 0.0)
    if group != "fixed":
        raise InputError(f"pauses are for the 'fixed' group; the {group!r} group has none")
    try:
        arr = np.asarray(pauses, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"pauses must be numbers of seconds, got {pauses!r}") from None
    if arr.ndim == 0:
        arr = np.full(gaps, float(arr))
    if arr.shape != (gaps,):
        raise InputError(f"{num_actions} actions need {gaps} pauses, got {arr.size}")
    bad = arr[~(np.isfinite(arr) & (arr >= 0))]
    if bad.size:
        raise InputError(f"a pause must be a number of seconds >= 0, got {bad[0]}")
    return arr


def check_speeds(speed, num_actions: int) -> np.ndarray:
    """Each action's peak joint speed, ``(num_actions,)`` float64 rad/s, from one number for all or one
    per action.

    Raises:
      InputError: a speed that is not a positive finite number, or a sequence of the wrong length.
    """
    if isinstance(speed, (int, float)) and not isinstance(speed, bool):
        arr = np.full(num_actions, float(speed))
    else:
        try:
            arr = np.asarray(speed, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise InputError(f"speed must be a positive number of rad/s, got {speed!r}") from None
        if arr.size == 1:  # a one-element array or a NumPy scalar: one speed for all
            arr = np.full(num_actions, float(arr[0]))
        elif arr.shape != (num_actions,):
            raise InputError(f"{num_actions} actions need 1 or {num_actions} speeds, got {arr.size}")
    bad = arr[~(np.isfinite(arr) & (arr > 0))]
    if bad.size:
        raise InputError(f"speed must be a positive number of rad/s, got {bad[0]:g}")
    return arr


def _order_hint(label: str, labels, last: int | None) -> str:
    """What to put before ``label``: the action that returns the joint the action at position ``last``
    (0-based) left out of place, else the one ``label`` returns from."""
    if last is not None and labels[last] in PAIRS:
        return (f" ({labels[last]} at position {last + 1} left it there: put {PAIRS[labels[last]]} "
                f"before {label})")
    need = [k for k, v in PAIRS.items() if v == label]
    return f" (put {need[0]} before it)" if need else ""


def build_schedule(labels, speed, group: str, pauses=None) -> Schedule:
    """The commanded trajectory of an episode performing ``labels`` in order.

    ``speed``: the peak joint speed in rad/s, one for all actions or one per action
    (:func:`check_speeds`). ``pauses``: the still time between actions (:func:`check_pauses`; default
    :data:`FIXED_PAUSE` in the "fixed" group).

    Raises:
      InputError: an unknown label, an empty list, speed ≤ 0, an unknown group, a bad pause, or an
        action whose starting pose is not where the previous actions left the robot (e.g. RAL180 before
        RAR180).
    """
    labels = check_labels(labels)
    speeds = check_speeds(speed, len(labels))
    if group not in GROUPS:
        raise InputError(f"unknown group {group!r}; valid: {', '.join(GROUPS)}")
    gaps = check_pauses(pauses, group, len(labels))
    lib = library()
    pose = standing_pose()
    pose0 = pose.copy()
    t = LEAD_IN
    segments: list[Segment] = []
    t_start, t_end = [], []
    moved_by: dict[str, int] = {}  # joint → the position of the action that last moved it
    for n, label in enumerate(labels):
        action = lib[label]
        for joint, value in action.start.items():
            if abs(pose[_J[joint]] - value) > 1e-9:
                raise InputError(f"action {label!r} at position {n + 1} expects {joint}={value:.3f} rad "
                                 f"but the robot is at {pose[_J[joint]]:.3f}"
                                 f"{_order_hint(label, labels, moved_by.get(joint))}")
        if n > 0:
            t += float(gaps[n - 1])
        t_start.append(t)
        for key in action.keyframes:
            target = pose.copy()
            for joint, value in key.items():
                target[_J[joint]] = value
                if abs(value - pose[_J[joint]]) > 1e-9:
                    moved_by[joint] = n
            dur = segment_duration(float(np.max(np.abs(target - pose))), float(speeds[n]))
            if dur > 0:
                segments.append(Segment(t, dur, pose.copy(), target))
            t += dur
            pose = target
        t_end.append(t)
    if not t + TAIL <= MAX_DURATION:
        raise InputError(f"the episode would last {t + TAIL:.4g} s, more than {MAX_DURATION:g} s "
                         f"({int(MAX_DURATION * FPS)} frames of 160×120); use shorter pauses, higher "
                         "speeds or fewer actions")
    return Schedule(labels, np.array(t_start), np.array(t_end), t + TAIL, tuple(segments), pose0)


def control_targets(schedule: Schedule, timestep: float, steps_per_frame: int) -> np.ndarray:
    """Position-servo targets at the physics rate, ``((T - 1) * steps_per_frame, 20)`` float64.

    Row n is the target held during physics step n (time n·timestep → (n+1)·timestep); frame k of the
    episode is the state after k·steps_per_frame steps. Both the MJX and the C-engine rollouts consume
    exactly these rows.
    """
    num_steps = (schedule.num_frames - 1) * steps_per_frame
    return schedule.targets(np.arange(num_steps) * timestep)
