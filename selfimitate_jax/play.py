"""Playing a library: each learned model performed as it was learned, with no demonstration to recognise.

``selfimitate imitate`` shows the observer an action, lets it recognise the action with its library and
scores the performance against the demonstrations; that needs episodes with ground truth. A library learned
from a robot's own joint log (``selfimitate segment log.csv`` → ``selfimitate learn log.csv --segments``)
has none: ``selfimitate imitate LIB.npz --play`` plays its models instead.

- **Channels** (:func:`library_channels`): what the library's dimensions are, from the stream record
  ``LIB.npz.streams.json`` that ``learn`` writes beside a library learned from streams (names, units as
  recorded and as learned, frame rate); a library without one was learned from ``selfimitate simulate``
  episodes: the DARwIn-OP's 20 joints in radians at 30 fps.
- **Generation** (:func:`generate`): each model's motion by :func:`selfimitate_jax.imitate.generate_batch`
  (the most likely state chain with each node's expected stay, or with ``method="sample"`` a sampled state
  path), at the library's frame rate: a model's steps are its stream's frames. The motion is never cut:
  its length is bounded by the frames the model learned.
- **Trajectories** (:func:`write_trajectory`): each motion as a CSV, a time column and one column per
  channel in the units it was recorded in (degrees back from the radians learned), readable again as a
  feature stream.
- **Performance** (:func:`perform`): when the channels are the DARwIn-OP's 20 joints (named as
  ``sim.JOINT_NAMES``, in any order, in angles), the observer performs each motion in MJX
  (:func:`selfimitate_jax.imitate.simulate_imitations`: from standing, an unscored lead-in to the first
  pose, the motion resampled to the sim's 30 fps, the last pose held, targets clipped to the actuators'
  ranges and the frames clipped counted) and is judged for upright as ``imitate`` judges it. Other
  channels are written, not performed.
"""

from __future__ import annotations

import csv
import dataclasses
import io as _io
import json
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from selfimitate_jax.errors import InputError

__all__ = ["Channels", "joint_channels", "stream_records", "library_channels", "darwin_columns", "parse_models",
           "Played", "generate", "to_rate", "mirrored", "out_of_range", "Performance", "perform", "panels",
           "write_trajectory", "write_table", "COLUMNS"]

COLUMNS = ("model", "segments", "nodes", "chain_states", "frames", "seconds", "performed", "upright",
           "max_tilt_deg", "min_height_fraction", "clipped_frames", "mirror", "trajectory")
#: Generated motions are padded to a multiple of this many frames (a few compiled shapes, not one a length).
PAD_MULTIPLE = 32


@dataclasses.dataclass(frozen=True)
class Channels:
    """The dimensions of a library's observations."""

    names: tuple[str, ...]
    units: tuple[str, ...]          # as recorded: the units a written trajectory is in
    learned_units: tuple[str, ...]  # as learned (SI: radians, metres)
    fps: float                      # frames a second of the learned segments: a model's step
    source: str                     # where the description came from


def joint_channels() -> Channels:
    """The channels of a library learned from episodes (``selfimitate simulate``, or segments of
    ``Episode.joints`` learned in Python): the DARwIn-OP's 20 joints (``sim.JOINT_NAMES``) in radians at
    30 fps."""
    from selfimitate_jax.sim.model import FPS, JOINT_NAMES

    rad = ("rad",) * len(JOINT_NAMES)
    return Channels(tuple(JOINT_NAMES), rad, rad, float(FPS), "episodes (the DARwIn-OP's joints)")


def stream_records(path) -> list[dict]:
    """The records of the streams the library at ``path`` learned from (``path`` + ``.streams.json``,
    written by ``learn``), or ``[]`` where it has none (a library learned from episodes).

    Raises:
      InputError: a damaged record (unreadable, not JSON, or naming no stream).
    """
    from selfimitate_jax.streams import stream_record_path

    rec = stream_record_path(path)
    if not rec.is_file():
        return []
    try:
        records = json.loads(rec.read_text())["streams"]
        if not isinstance(records, list) or not records:
            raise ValueError("its 'streams' is not a list naming a stream")
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise InputError(f"{rec} is damaged ({type(err).__name__}: {err})") from None
    return records


