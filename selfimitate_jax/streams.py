"""Feature streams beyond video frames: joint-angle (or any sensor) recordings as ``(T, C)`` arrays.

Inc-KSFA (:mod:`selfimitate_jax.ksfa`) runs on any stream of feature vectors and TGAR-HMM
(:mod:`selfimitate_jax.library`) learns from any joint-angle stream. This module reads such streams and
keeps what a number needs to mean something: the frame rate, the channel names and their units.

Files (:func:`load_stream` dispatches on the suffix):

- ``.dat`` / ``.txt``: whitespace-separated text, one frame a line; ``#`` starts a comment; an optional
  first row of names only.
- ``.csv``: comma-separated text (or ``;``-separated with decimal commas, as a spreadsheet in a language
  that writes 0,5 exports it); an optional first row of channel names, each optionally with its unit in
  brackets (``lhumerus.rz [deg]`` or ``lhumerus.rz (deg)``). Quoted fields, a byte-order mark and a
  delimiter ending every line are read as spreadsheets and loggers write them.
- ``.npy``: a 2-D (or 1-D, one channel) numeric array (no pickles).

Metadata, first found wins, per field: the caller's arguments (CLI ``--fps``, ``--channels``,
``--units``); a JSON sidecar ``FILE.json`` (e.g. ``walk.csv.json``) or ``STEM.json`` with keys ``fps``,
``channel_names``, ``units`` (a JSON holding ``segments``, ``segment``'s output, is not one); comment
lines ``# fps: 30`` / ``# units: deg, deg, m`` in text files; the CSV header; a known dataset layout
(the CMU ``mocap6`` folder, :mod:`selfimitate_jax.mocap`). The frame rate has no default: a stream whose
rate is unknown is an :class:`InputError` (durations in seconds, e.g. a minimum action length, mean
nothing without it). Missing names become ``ch0, ch1, …``; missing units ``"?"``. The text and the
sidecar are read by :mod:`selfimitate_jax.stream_text`.

A column of the frames' times (a logger's or ``rostopic echo -p``'s timestamps: named ``t``, ``time``,
``timestamp``, ``stamp`` or ``%time``, or the one ``time_column`` names) is not a channel: it is taken out
into :attr:`Stream.times_s`, in its stated unit (``time [ms]``, ``time_ns``; else seconds, checked against
a plausible rate). Where no rate is given the times give it (the period :func:`selfimitate_jax.rate.clock`
finds), and where a recorder dropped frames, :func:`segment_on_clock` places the rest on its clock as a
variable-rate video's are placed (results/variable_rate.md).

Non-finite values are an :class:`InputError` naming the first one, unless ``nonfinite="hold"``: then
each is replaced by the channel's previous finite value (the first finite value for a leading run) and
the number replaced is kept in :attr:`Stream.num_filled`, so nothing is silently altered.

Units: a channel in degrees, or in a servo's position steps (``mx28``, the DARwIn-OP's MX-28: 4096 a turn,
2048 at zero; ``rx28``: 1024 over 300°, :mod:`selfimitate_jax.stream_units`), is learned in radians
(:meth:`Stream.to_radians`) and written back in its own unit; any other unit is kept as it is. An angle
(degrees, radians, an MX-28's steps) that wraps around at ±180° between two samples is unwrapped on
reading, counted in :attr:`Stream.num_wraps`.

Preprocessing for Inc-KSFA lives here too, because it is the same for every stream:
:func:`delay_embed` (causal time-delay embedding, so the online segmenter sees a few frames of motion at
once) and :func:`rms_scale` (one scalar amplitude of the stream, for a kernel width stated relative to
the stream's own scale).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path
from typing import Sequence

import numpy as np

from selfimitate_jax.errors import InputError
from selfimitate_jax.stream_text import read_sidecar, read_text
from selfimitate_jax.stream_units import _DEG_UNITS, servo_unit, unwrap_angles

SUFFIXES = (".dat", ".txt", ".csv", ".npy")
#: Column names read as the frames' times (case-insensitive; a unit after ``_`` as in ``time_ms``):
#: ``t``, ``time``, ``timestamp``, ``stamp``, ``%time`` (``rostopic echo -p``'s, in nanoseconds).
_TIME_NAME = re.compile(r"^(?P<ros>%)?(?:t|time|times|timestamp|time_stamp|stamp)(?:_(?P<unit>s|ms|us|ns))?$",
                        re.IGNORECASE)
#: A time column's units, in seconds.
TIME_UNITS = {"s": 1.0, "sec": 1.0, "secs": 1.0, "second": 1.0, "seconds": 1.0, "ms": 1e-3, "msec": 1e-3,
              "us": 1e-6, "µs": 1e-6, "usec": 1e-6, "ns": 1e-9, "nsec": 1e-9}
#: The frame rates (Hz) a time column of no stated unit may show when read as seconds; outside them its
#: unit must be named (milliseconds read as seconds show a rate 1000 times too slow).
TIME_RATES = (1.0, 10000.0)


@dataclasses.dataclass(frozen=True)
class Stream:
    """A recorded feature stream: ``T`` frames of ``C`` channels at ``fps`` frames per second.

    Attributes:
      data: ``(T, C)`` float32.
      fps: frames per second (> 0).
      channel_names: ``C`` names.
      units: ``C`` unit strings ("deg", "rad", "m", "?" …).
      source: where it came from (a path or a description).
      num_filled: non-finite values replaced under ``nonfinite="hold"`` (0 otherwise).
      times_s: ``(T,)`` float64 seconds, each frame's time as the file's time column gives it (None: the
        file has none, the frames are ``1 / fps`` apart).
      time_column: the name of the column the times were read from (None: none), and ``time_unit`` the
        unit they were read in (``"s"``, ``"ms"``, ``"us"``, ``"ns"``).
      fps_from: where ``fps`` came from: ``"given"`` (the caller, a sidecar, a comment, the header or a
        known layout) or ``"times"`` (the period the times show, :func:`selfimitate_jax.rate.clock`).
      num_wraps: how often an angle channel (degrees, radians, an ``mx28``'s steps) wrapped around at ±180°
        (an MX-28's 4095 ↔ 0) and was unwrapped on reading (:func:`load_stream`); ``wrapped``: those channels.
    """

    data: np.ndarray
    fps: float
    channel_names: tuple[str, ...]
    units: tuple[str, ...]
    source: str = ""
    num_filled: int = 0
    times_s: np.ndarray | None = None
    time_column: str | None = None
    time_unit: str | None = None
    fps_from: str = "given"
    num_wraps: int = 0
    wrapped: tuple[str, ...] = ()

    def __post_init__(self):
        data = np.asarray(self.data)
        if data.ndim != 2:
            raise InputError(f"stream {self.source or ''} must be 2-D (T, C), got shape {data.shape}")
        if data.shape[0] < 1 or data.shape[1] < 1:
            raise InputError(f"stream {self.source or ''} is empty: shape {data.shape}")
        if not (isinstance(self.fps, (int, float)) and math.isfinite(self.fps) and self.fps > 0):
            raise InputError(f"stream {self.source or ''}: fps must be a positive number, got {self.fps!r}")
        if len(self.channel_names) != data.shape[1]:
            raise InputError(f"stream {self.source or ''}: {len(self.channel_names)} channel names for "
                             f"{data.shape[1]} channels")
        if len(self.units) != data.shape[1]:
            raise InputError(f"stream {self.source or ''}: {len(self.units)} units for {data.shape[1]} channels")
        if len(set(self.channel_names)) != len(self.channel_names):
            dup = sorted({n for n in self.channel_names if self.channel_names.count(n) > 1})
            raise InputError(f"stream {self.source or ''}: duplicate channel names {dup}")
        if self.times_s is not None:
            times = np.asarray(self.times_s, np.float64).reshape(-1)
            if len(times) != data.shape[0]:
                raise InputError(f"stream {self.source or ''}: {len(times)} frame times for {data.shape[0]} frames")
            object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "data", np.ascontiguousarray(data, dtype=np.float32))
        object.__setattr__(self, "fps", float(self.fps))
        object.__setattr__(self, "channel_names", tuple(str(n) for n in self.channel_names))
        object.__setattr__(self, "units", tuple(str(u) for u in self.units))

    @property
    def num_frames(self) -> int:
        return int(self.data.shape[0])

    @property
    def num_channels(self) -> int:
        return int(self.data.shape[1])

    @property
    def duration_s(self) -> float:
        """The frames' span: the last frame lasts one period (``1 / fps``)."""
        if self.times_s is None:
            return self.num_frames / self.fps
        return float(self.times_s[-1] - self.times_s[0]) + 1.0 / self.fps

    def clock(self):
        """Where the frames lie on the recorder's clock (:func:`selfimitate_jax.rate.clock` of the times, at
        ``fps`` unless it came from the times); None where the stream has no times."""
        from selfimitate_jax import rate

        if self.times_s is None:
            return None
        return rate.clock(self.times_s * 1000.0, None if self.fps_from == "times" else self.fps)

    def frames(self, seconds: float) -> int:
        """A duration in seconds as a whole number of frames at this stream's rate (at least 1)."""
        if not math.isfinite(seconds) or seconds < 0:
            raise InputError(f"a duration must be a finite number of seconds >= 0, got {seconds!r}")
        return max(1, int(round(seconds * self.fps)))

    def to_radians(self) -> "Stream":
        """Channels in degrees or in servo steps (``stream_units.SERVO_UNITS``: ``(value − zero) · step`` rad)
        converted to radians (others unchanged): TGAR-HMM's γ is in rad². The register's range is
        checked, and an angle's wrap at ±180° unwrapped, where a file is read (:func:`load_stream`)."""
        data = self.data.astype(np.float64)
        units = list(self.units)
        for i, u in enumerate(self.units):
            servo = servo_unit(u)
            if u.lower() in _DEG_UNITS:
                data[:, i] = np.deg2rad(data[:, i])
            elif servo is not None:
                data[:, i] = (data[:, i] - servo[0]) * servo[1]
            else:
                continue
            units[i] = "rad"
        return dataclasses.replace(self, data=data.astype(np.float32), units=tuple(units))

    def select(self, channels: Sequence[str]) -> "Stream":
        """A stream of the named channels only, in the given order."""
        missing = [c for c in channels if c not in self.channel_names]
        if missing:
            raise InputError(f"unknown channels {missing}; the stream has {list(self.channel_names)}")
        idx = [self.channel_names.index(c) for c in channels]
        return dataclasses.replace(self, data=self.data[:, idx], channel_names=tuple(channels),
                                   units=tuple(self.units[i] for i in idx))

    def describe(self) -> dict:
        """Metadata as a JSON-able dict (what results files record beside the numbers)."""
        return {"source": self.source, "num_frames": self.num_frames, "fps": self.fps,
                "duration_s": round(self.duration_s, 6), "channel_names": list(self.channel_names),
                "units": list(self.units), "num_filled": int(self.num_filled), "fps_from": self.fps_from,
                "time_column": self.time_column, "time_unit": self.time_unit, "num_wraps": int(self.num_wraps),
                "wrapped": list(self.wrapped)}


# ----------------------------------------------------------------------------------------- loading
def default_channel_names(num_channels: int) -> list[str]:
    """``ch0, ch1, …``: the names of a stream's channels where nothing names them."""
    return [f"ch{i}" for i in range(num_channels)]


def column_order(names, ref) -> list[int] | None:
    """The column among ``names`` of each of ``ref``'s channels (names compared without case), None when
    ``names`` are not ``ref``'s channels in some order."""
    low = [str(n).lower() for n in names]
    if sorted(low) != sorted(str(n).lower() for n in ref):
        return None
    return [low.index(str(n).lower()) for n in ref]


def _parse_list(value) -> list[str]:
    if isinstance(value, str):
        return [v.strip() for v in value.split(",") if v.strip()]
    return [str(v) for v in value]


def _fill_nonfinite(data: np.ndarray, path, nonfinite: str) -> tuple[np.ndarray, int]:
    bad = ~np.isfinite(data)
    if not bad.any():
        return data, 0
    t, c = map(int, np.argwhere(bad)[0])
    if nonfinite == "raise":
        raise InputError(f"{path}: {int(bad.sum())} non-finite values (first at frame {t}, channel {c}); "
                         "pass nonfinite='hold' to carry the previous value forward")
    out = data.copy()
    for ch in range(out.shape[1]):
        col = out[:, ch]
        ok = np.isfinite(col)
        if not ok.any():
            raise InputError(f"{path}: channel {ch} has no finite value")
        idx = np.where(ok, np.arange(len(col)), 0)
        np.maximum.accumulate(idx, out=idx)
        first = int(np.argmax(ok))
        idx[:first] = first
        out[:, ch] = col[idx]
    return out, int(bad.sum())


def load_stream(path, *, fps: float | None = None, channel_names: Sequence[str] | None = None,
                units: Sequence[str] | str | None = None, nonfinite: str = "raise",
                time_column: str | None = None) -> Stream:
    """Read a ``.dat`` / ``.txt`` / ``.csv`` / ``.npy`` stream and its metadata (module docstring).

    Args:
      path: the file.
      fps, channel_names, units: override what the file and its sidecar say. ``units`` may be one
        string for every channel. They name every column, a time column too.
      nonfinite: ``"raise"`` (default) or ``"hold"`` (carry the previous finite value; counted).
      time_column: the column of the frames' times, taken out of the channels (``"none"``: none; default:
        the sidecar's or a comment's ``time_column``, else the one column named as times, if any).
    """
    path = Path(path)
    if nonfinite not in ("raise", "hold"):
        raise InputError(f"nonfinite must be 'raise' or 'hold', got {nonfinite!r}")
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise InputError(f"{path}: unknown stream format {path.suffix!r}; valid: {', '.join(SUFFIXES)}")
    from selfimitate_jax.io import check_file

    check_file(path, "stream file")
    header_names = header_units = None
    comment_meta: dict = {}
    if suffix == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as err:
            raise InputError(f"{path} is not a readable .npy array ({err})") from None
        if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
            raise InputError(f"{path}: array dtype {arr.dtype} is not real numeric")
        if arr.ndim == 1:
            arr = arr[:, None]
        if arr.ndim != 2:
            raise InputError(f"{path}: a stream array must be (T, C) or (T,), got shape {arr.shape}")
        data = arr.astype(np.float64)
    else:
        data, comment_meta, header_names, header_units = read_text(path, "," if suffix == ".csv" else None)
    num_channels = data.shape[1]

    side = read_sidecar(path)
    known = _known_layout(path, num_channels)

    def pick(name, arg, *sources):
        if arg is not None:
            return arg
        for src in sources:
            if src is not None and src.get(name) is not None:
                return src[name]
        return None

    header = {"channel_names": header_names, "units": header_units}
    names_v = pick("channel_names", channel_names, side, comment_meta, header, known)
    names_v = _parse_list(names_v) if names_v is not None else default_channel_names(num_channels)
    units_v = pick("units", units, side, comment_meta, header, known)
    one_unit = False  # one unit for every column: not the time column's own
    if units_v is None:
        units_v = ["?"] * num_channels
    else:
        units_v = _parse_list(units_v)
        if len(units_v) == 1 and num_channels > 1:
            units_v, one_unit = units_v * num_channels, True
    if len(names_v) != num_channels:
        raise InputError(f"{path}: {len(names_v)} channel names {names_v} for {num_channels} channels")
    if len(units_v) != num_channels:
        raise InputError(f"{path}: {len(units_v)} units for {num_channels} channels")
    if time_column is None and "time_column" in side and side["time_column"] is None:
        time_column = "none"  # the sidecar's null: no time column
    data, names_v, units_v, times, time_name, time_unit = _split_time(
        path, data, names_v, units_v, pick("time_column", time_column, side, comment_meta), one_unit)
    fps_v, fps_from = pick("fps", fps, side, comment_meta, known), "given"
    if fps_v is None and times is not None and len(times) > 1:
        from selfimitate_jax import rate

        fps_v, fps_from = round(rate.clock(times * 1000.0).fps, 6), "times"
    if fps_v is None:
        raise InputError(f"the frame rate of {path} is unknown: pass --fps (or fps=), or write "
                         f"{path.name}.json beside it with {{\"fps\": ...}}, or give it a time column")
    try:
        fps_v = float(fps_v)
    except (TypeError, ValueError):
        raise InputError(f"{path}: fps must be a number, got {fps_v!r}") from None
    data, filled = _fill_nonfinite(data, path, nonfinite)
    data, wraps = unwrap_angles(data, names_v, units_v, path)
    return Stream(data=data, fps=fps_v, channel_names=tuple(names_v), units=tuple(units_v),
                  source=str(path), num_filled=filled, times_s=times, time_column=time_name,
                  time_unit=time_unit, fps_from=fps_from, num_wraps=sum(wraps.values()), wrapped=tuple(wraps))


def _split_time(path, data: np.ndarray, names: list[str], units: list[str], which, one_unit: bool = False):
    """The frames' times taken out of a stream's columns: ``(data, names, units, times_s, name, unit)``
    without the time column (``times_s``, ``name`` and ``unit`` None where there is none). ``which``: the
    time column's name, ``"none"`` (no time column) or None (the one column whose name says it holds
    times, :data:`_TIME_NAME`, if any). Its unit is the one stated for it where that is a time unit
    (:data:`TIME_UNITS`), else the name's (``time_ms``; ``%time``: ns), else seconds, where the rate they
    show must then lie in :data:`TIME_RATES` and whole-number times may not be a second or more apart
    (seconds at 1 Hz, or milliseconds at 1 kHz?). Another unit stated for it alone (not ``one_unit``, one for
    every column), non-finite or non-increasing times are an InputError."""
    if which is not None and str(which).strip().lower() == "none":
        return data, names, units, None, None, None
    if which is None:
        found = [i for i, n in enumerate(names) if _TIME_NAME.match(n.strip())]
        if not found:
            return data, names, units, None, None, None
        if len(found) > 1:
            raise InputError(f"{path}: columns {[names[i] for i in found]} could each be the frames' times; "
                             "name one with --time-column (time_column=), or 'none'")
        i = found[0]
    elif str(which) in names:
        i = names.index(str(which))
    else:
        raise InputError(f"{path}: time column {which!r} is not one of its columns {names}")
    name, col = names[i], data[:, i]
    if len(names) < 2:
        raise InputError(f"{path}: its only column, {name!r}, is the frames' times: no channel is left")
    named = _TIME_NAME.match(name.strip())
    unit = units[i].strip().lower()
    stated = unit in TIME_UNITS
    if not stated and unit != "?" and not one_unit:
        raise InputError(f"{path}: time column {name!r} is in {units[i]!r}; a time column's unit is one of "
                         f"{', '.join(TIME_UNITS)}")
    if not stated and named and (named.group("unit") or named.group("ros")):
        unit, stated = (named.group("unit") or "ns").lower(), True
    elif not stated:
        unit = "s"
    from selfimitate_jax.rate import check_times

    col = check_times(col, f"{path}: time column {name!r}",
                      "; --time-column none reads it as a channel" if which is None else "")
    times = col * TIME_UNITS[unit]
    if not stated and len(times) > 1:
        hz = 1.0 / float(np.median(np.diff(times)))
        if not TIME_RATES[0] <= hz <= TIME_RATES[1]:
            raise InputError(f"{path}: time column {name!r} states no unit, and read as seconds its frames "
                             f"come at {hz:.3g} Hz; name its unit (a header '{name} [ms]', or --units)")
        if hz <= 10.0 and np.all(col == np.round(col)):  # whole ticks a second or more apart
            raise InputError(f"{path}: time column {name!r} states no unit, and its whole-number times could be "
                             f"seconds ({hz:.3g} Hz) or milliseconds ({1000 * hz:.3g} Hz); name its unit (a "
                             f"header '{name} [s]' or '{name} [ms]', or --units)")
    keep = [j for j in range(len(names)) if j != i]
    canonical = {1.0: "s", 1e-3: "ms", 1e-6: "us", 1e-9: "ns"}[TIME_UNITS[unit]]
    return data[:, keep], [names[j] for j in keep], [units[j] for j in keep], times, name, canonical


def _known_layout(path: Path, num_channels: int) -> dict | None:
    from selfimitate_jax import mocap

    return mocap.layout_metadata(path, num_channels)


# ------------------------------------------------------------------------------------ preprocessing
def delay_embed(data: np.ndarray, lags: int, step: int = 1) -> np.ndarray:
    """Causal time-delay embedding: frame ``t`` becomes ``[y_t, y_{t−s}, …, y_{t−(lags−1)s}]``.

    Frames before the start are taken as the first frame (so the output has the input's length and
    frame ``t`` uses nothing after ``t``: the embedding is online). ``lags = 1`` is the identity.

    Returns ``(T, lags * C)`` float32, most recent frame first.
    """
    data = np.asarray(data, np.float32)
    if data.ndim != 2:
        raise InputError(f"delay_embed needs (T, C) data, got shape {data.shape}")
    if int(lags) < 1 or int(step) < 1:
        raise InputError(f"delay_embed needs lags >= 1 and step >= 1, got lags={lags}, step={step}")
    t = np.arange(data.shape[0])
    cols = [data[np.maximum(t - k * int(step), 0)] for k in range(int(lags))]
    return np.concatenate(cols, axis=1)


def rms_scale(data: np.ndarray) -> float:
    """The stream's RMS amplitude about its mean, ``sqrt(mean_c var_c)``: one scalar for every channel
    (channels keep their relative sizes; a kernel width is then stated as a multiple of it). 0 for a stream
    that never changes (a robot that stood still: no action in it, segmented as it is)."""
    data = np.asarray(data, np.float64)
    if data.ndim != 2 or data.shape[0] < 2:
        raise InputError(f"a stream's RMS amplitude needs (T, C) data of at least 2 frames, got shape {data.shape}")
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is the error below, said once
        scale = float(np.sqrt(np.mean(np.var(data, axis=0))))
    if not math.isfinite(scale):
        raise InputError(f"the stream's RMS amplitude is {scale}: values too large to segment")
    return scale


# ------------------------------------------------------------------------- Inc-KSFA on a stream
@dataclasses.dataclass(frozen=True)
class StreamSegmentOptions:
    """How Inc-KSFA and the boundary rule read a non-image stream (chosen once; see results/mocap6.md).

    - The stream is divided by its RMS amplitude (:func:`rms_scale`, one scalar), so the RBF width
      ``sigma`` is a multiple of the stream's own scale (``KSFAParams.sigma`` is an RMS per-channel
      difference, the same meaning it has for pixels).
    - ``lags`` frames ``lag_step_s`` seconds apart are stacked (:func:`delay_embed`), so one feature
      vector holds a short stretch of motion, not a single pose.
    - Durations are in seconds and converted with the stream's frame rate.
    - Every boundary-rule value is pinned here (not taken from ``boundaries.default_params``, which is
      calibrated on rendered video and may move), so a stream's segmentation does not change with it.
    - The dictionary is sized for a vector of a few tens of channels and streams of minutes.
    """

    lags: int = 3
    lag_step_s: float = 0.2
    sigma: float = 0.5
    admit: float = 0.8
    forget: float = 1.0
    capacity: int = 128
    rank: int = 16
    num_slow: int = 4
    tau: float = 2.0
    hysteresis: float = 0.5
    noise_gate: float = 4.0
    onset_gate: float = 1.5
    min_duration_s: float = 0.3
    min_gap_s: float = 1.0
    smooth_s: float | None = None  # decide on the mean ζ over this long a window (None: per-frame ζ)
    join_gap_s: float = 0.0  # an action starting this soon after the last one's end shares its boundary
    start_lead_s: float = 0.0  # a start after a pause reported this much before the traced-back one
    noise_init: float = 0.0  # ν before the first still frame with ζ > 0: 0 = no noise gate until measured

    def __post_init__(self):
        if int(self.lags) < 1:
            raise InputError(f"lags must be >= 1, got {self.lags}")
        for name in ("lag_step_s", "sigma", "min_duration_s", "min_gap_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a positive number, got {v!r}")
        for name in ("join_gap_s", "start_lead_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"{name} must be a number of seconds >= 0, got {v!r}")


@dataclasses.dataclass(frozen=True)
class StreamSegmentation:
    """Inc-KSFA's output on a stream: ζ per frame, the boundary decisions and the detected actions."""

    zeta: np.ndarray  # (T,)
    in_action: np.ndarray  # (T,) bool
    segments: list  # inclusive [(start, end), ...]
    decided: list  # [(start decided at, end decided at), ...] frames
    starts: np.ndarray  # (S,) frames at which a confirmed action starts
    scale: float  # the RMS amplitude the stream was divided by
    ksfa_config: object
    num_atoms: int
    num_replaced: int


#: Inc-KSFA's noise floor for a stream (its RMS-scaled channels): the stream defaults were chosen with it
#: (``ksfa.make_params``' own default; the frames' 10⁻⁶ is set from a camera's sensor noise).
STREAM_NOISE_FLOOR = 1e-7


def prepare(stream: Stream, opts: StreamSegmentOptions | None = None, scale: float | None = None) -> np.ndarray:
    """The ``(T, lags · C)`` Inc-KSFA input of a stream: scaled by its RMS amplitude (``scale``, default
    :func:`rms_scale` of it), delay-embedded."""
    opts = opts or StreamSegmentOptions()
    scale = rms_scale(stream.data) if scale is None else scale
    x = stream.data / np.float32(scale if scale > 0 else 1.0)  # a still stream stays still, any scale
    return delay_embed(x, opts.lags, stream.frames(opts.lag_step_s) if opts.lags > 1 else 1)


def boundaries_params(stream: Stream, opts: StreamSegmentOptions):
    """The boundary rule's parameters for this stream (durations converted at its frame rate)."""
    from selfimitate_jax import boundaries

    # smooth = 1, join_gap = 0 and start_lead = 0 are the plain rule (no ζ averaging, no joining of close
    # actions, a start where its trace-back ends); reversal = -1 and bridge = 0: a stream has no picture,
    # so no motion cue and no motion energy
    return boundaries.make_params(
        tau=opts.tau, hysteresis=opts.hysteresis, noise_gate=opts.noise_gate, onset_gate=opts.onset_gate,
        min_duration=stream.frames(opts.min_duration_s), min_gap=stream.frames(opts.min_gap_s),
        smooth=1 if opts.smooth_s is None else stream.frames(opts.smooth_s),
        join_gap=0 if opts.join_gap_s == 0 else stream.frames(opts.join_gap_s), noise_init=opts.noise_init,
        start_lead=0 if opts.start_lead_s == 0 else stream.frames(opts.start_lead_s), reversal=-1.0,
        bridge=0.0)


def ksfa_settings(opts: StreamSegmentOptions, width: int):
    """Inc-KSFA's ``(KSFAConfig, KSFAParams)`` for a stream's :func:`prepare`-d input of ``width`` columns."""
    from selfimitate_jax import ksfa

    cfg = ksfa.KSFAConfig(frame_size=(width, 1), capacity=opts.capacity, rank=min(opts.rank, opts.capacity),
                          num_slow=min(opts.num_slow, opts.rank))
    return cfg, ksfa.make_params(sigma=opts.sigma, admit=opts.admit, noise_floor=STREAM_NOISE_FLOOR,
                                 forget=opts.forget)


def segment_stream(stream: Stream, opts: StreamSegmentOptions | None = None, *,
                   progress: bool = False) -> StreamSegmentation:
    """Online Inc-KSFA segmentation of one stream: ``ksfa.run_chunked`` (``ksfa.run`` over padded chunks,
    the state carried), then ``boundaries.detect_whole``: a stream of a new length compiles no new Inc-KSFA
    program, and a new decision program only in a new multiple of 256 frames (benchmarks/lengths.py).
    ``progress``: a bar over the frames (an hour's log at 100 Hz takes about a minute on 2 cores)."""
    from selfimitate_jax import boundaries, ksfa
    from selfimitate_jax.io import progress as pbar

    opts = opts or StreamSegmentOptions()
    scale = rms_scale(stream.data)
    x = prepare(stream, opts, scale)
    cfg, params = ksfa_settings(opts, x.shape[1])
    with pbar(total=len(x), unit="frame", desc="Inc-KSFA", enabled=progress) as bar:
        state, zeta = ksfa.run_chunked(cfg, params, x, on_chunk=bar.update)
    bparams = boundaries_params(stream, opts)
    binfo = boundaries.detect_whole(zeta, bparams)
    segs, decided = boundaries.segments_from_info(binfo)
    return StreamSegmentation(
        zeta=zeta, in_action=np.asarray(binfo.in_action), segments=segs,
        decided=decided, starts=np.nonzero(np.asarray(binfo.is_start))[0],
        scale=scale, ksfa_config=cfg, num_atoms=int(state.num_active),
        num_replaced=int(state.num_replaced))


def segment_on_clock(stream: Stream, opts: StreamSegmentOptions | None = None, *, progress: bool = False):
    """:func:`segment_stream` of a stream whose frames have times (``times_s``, a time column):
    ``(segmentation, clock)``. Where the times say frames are missing (a recorder that dropped some,
    :func:`selfimitate_jax.rate.clock`), the frames are placed on the recorder's clock, the missing ones
    blended from the frames either side (a longer stall held: :func:`selfimitate_jax.rate.on_clock`), the
    clock segmented at its rate, and segments and decisions mapped back to the stream's frames
    (:func:`selfimitate_jax.rate.from_clock`); ``zeta`` and ``in_action`` are then the clock's, one value a
    slot. The clock is None where the stream has no times (then it is :func:`segment_stream`'s)."""
    from selfimitate_jax import rate

    clk = stream.clock()
    if clk is None or clk.slots is None:
        return segment_stream(stream, opts, progress=progress), clk
    placed = dataclasses.replace(stream, data=rate.on_clock(stream.data, clk), fps=clk.fps, times_s=None)
    seg = segment_stream(placed, opts, progress=progress)
    segs, decided = rate.from_clock(clk, seg.segments, seg.decided)
    starts = np.minimum(np.searchsorted(clk.slots, seg.starts, "left"), len(clk.slots) - 1)
    return dataclasses.replace(seg, segments=[tuple(x) for x in segs], decided=[tuple(d) for d in decided],
                               starts=starts), clk


def hold_partition(num_frames: int, starts) -> list[tuple[int, int]]:
    """Every frame in a segment: each detected start opens a segment that lasts until the next start
    (the first opens at frame 0). This is the online reading "the current action continues until a new
    one is detected", for streams with no rest between actions."""
    cuts = sorted({0, *(int(s) for s in starts if 0 <= int(s) < num_frames)})
    ends = [c - 1 for c in cuts[1:]] + [int(num_frames) - 1]
    return list(zip(cuts, ends))


# --------------------------------------------------------------------------------- CLI support
def add_stream_arguments(p, fps_help: str = ""):
    """Flags for a feature-stream INPUT (.dat/.csv/.npy), shared by ``segment`` and ``learn``;
    ``fps_help`` is added to ``--fps``'s help (where the command takes it for frame inputs too). Returns
    the argument group (``segment`` adds its stream-only rule flags to it)."""
    g = p.add_argument_group("feature streams (.dat, .txt, .csv, .npy inputs)")
    g.add_argument("--fps", type=float, default=None,
                   help="frame rate of the stream (default: its JSON sidecar / header / known layout)"
                        + fps_help)
    g.add_argument("--channels", default=None, metavar="A,B,...",
                   help="channel names, comma-separated, one for each column (a time column too)")
    g.add_argument("--units", default=None, metavar="U[,U...]",
                   help="channel units, comma-separated (a time column's too), or one for all (e.g. deg; "
                        "mx28 / rx28: a Dynamixel's position register, learned as radians)")
    g.add_argument("--nonfinite", choices=("raise", "hold"), default=None,
                   help="NaN/inf values: an error (default) or hold the previous value (counted)")
    g.add_argument("--time-column", default=None, metavar="NAME",
                   help="the column of each frame's time, not a channel (default: the one column named t, "
                        "time, timestamp, stamp or %%time, if any; its unit from the header, e.g. "
                        "'time [ms]', else seconds; 'none': no time column). Frames a recorder dropped are "
                        "placed on its clock; the rate, unless given, is the one the times show")
    return g


# add_stream_arguments' flags, and segment's --lags (None: not given)
STREAM_FLAGS = ("fps", "channels", "units", "nonfinite", "time_column", "lags")


def check_stream_flags(args, inputs, frames_take: tuple[str, ...] = ()) -> None:
    """The feature-stream flags apply to stream inputs only: given with none of ``inputs`` a stream (an
    episode .npz, a video), they would be ignored, so that is an InputError naming them. Those in
    ``frames_take`` are the command's for frame inputs too (``segment``'s ``--fps``). A pipe may hold a
    stream (:func:`selfimitate_jax.io.is_pipe`): check again once it is read."""
    from selfimitate_jax.io import is_pipe

    given = [f"--{k.replace('_', '-')}" for k in STREAM_FLAGS
             if k not in frames_take and getattr(args, k, None) is not None]
    if given and not any(is_stream_path(x) or is_pipe(x) for x in inputs):
        raise InputError(f"{', '.join(given)} appl{'ies' if len(given) == 1 else 'y'} to feature streams "
                         f"({', '.join(SUFFIXES)}) only, and {', '.join(str(x) for x in inputs)} "
                         f"{'is' if len(inputs) == 1 else 'are'} not")


def load_stream_from_args(args, path=None) -> Stream:
    """:func:`load_stream` of ``path`` (default ``args.input``) with :func:`add_stream_arguments`' flags."""
    channels = _parse_list(args.channels) if getattr(args, "channels", None) else None
    units = _parse_list(args.units) if getattr(args, "units", None) else None
    return load_stream(args.input if path is None else path, fps=getattr(args, "fps", None),
                       channel_names=channels, units=units if units is None or len(units) > 1 else units[0],
                       nonfinite=getattr(args, "nonfinite", None) or "raise",
                       time_column=getattr(args, "time_column", None))


def is_stream_path(path) -> bool:
    return Path(path).suffix.lower() in SUFFIXES


STREAM_RULE_FLAGS = ("tau", "sigma", "noise_gate", "hysteresis", "min_duration", "min_gap", "smooth",
                     "join_gap", "onset_gate", "start_lead")  # segment's rule flags a stream takes too
STREAM_ONLY_FLAGS = ("lags",)  # segment's flags for a stream's options only (refused for frame inputs)
# given in frames; StreamSegmentOptions holds seconds
FRAME_FLAGS = ("min_duration", "min_gap", "smooth", "join_gap", "start_lead")


#: A stream whose values repeat exactly from one sample to the next this often (a share of all its
#: sample-to-sample values) reads like an encoder's steps: a robot's joint log, on which the stream
#: defaults (chosen on motion capture) find few actions (results/joint_streams.md). The DARwIn-OP's joints
#: as its servos read them repeat 80–91 % of their values (65–74 % with encoder jitter); mocap6's 0 %.
JOINT_LOG_REPEATS = 0.5

#: The rule results/joint_streams.md chose for a robot's joint log: (τ, minimum gap in s, lags).
JOINT_LOG_RULE = (0.002, 1 / 30, 1)


def repeated_share(data: np.ndarray) -> float:
    """The share of a ``(T, C)`` stream's sample-to-sample values that repeat exactly (0 for T < 2)."""
    data = np.asarray(data)
    return float(np.mean(data[1:] == data[:-1])) if len(data) > 1 else 0.0


def joint_log_hint(stream_json: dict, path) -> str | None:
    """The line ``segment`` prints where a stream reads like an encoder's steps (:data:`JOINT_LOG_REPEATS`)
    and none of the rule's flags was given: the joint-log rule as flags at the stream's rate; else None."""
    share = stream_json["stream"]["repeated_values"]
    if share < JOINT_LOG_REPEATS or stream_json["settings"]["given"]:
        return None
    tau, gap_s, lags = JOINT_LOG_RULE
    gap = max(1, round(gap_s * stream_json["fps"]))
    return (f"{path} repeats {100 * share:.0f} % of its values exactly from sample to sample, as an "
            f"encoder's steps do (a robot's joint log?): the stream defaults were chosen on motion capture "
            f"and find few actions there; for a joint log try --tau {tau:g} --min-gap {gap} --lags {lags} "
            "(results/joint_streams.md)")


def segment_to_json(args) -> dict:
    """``selfimitate segment STREAM``: Inc-KSFA on a feature stream with :class:`StreamSegmentOptions`
    (``--tau``, ``--sigma``, ``--noise-gate``, ``--hysteresis``, ``--min-duration``, ``--min-gap``,
    ``--smooth``, ``--join-gap``, ``--onset-gate``, ``--start-lead`` and ``--lags`` override the stream's
    own values when given).
    Returns the
    JSON-able result (segments in frames and seconds, ζ, the stream's metadata and every setting; for a
    stream with a time column, ``clock``: :func:`segment_on_clock`'s)."""
    from selfimitate_jax import boundaries, rate

    stream = load_stream_from_args(args)
    if stream.num_frames < 2:  # one frame has no change to segment (rms_scale would refuse it too)
        raise InputError(f"{args.input} holds {stream.num_frames} frame; a stream needs at least 2 to be segmented")
    # the flags default to None (not given): a stream keeps its own pinned values, not the video ones;
    # the frame counts (--min-duration, --min-gap, --smooth, --join-gap, --start-lead) become seconds at
    # the stream's rate
    given = {name: v for name in STREAM_RULE_FLAGS + STREAM_ONLY_FLAGS
             if (v := getattr(args, name, None)) is not None}
    opts = dataclasses.replace(StreamSegmentOptions(), **{
        (name + "_s" if name in FRAME_FLAGS else name):
            v / stream.fps if name in FRAME_FLAGS else int(v) if name == "lags" else float(v)
        for name, v in given.items()})
    seg, clk = segment_on_clock(stream, opts, progress=True)
    cfg = seg.ksfa_config
    if stream.times_s is None:
        seconds = [[round(a / stream.fps, 6), round((b + 1) / stream.fps, 6)] for a, b in seg.segments]
    else:
        seconds = rate.segment_times(stream.times_s * 1000.0, seg.segments, 1000.0 / stream.fps)
    return {
        "input": str(args.input), "kind": "feature stream",
        "stream": {**stream.describe(), "repeated_values": round(repeated_share(stream.data), 4)},
        "fps": stream.fps, "num_frames": stream.num_frames,
        "segments": [list(s) for s in seg.segments], "decided": [list(d) for d in seg.decided],
        "segments_s": seconds,
        **({} if clk is None else {"clock": {**clk.to_json(), "placed": clk.slots is not None}}),
        "zeta": [float(z) if np.isfinite(z) else None for z in seg.zeta],
        "dictionary": {"num_active": seg.num_atoms, "num_replaced": seg.num_replaced},
        "settings": {"stream_options": dataclasses.asdict(opts), "rms_scale": seg.scale,
                     "tau_source": "--tau" if "tau" in given else "stream default",
                     "given": sorted("--" + k.replace("_", "-") for k in given),
                     "boundary_params": boundaries.to_python(boundaries_params(stream, opts)),
                     "ksfa_config": {"frame_size": list(cfg.frame_size), "capacity": cfg.capacity,
                                     "rank": cfg.rank, "num_slow": cfg.num_slow, "kernel": cfg.kernel}},
    }


def episode_from_stream(path, args) -> dict:
    """A feature stream as a ``selfimitate learn`` episode: ``joints`` (T, C) float32 in SI units (degrees
    to radians, CMU lengths to metres), the stream's metadata, and — for a mocap6 ``.dat`` — its
    labelled runs as ground truth (``starts``, ``ends``, ``labels``), which only score the result. Where
    the stream's times say its recorder dropped frames, ``joints`` are on the recorder's clock (one row a
    slot, the missing ones blended: :func:`selfimitate_jax.rate.on_clock`, so that a learned model's
    steps are the clock's) and ``slots`` gives each of the file's frames' row."""
    from selfimitate_jax import mocap

    raw = load_stream_from_args(args, path)
    si = mocap.to_si(raw)
    out = {"joints": si.data, "stream": {**raw.describe(), "learned_units": list(si.units)}}
    clk = raw.clock()
    if clk is not None and clk.slots is not None:  # a recorder that dropped frames: learned on its clock
        from selfimitate_jax import rate

        out["joints"], out["slots"] = rate.on_clock(si.data, clk).astype(np.float32), clk.slots
        out["stream"]["clock"] = {k: v for k, v in clk.to_json().items() if k != "slots"}
    path = Path(path)
    if mocap.layout_metadata(path, raw.num_channels) is not None:
        seq = mocap.load_sequence(path.parent, path.stem)
        cps = mocap.label_change_points(seq.labels)
        starts = np.concatenate([[0], cps]).astype(int)
        ends = np.concatenate([cps - 1, [len(seq.labels) - 1]]).astype(int)
        out.update(starts=starts, ends=ends, labels=[seq.behavior_names[seq.labels[s]] for s in starts])
        if "slots" in out:  # the labels' runs on the clock too
            out.update(starts=out["slots"][starts], ends=out["slots"][ends])
    return out


def stream_record_path(library_path) -> Path:
    """Where the stream record of the library at ``library_path`` lies: ``LIBRARY.npz.streams.json``."""
    return Path(str(library_path) + ".streams.json")


def write_stream_record(library_path, records: list[dict]) -> Path:
    """``LIBRARY.npz.streams.json``: which streams (rate, channel names, units as read and as learned)
    a library was learned from."""
    from selfimitate_jax.io import write_text

    path = stream_record_path(library_path)
    write_text(path, json.dumps({"library": str(library_path), "streams": records}, indent=1))
    return path
