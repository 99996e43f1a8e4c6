"""Units of a feature stream's channels: angles in degrees, radians or a servo's position steps.

:mod:`selfimitate_jax.streams` reads a stream with its units; here is what an angle unit means: which
names are degrees and radians, a Dynamixel servo's register as an angle (:data:`SERVO_UNITS`), one
turn in a unit's own values (:func:`full_turn`), and the unwrap of an angle that wraps around at ±180°
as a stream is read (:func:`unwrap_angles`, said by :func:`wraps_note`).
"""

from __future__ import annotations

import math

import numpy as np

from selfimitate_jax.errors import InputError

_DEG_UNITS = ("deg", "degree", "degrees", "°")
_RAD_UNITS = ("rad", "radian", "radians")
#: A Dynamixel servo's present-position register read as an angle: ``(zero, radians a step, steps)``.
#: ``mx28``: an MX-28, the DARwIn-OP's servo (4096 steps a turn, 2048 at the joint's zero); ``rx28``: an
#: RX-28 or AX-12, and the DARwIn-OP framework built for them (``MX28_1024``): 1024 steps over 300°, 512
#: at zero (ROBOTIS' e-manual; the framework's ``MX28::Value2Angle``). A hyphen may be written
#: (``MX-28``).
SERVO_UNITS = {"mx28": (2048.0, 2.0 * math.pi / 4096.0, 4096), "rx28": (512.0, math.radians(300.0) / 1024.0, 1024)}


def servo_unit(unit: str) -> tuple[float, float, int] | None:
    """The :data:`SERVO_UNITS` entry that ``unit`` names (case and a hyphen aside; ``ax12`` is ``rx28``'s),
    None for any other unit."""
    key = str(unit).lower().replace("-", "")
    return SERVO_UNITS.get("rx28" if key == "ax12" else key)


def full_turn(unit: str) -> float | None:
    """One turn in ``unit``'s own values: 360 for degrees, 2π for radians, a full-turn servo's steps
    (4096 for ``mx28``); None for any other unit (an ``rx28``'s 1024 steps span 300°)."""
    servo = servo_unit(unit)
    if servo is not None:
        return float(servo[2]) if math.isclose(servo[1] * servo[2], 2.0 * math.pi) else None
    u = str(unit).lower()
    return 360.0 if u in _DEG_UNITS else 2.0 * math.pi if u in _RAD_UNITS else None


def unwrap_angles(data: np.ndarray, names, units, path) -> tuple[np.ndarray, dict[str, int]]:
    """The channels in a servo's steps (:data:`SERVO_UNITS`) checked against the register (0 ≤ v < steps:
    else an :class:`InputError` naming channel, value and frame: that channel is in another unit), and the
    angles of a full turn (degrees, radians, an ``mx28``'s steps) unwrapped where they wrap around: a step
    of more than half a turn from one sample to the next (an MX-28's 4095 → 0, a logger's 179° → −180°,
    as a joint turns past ±180°; at the servo's 12.3 rad/s no joint turns that far between samples 0.26 s
    apart) is that joint going on turning. Returns the data and the wraps, per channel that had any."""
    wraps: dict[str, int] = {}
    out = data
    for i, u in enumerate(units):
        servo = servo_unit(u)
        col = data[:, i]
        if servo is not None:
            steps = servo[2]
            bad = np.flatnonzero((col < 0) | (col >= steps))
            if len(bad):
                raise InputError(f"{path}: channel {names[i]} in {u} has {col[bad[0]]:g} at frame {bad[0]}, "
                                 f"outside the servo's register (0 ≤ value < {steps}; give that channel's unit, "
                                 "e.g. deg or rad)")
        turn = full_turn(u)
        if turn is None:
            continue
        jump = np.diff(col)
        cross = np.abs(jump) > turn / 2
        if cross.any():
            out = out.copy() if out is data else out
            out[1:, i] = col[1:] - turn * np.cumsum(np.where(cross, np.sign(jump), 0.0))
            wraps[str(names[i])] = int(cross.sum())
    return out, wraps


def wraps_note(record: dict, path) -> str | None:
    """The stderr line where a stream's servo channels crossed their register's wrap (``record``: a
    :meth:`Stream.describe`), None where none did."""
    if not record.get("num_wraps"):
        return None
    names = record["wrapped"]
    n = record["num_wraps"]
    return (f"{path}: {', '.join(names[:4])}{', ...' if len(names) > 4 else ''} wrapped around at ±180° {n} "
            f"time{'s' if n > 1 else ''} (a step of more than half a turn between two samples; an MX-28's 4095 "
            "<-> 0): read as turning on past it, unwrapped")