def library_channels(path, dim: int, records: list[dict] | None = None) -> Channels:
    """The channels of the library at ``path`` with ``dim`` dimensions: from its stream record
    (:func:`stream_records`, read unless ``records`` gives it; the first stream's: every stream a library
    learned from has ``dim`` channels, and was learned at one rate, its ``learned_fps`` where it was
    resampled to it), else the DARwIn-OP's 20 joints in radians at 30 fps (a library learned from
    episodes).

    Raises:
      InputError: a damaged record, one whose channels are not ``dim``, or no record and ``dim`` ≠ 20.
    """
    from selfimitate_jax.sim.model import JOINT_NAMES
    from selfimitate_jax.streams import stream_record_path

    path = Path(path)
    rec = stream_record_path(path)
    records = stream_records(path) if records is None else records
    if not records:
        if dim != len(JOINT_NAMES):
            raise InputError(f"{path} has {dim} channels and no stream record {rec.name} beside it: its channels "
                             f"and frame rate are unknown (a library learned from episodes has "
                             f"{len(JOINT_NAMES)} joints)")
        return joint_channels()
    try:
        first = records[0]
        names = tuple(str(n) for n in first["channel_names"])
        units = tuple(str(u) for u in first["units"])
        learned = tuple(str(u) for u in first["learned_units"])
        fps = float(first.get("learned_fps", first["fps"]))  # the rate learned (``learn`` resamples to one)
    except (ValueError, KeyError, TypeError) as err:
        raise InputError(f"{rec} is damaged ({type(err).__name__}: {err})") from None
    if not (len(names) == len(units) == len(learned) == dim):
        raise InputError(f"{rec} names {len(names)} channels, {path} has {dim}")
    if not (math.isfinite(fps) and fps > 0):
        raise InputError(f"{rec} gives the frame rate {fps!r}")
    return Channels(names, units, learned, fps, str(rec))


def darwin_columns(channels: Channels) -> np.ndarray | None:
    """The column of each of the DARwIn-OP's joints (``sim.JOINT_NAMES``, servo-ID order: the actuators'
    order) among ``channels``, or None when they are not those 20 joints in radians as learned (names
    compared without case)."""
    from selfimitate_jax.sim.model import JOINT_NAMES
    from selfimitate_jax.streams import column_order

    order = column_order(channels.names, JOINT_NAMES)
    if order is None or set(channels.learned_units) != {"rad"}:
        return None
    return np.array(order)


def parse_models(text: str, num_models: int) -> list[int]:
    """``"all"`` or comma-separated model numbers (each a learned model, ``0 … num_models − 1``)."""
    if num_models < 1:
        raise InputError("the library has no learned model to play")
    if text.strip().lower() == "all":
        return list(range(num_models))
    out = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        try:
            k = int(item)
        except ValueError:
            raise InputError(f"--play takes 'all' or model numbers such as 0,2,5; got {item!r}") from None
        if not 0 <= k < num_models:
            raise InputError(f"model {k} is not in the library: it has models 0 to {num_models - 1}")
        if k not in out:
            out.append(k)
    if not out:
        raise InputError("--play got no model number")
    return out


class Played(NamedTuple):
    """Generated motions of library models, in the learned units at the library's frame rate."""

    models: list              # the model of each row
    targets: np.ndarray       # (M, L, D) float64; rows past num_frames hold the last frame
    num_frames: np.ndarray    # (M,) int
    chain_states: np.ndarray  # (M,) int: states the motion passes (imitate.Generated.chain_states)
    segments: np.ndarray      # (M,) int: segments each model learned (N_p)
    nodes: np.ndarray         # (M,) int: each model's nodes


def generate(state, models, *, method: str = "expected", key=None) -> Played:
    """Each of ``models`` of the library ``state`` generated (:func:`selfimitate_jax.imitate.generate_batch`,
    with each node's expected stay :func:`selfimitate_jax.imitate.occupancy`)."""
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import imitate as im
    from selfimitate_jax import library

    models = [int(m) for m in models]
    learned = np.asarray(state.num_samples)[models]
    # Σ stays ≤ the frames a model learned: a motion of that length is never cut.
    length = max(PAD_MULTIPLE, int(math.ceil(max(int(learned.max()), 2) / PAD_MULTIPLE) * PAD_MULTIPLE))
    cfg = im.ImitateConfig(max_frames=length, method=method)
    hmms = jax.tree.map(lambda *x: jnp.stack(x), *[library.model_hmm(state, m) for m in models])
    occ = im.occupancy(state, models)
    if method == "sample" and key is None:
        key = jax.random.key(0)
    gen = im.generate_batch(cfg, hmms, occ, key=key if method == "sample" else None)
    num = np.asarray(gen.valid).sum(axis=1).astype(np.int64)
    if np.any(np.round(np.asarray(gen.duration)) > length):  # cannot happen while the bound holds
        raise RuntimeError(f"a generated motion ({float(np.max(gen.duration)):.0f} frames) is longer than the "
                           f"frames its model learned (padded to {length})")
    return Played(models, np.asarray(gen.targets, np.float64), num, np.asarray(gen.chain_states, np.int64),
                  np.asarray(state.num_seen)[models].astype(np.int64),
                  np.asarray(state.tgarm.num_active)[models].astype(np.int64))


def to_rate(x: np.ndarray, num: int, fps_from: float, fps_to: float) -> np.ndarray:
    """The first ``num`` frames of ``x`` (L, D) at ``fps_from`` read at ``fps_to``: linear in time, from the
    first frame to the last one's time (the same frames when the rates agree to 1 part in 10⁴)."""
    x = np.asarray(x, np.float64)[:num]
    if abs(fps_from / fps_to - 1.0) < 1e-4:
        return x
    t = np.arange(int(math.floor((num - 1) * fps_to / fps_from + 1e-9)) + 1) * (fps_from / fps_to)
    lo = np.minimum(np.floor(t).astype(np.int64), num - 1)
    hi = np.minimum(lo + 1, num - 1)
    w = (t - lo)[:, None]
    return (1.0 - w) * x[lo] + w * x[hi]


def out_of_range(motions, model) -> np.ndarray:
    """``(M,)`` frames of each motion ``(n_i, 20)`` (servo-ID order) with a joint past its actuator's
    control range (what :func:`selfimitate_jax.imitate.clip_to_actuators` clips)."""
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    return np.array([int(np.sum(np.any((np.asarray(m) < lo) | (np.asarray(m) > hi), axis=1))) for m in motions],
                    np.int64)


class Performance(NamedTuple):
    """The observer's MJX performance of played motions (one row each)."""

    rollout: object          # imitate.ImitationRollout at the sim's 30 fps (targets in servo-ID order)
    max_tilt_deg: np.ndarray     # (M,)
    min_height_fraction: np.ndarray  # (M,)
    upright: np.ndarray      # (M,) bool
    clipped: np.ndarray      # (M,) int: frames (at 30 fps) with a joint target outside its actuator's range


def mirrored(played: Played, channels: Channels, model=None) -> Played:
    """``played`` as a partner facing the observer would move (right and left swapped, signs from the MJCF:
    :func:`selfimitate_jax.imitate.mirror_map`); the channels must be the DARwIn-OP's joints."""
    from selfimitate_jax import imitate as im
    from selfimitate_jax.sim.model import load_model

    cols = darwin_columns(channels)
    if cols is None:
        raise InputError("--mirror needs a library of the DARwIn-OP's 20 joints (right and left are unknown "
                         f"for channels {', '.join(channels.names[:4])}{', ...' if len(channels.names) > 4 else ''})")
    mirror = im.mirror_map(load_model() if model is None else model)
    targets = played.targets.copy()
    targets[..., cols] = im.mirror_joints(played.targets[..., cols], mirror)
    return played._replace(targets=targets)


def perform(played: Played, channels: Channels, *, model=None, show_progress: bool = True) -> Performance:
    """The observer performs ``played`` in MJX (the channels must be the DARwIn-OP's joints:
    :func:`darwin_columns`)."""
    from selfimitate_jax import imitate as im
    from selfimitate_jax.sim.model import FPS, load_model

    cols = darwin_columns(channels)
    if cols is None:
        raise InputError("only a library of the DARwIn-OP's 20 joints can be performed in MJX")
    model = load_model() if model is None else model
    motions = [to_rate(played.targets[b][:, cols], int(played.num_frames[b]), channels.fps, FPS)
               for b in range(len(played.models))]
    length = int(math.ceil(max(len(m) for m in motions) / PAD_MULTIPLE) * PAD_MULTIPLE)
    targets = np.stack([np.concatenate([m, np.repeat(m[-1:], length - len(m), axis=0)]) for m in motions])
    valid = np.arange(length)[None, :] < np.array([len(m) for m in motions])[:, None]
    clipped = out_of_range(motions, model)
    cfg = im.ImitateConfig(max_frames=length)
    ro = im.simulate_imitations(cfg, targets, valid, model=model, show_progress=show_progress)
    stats = np.array([im.upright_stats(model, ro.qpos[b], ro.start + int(ro.num_frames[b]))
                      for b in range(len(motions))])
    upright = im.is_upright(stats[:, 0], stats[:, 1])
    return Performance(ro, stats[:, 0], stats[:, 1], upright, clipped)


def write_trajectory(path, x: np.ndarray, num: int, channels: Channels, fps: float | None = None) -> Path:
    """The first ``num`` frames of a motion ``x`` (L, D, learned units) as a CSV: ``t [s]`` and one
    ``name [unit]`` column per channel in its recorded units (6 significant digits; the times 9, so that
    the rate read back from them is the one written). ``fps``: read at this rate (:func:`to_rate`, e.g. a
    controller's); default the library's."""
    from selfimitate_jax.io import write_text
    from selfimitate_jax.mocap import from_si

    rate = channels.fps if fps is None else float(fps)
    x = to_rate(x, num, channels.fps, rate)
    num = len(x)
    vals = from_si(x, channels.units) + 0.0  # + 0.0: no "-0" in the file
    t = np.arange(num) / rate
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t [s]"] + [f"{n} [{u}]" for n, u in zip(channels.names, channels.units)])
    for k in range(num):
        w.writerow([f"{t[k]:.9g}"] + [f"{v:.6g}" for v in vals[k]])
    path = Path(path)
    write_text(path, buf.getvalue())
    return path


def write_table(path, rows) -> Path:
    """``play.csv``: one row per model, :data:`COLUMNS` (floats to 6 significant digits, booleans 0/1,
    empty where a model was not performed)."""
    from selfimitate_jax.imitate_run import write_csv

    return write_csv(path, rows, COLUMNS)


def panels(perf: Performance, models, model, *, scale: int = 2, show_progress: bool = False) -> list:
    """The observer's view of each performance (grey uint8, from the lead-in's end through the held last
    pose), captioned with its model and held 10 frames at its end: one clip after another."""
    import cv2

    from selfimitate_jax.sim import render_frames

    ro = perf.rollout
    out = []
    for b, m in enumerate(models):
        n = int(ro.num_frames[b])
        clip = render_frames(model, ro.qpos[b, ro.start:ro.start + n], progress=show_progress)
        for k in range(len(clip) + 10):
            frame = cv2.resize(clip[min(k, len(clip) - 1)], None, fx=scale, fy=scale,
                               interpolation=cv2.INTER_NEAREST)
            text = f"model {m}" + ("" if perf.upright[b] else " (fell)")
            cv2.putText(frame, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, 255, 1, cv2.LINE_AA)
            out.append(frame)
    return out
