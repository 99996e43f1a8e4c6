"""Learn segmented episodes of joint angles into an action library of TGAR-HMMs (TGARM, eqs. 19–28).

EPISODES are episode .npz files as written by ``selfimitate simulate`` (``joints`` (T, 20) rad; with
``starts``/``ends``/``labels`` when they carry ground truth) or feature streams (.dat/.txt/.csv/.npy: a
robot's joint log or any (T, C) signal, read as ``selfimitate segment`` reads them, in SI units, degrees
and servo steps (``--units mx28``) to radians; a recorder's dropped frames blended on its clock; see
selfimitate_jax.streams). The segments
are, per episode, the ``segments`` of a JSON written by ``selfimitate segment`` (``--segments``, one per
episode, in order), else the episode's ground-truth actions. All of an episode's joints (a stream's
channels) are learned. Inputs are matched by channel name (an episode's are the DARwIn-OP's joints): one
whose columns are the first input's in another order is learned in the first's (said on stderr); other
channels are an error. A model's step is one frame, so a library learns one frame rate, the first
input's (or the ``--library``'s): an input at another rate is resampled to it, linear in time, its
segments and ground truth mapped onto the frames learned (said on stderr; its stream record keeps the
rate it was read at).

Each segment is scored against every model learned so far; it joins the best one when its per-frame
log-likelihood clears the threshold −(D/2)·log(2πγ) + log ρ + margin, else it founds a new model
(see selfimitate_jax.library). Ground-truth labels, when the episodes have them, only score the result
(purity, adjusted Rand index; a detected segment takes the label of the true action it overlaps most).
LIBRARY.npz.segments.csv says which model learned each segment (its input, frames, seconds, whether it
founded the model, its label where known): what each model of a joint log's library is.

Learning is incremental: ``--library OLD.npz`` goes on learning a library (another day's log, another
episode) with its own settings and channels, and its records (segments, streams) go on too. The new
segments are scored against its models, join them or found new ones, and nothing it learned is
relearned: the library equals the one all the inputs would have learned in one call, bit for bit. A full
library can grow (a bigger ``--num-models`` or ``--capacity``; see selfimitate_jax.library.grow).

examples:
  selfimitate learn ep_fixed_1.0.npz --out library.npz
  selfimitate learn ep.npz --segments seg.json --rho 0.85 --gamma 0.01 --out library.npz
  selfimitate learn robot_joints.csv --segments seg.json --out library.npz
  selfimitate learn tuesday.csv --segments tuesday.json --library library.npz --out library.npz
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import sys
from pathlib import Path

import numpy as np

from selfimitate_jax.errors import InputError
from selfimitate_jax.io import check_file, npz_frame_rate, read_npz, spooled_input, write_rows_csv

#: LIBRARY.npz.segments.csv: each learned segment, in its input's frames (as its segments JSON gives
#: them) and seconds (on a recorder's clock where frames were missing), the model that learned it (−1: the
#: library was full), whether it founded that model, and its ground-truth label where the input has one.
SEGMENT_FIELDS = ("input", "start", "end", "start_s", "end_s", "model", "founded", "label")

NAME = "learn"
HELP = "learn segmented joint-angle episodes into an action library of TGAR-HMMs"

CHUNK = 16  # segments per compiled call (progress granularity); the library state carries across


def mse_unit(stream_records) -> str:
    """The unit of a mean squared error over the learned channels: rad² for episodes (and for streams of
    angles), the one unit squared where every stream channel has it, else "units²" (mixed or unknown)."""
    units = {u for r in stream_records for u in r["learned_units"]} or {"rad"}
    (u,) = units if len(units) == 1 else ("?",)
    return "units²" if u in ("?", "") else f"{u}²"


def _named(names) -> bool:
    """Whether channel names are the input's own (not the ``ch0, ch1, …`` a stream without names gets)."""
    from selfimitate_jax.streams import default_channel_names

    return list(names) != default_channel_names(len(names))


def align_channels(ep: dict, names, path, ref, ref_path) -> tuple[dict, list | None]:
    """An input's columns in the first input's channel order: ``(ep, order)``.

    ``names``: the input's channel names (a stream's; the DARwIn-OP's joints for an episode .npz; None
    where unknown); ``ref``: the first input's. Inputs whose names are the same set in another order (a
    logger that wrote its columns otherwise) are reordered to ``ref``, ``ep["stream"]``'s record with them;
    other names are an :class:`InputError` naming both; unnamed inputs stay positional, as their widths
    are checked. ``order``: the input's column of each of ``ref``'s channels, None where kept as it is."""
    from selfimitate_jax.streams import column_order

    if names is None or ref is None or list(names) == list(ref):
        return ep, None
    order = column_order(names, ref)
    if order is None:
        diff = sorted(set(names) - set(ref))[:4]
        raise InputError(f"{path}'s channels are not {ref_path}'s: {', '.join(diff) or '?'} "
                         f"{'is' if len(diff) == 1 else 'are'} not among {', '.join(list(ref)[:4])}"
                         f"{', ...' if len(ref) > 4 else ''} (learn one kind of stream per library)")
    ep = {**ep, "joints": ep["joints"][:, order]}
    if "stream" in ep:
        rec = dict(ep["stream"])
        for key in ("channel_names", "units", "learned_units"):
            rec[key] = [rec[key][i] for i in order]
        rec["columns_reordered"] = True
        ep["stream"] = rec
    return ep, order


#: The settings flags of ``learn`` and the library field each one is.
SETTINGS = (("rho", "--rho"), ("gamma", "--gamma"), ("margin", "--margin"), ("num_models", "--num-models"),
            ("capacity", "--capacity"), ("cov_floor", "--cov-floor"), ("blend", "--blend"))


def defaults() -> dict:
    """The settings a new library is learned with unless flags say otherwise."""
    from selfimitate_jax import library

    return library_settings(library.default_config(), library.default_params())


def library_settings(cfg, params) -> dict:
    """The settings a library file was learned with (float32 parameters as the decimals they were given in)."""
    return {"rho": float(np.float32(params.rho)), "gamma": float(np.float32(params.gamma)),
            "margin": float(np.float32(params.loglik_margin)), "num_models": cfg.num_models,
            "capacity": cfg.tgarm.capacity, "cov_floor": cfg.tgarm.cov_floor, "blend": cfg.blend}


#: Sizes a continued library can grow to (more model slots, more nodes a model); never shrink.
GROWABLE = ("num_models", "capacity")


def resolve_settings(args: argparse.Namespace, base: dict | None, base_path=None) -> None:
    """Fill ``args``' unset settings from ``base`` (a library being continued) or :func:`defaults`. A
    continued library keeps its settings: a flag that gives another value is an :class:`InputError`, but
    for a bigger ``--num-models`` or ``--capacity`` (:data:`GROWABLE`), which it grows into."""
    fill = defaults() if base is None else base
    for key, flag in SETTINGS:
        given = getattr(args, key)
        if given is None:
            setattr(args, key, fill[key])
        elif base is not None and key in GROWABLE and int(given) != int(base[key]):
            if int(given) < int(base[key]):
                raise InputError(f"{flag} {given} is smaller than the {base[key]} {base_path} was learned with: a "
                                 "library can grow, not shrink (leave it out, or give more)")
            continue  # a bigger bank or buffer: the library grows into it (library.grow)
        elif base is not None and not _same_setting(given, base[key]):
            show = str if isinstance(base[key], str) else "{:g}".format
            raise InputError(f"{flag} {show(given)} differs from the {show(base[key])} {base_path} was learned "
                             f"with: a library goes on learning with its own settings (leave {flag} out)")


def _same_setting(given, have) -> bool:
    if isinstance(have, str):
        return given == have
    return bool(np.float32(given) == np.float32(have)) if isinstance(have, float) else int(given) == int(have)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from selfimitate_jax import library

    d = defaults()
    p.add_argument("episodes", nargs="+", type=Path, metavar="EPISODES",
                   help="episode .npz files or feature streams ('-': standard input, or a named pipe: read to "
                        "its end first)")
    p.add_argument("--segments", type=Path, action="append", default=None, metavar="SEG.json",
                   help="segments of an episode from `selfimitate segment` (repeat once per episode, in "
                        "order; '-': standard input, from `segment --out -`); default: the episodes' "
                        "ground-truth actions")
    p.add_argument("--library", type=Path, default=None, metavar="LIBRARY.npz",
                   help="go on learning this library (with its own settings and channels; a bigger "
                        "--num-models or --capacity grows it; --out may be the same file): the new segments "
                        "join its models or found new ones")
    p.add_argument("--rho", type=float, default=None, help=f"TGARM vigilance ρ in (0, 1) (default: {d['rho']:g})")
    p.add_argument("--gamma", type=float, default=None,
                   help=f"initial node covariance γ·I, rad² (> 0; default: {d['gamma']:g})")
    p.add_argument("--margin", type=float, default=None,
                   help=f"added to the per-frame log-likelihood threshold, nats (default: {d['margin']:g})")
    p.add_argument("--num-models", type=int, default=None,
                   help=f"model slots in the library (default: {d['num_models']})")
    p.add_argument("--capacity", type=int, default=None, help=f"nodes per model (default: {d['capacity']})")
    p.add_argument("--cov-floor", type=float, default=None,
                   help=f"covariance floor ε, rad² (default: {d['cov_floor']:g})")
    p.add_argument("--blend", choices=library.BLENDS, default=None,
                   help="eqs. (27)-(28) on the states and edges a segment adds: 'seen' counts them 0 for "
                        "the segments before it, 'prior' lets their initial pi0 / a0 stand for them (the "
                        f"release before) (default: {d['blend']})")
    p.add_argument("--out", type=Path, required=True, metavar="LIBRARY.npz", help="output library")
    from selfimitate_jax import streams

    streams.add_stream_arguments(p)


def load_base(path: Path) -> dict:
    """A library to go on learning (``learn --library``): its state, settings, channels
    (:func:`selfimitate_jax.play.library_channels`), and the records beside it (``.segments.csv``,
    ``.streams.json``), which the continued library's records extend."""
    from selfimitate_jax import library
    from selfimitate_jax.play import library_channels, stream_records

    state, cfg, params = library.load_library(path)
    records = stream_records(path)
    channels = library_channels(path, cfg.tgarm.dim, records)
    rows_path = Path(str(path) + ".segments.csv")
    rows = []
    if rows_path.is_file():
        try:  # every field kept as written (text), to be written back as it is
            with open(rows_path, newline="") as f:
                reader = csv.DictReader(f)
                header, rows = reader.fieldnames or [], list(reader)
        except (OSError, ValueError, csv.Error) as err:
            raise InputError(f"{rows_path} is damaged ({type(err).__name__}: {err})") from None
        if set(header) != set(SEGMENT_FIELDS):
            raise InputError(f"{rows_path} is not a learn segments record (columns {header!r}; move it away "
                             "to go on without it)")
    return {"state": state, "cfg": cfg, "settings": library_settings(cfg, params), "channels": channels,
            "segment_rows": rows, "stream_records": records}


def load_joints(path: Path) -> dict:
    """``joints`` (T, D) float32 and, if present, ground truth (starts, ends, labels) of an episode."""
    check_file(path, "episode file")
    z, names = read_npz(path, what="an episode .npz", keys=("joints", "starts", "ends", "labels", "fps"))
    if "joints" not in z:
        raise InputError(f"{path} has no 'joints' array (keys: {', '.join(names)})")
    j = np.asarray(z["joints"])
    if j.ndim != 2 or j.shape[0] < 1 or not np.issubdtype(j.dtype, np.number):
        raise InputError(f"{path}: 'joints' must be a numeric (T, D) array with T ≥ 1, got {j.dtype} {j.shape}")
    j = j.astype(np.float32)
    if not np.all(np.isfinite(j)):
        raise InputError(f"{path}: 'joints' holds {int((~np.isfinite(j)).sum())} non-finite values")
    out = {"joints": j}
    if "fps" in z:  # its joints' rate (``simulate`` writes 30); else the sim's 30 fps
        out["fps"] = npz_frame_rate(z["fps"], path)
    if "starts" in z and "ends" in z:
        from selfimitate_jax.metrics import check_ground_truth

        out["starts"], out["ends"], labels = check_ground_truth(z["starts"], z["ends"], z.get("labels"),
                                                                len(j), path)
        out["labels"] = labels if labels is not None else [str(i) for i in range(len(out["starts"]))]
    return out


def resample_episode(ep: dict, fps_from: float, fps_to: float) -> dict:
    """``ep`` (an input of :func:`run`) read at ``fps_to``: ``joints`` linear in time from the first frame
    to the last one's (:func:`selfimitate_jax.play.to_rate`), and where each of the file's frames lies
    among those rows, so that its segments and ground truth map onto them: ``slots``, the first row at or
    after the frame's time, and ``end_slots``, the last row before the next frame's (through the
    recorder's clock where the input has one). Adjacent segments stay adjacent (a 60 fps frame pair 2k,
    2k + 1 is the 30 fps row k; a 30 fps frame k the 60 fps rows 2k, 2k + 1); a segment too short to hold
    a row of its own, at a lower rate, keeps the row after its start. A stream's record gains
    ``learned_fps``."""
    from selfimitate_jax.play import to_rate

    n = len(ep["joints"])
    joints = to_rate(ep["joints"], n, fps_from, fps_to).astype(np.float32)
    r, last = fps_to / fps_from, len(joints) - 1

    def first_row(frames) -> np.ndarray:
        return np.clip(np.ceil(np.asarray(frames, np.float64) * r - 1e-9).astype(np.int64), 0, last)

    def end_row(frames) -> np.ndarray:
        return np.clip(np.ceil((np.asarray(frames, np.float64) + 1) * r - 1e-9).astype(np.int64) - 1, 0, last)

    frames = ep["slots"] if "slots" in ep else np.arange(n)
    out = {**ep, "joints": joints, "slots": first_row(frames), "end_slots": end_row(frames)}
    if "starts" in ep:
        starts = first_row(ep["starts"])
        out.update(starts=starts, ends=np.maximum(end_row(ep["ends"]), starts))
    if "stream" in ep:
        out["stream"] = {**ep["stream"], "learned_fps": float(fps_to)}
    return out


def load_segments(path: Path, num_frames: int) -> list[tuple[int, int]]:
    """The ``segments`` of a JSON ``selfimitate segment`` wrote (``-``: read from standard input, as
    ``segment --out -`` writes it), checked against the episode's ``num_frames``."""
    if str(path) == "-":
        path = STDIN
    else:
        check_file(path, "segments file")
    try:
        data = json.loads(sys.stdin.read() if path is STDIN else path.read_text())
        segs = [(int(s), int(e)) for s, e in data["segments"]]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise InputError(f"{path} is not a segments JSON with 'segments': [[start, end], ...] ({err})") from None
    made_from = data.get("num_frames") if isinstance(data, dict) else None
    if isinstance(made_from, int) and not isinstance(made_from, bool) and made_from != num_frames:
        raise InputError(f"{path} holds the segments of {data.get('input', 'another input')} ({made_from} "
                         f"frames), and the episode has {num_frames} frames: pass the segments of this episode")
    for s, e in segs:
        if not (0 <= s <= e < num_frames):
            raise InputError(f"{path}: segment [{s}, {e}] is outside the episode's frames 0..{num_frames - 1}")
    return segs


class _Stdin:
    """Standard input where a segments file is named ``-`` (it names itself so in messages)."""

    def __str__(self) -> str:
        return "standard input"


STDIN = _Stdin()


def label_segments(bounds, starts, ends, labels) -> list[str]:
    """Each segment's label: the true action it overlaps most ('none' where it overlaps none)."""
    out = []
    for s, e in bounds:
        overlap = np.minimum(e, np.asarray(ends)) - np.maximum(s, np.asarray(starts)) + 1
        k = int(np.argmax(overlap)) if len(overlap) else -1
        out.append(labels[k] if k >= 0 and overlap[k] > 0 else "none")
    return out


def learn_library(cfg, params, segs: np.ndarray, valid: np.ndarray, show_progress: bool = True, state=None):
    """Learn ``segs`` in chunks of :data:`CHUNK` (one compiled shape; progress bar) into ``state`` (default
    an empty library); returns ``(state, info)`` with ``info`` concatenated over the real segments."""
    import functools

    import jax
    import jax.numpy as jnp

    from selfimitate_jax import library
    from selfimitate_jax.io import progress

    n = len(segs)
    pad = (-n) % CHUNK
    segs = np.concatenate([segs, np.zeros((pad,) + segs.shape[1:], segs.dtype)])
    valid = np.concatenate([valid, np.zeros((pad,) + valid.shape[1:], bool)])
    mask = np.arange(n + pad) < n
    step = jax.jit(functools.partial(library.learn_segments, cfg))
    state = library.init(cfg) if state is None else state
    infos = []
    with progress(total=n, unit="segment", desc="learn", enabled=show_progress) as bar:
        for i in range(0, n + pad, CHUNK):
            sl = slice(i, i + CHUNK)
            state, info = step(params, jnp.asarray(segs[sl]), jnp.asarray(valid[sl]), jnp.asarray(mask[sl]),
                               state)
            infos.append(jax.tree.map(np.asarray, info))
            bar.update(int(mask[sl].sum()))
    info = jax.tree.map(lambda *a: np.concatenate(a)[:n], *infos)
    return state, info


def check_memory(cfg) -> None:
    """Refuse a library that cannot be learned in this machine's memory, in one line naming its size
    (--capacity 100 000 was killed by the kernel after half a minute, with no message)."""
    from selfimitate_jax import library
    from selfimitate_jax.runtime import physical_memory_bytes

    library.check_memory(cfg, physical_memory_bytes(), "this machine's", "lower --capacity or --num-models")


def run(args: argparse.Namespace) -> int:
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import library, tgarm
    from selfimitate_jax.io import check_writable

    base = None
    if args.library is not None:  # go on learning it: its state, settings, channels and records
        base = load_base(args.library)
    resolve_settings(args, None if base is None else base["settings"], args.library)
    for name, val, ok, bounds in (("--rho", args.rho, 0 < args.rho < 1, "0 < ρ < 1"),
                                  ("--gamma", args.gamma, args.gamma > 0, "γ > 0"),
                                  ("--margin", args.margin, np.isfinite(args.margin), "a finite number"),
                                  ("--num-models", args.num_models, args.num_models >= 1, "≥ 1"),
                                  ("--capacity", args.capacity, args.capacity >= 1, "≥ 1"),
                                  ("--cov-floor", args.cov_floor, args.cov_floor > 0, "> 0")):
        if not (np.isfinite(val) and ok):
            raise InputError(f"{name} {val} is out of range ({bounds})")
    from selfimitate_jax import streams
    from selfimitate_jax.stream_text import metadata_file
    from selfimitate_jax.stream_units import wraps_note

    segment_files = [p for p in (args.segments or ()) if str(p) != "-"]
    if len(args.segments or ()) - len(segment_files) + sum(str(p) == "-" for p in args.episodes) > 1:
        raise InputError("standard input ('-') can be read once: as one episode or as one --segments")
    check_writable(args.out, inputs=[*args.episodes, *segment_files,
                                   *(metadata_file(p) for p in args.episodes if streams.is_stream_path(p))])
    if args.segments is not None and len(args.segments) != len(args.episodes):
        raise InputError(f"{len(args.segments)} --segments files for {len(args.episodes)} episodes "
                         "(give one per episode, in order, or none for ground truth)")
    streams.check_stream_flags(args, args.episodes)
    pieces, labels, have_labels = [], [], True
    dim = None
    stream_records = []
    from selfimitate_jax.sim.model import FPS, JOINT_NAMES

    ref = ref_path = ref_fps = None
    seg_rows: list[dict] = []  # one per segment: where it is and, once learned, its model
    if base is not None:  # the new inputs are matched to the library's channels
        ch = base["channels"]
        dim, ref, ref_path, ref_fps = len(ch.names), list(ch.names) if _named(ch.names) else None, args.library, \
            ch.fps
    read_paths = []  # what was read: a pipe's temporary file in its place
    with contextlib.ExitStack() as inputs:  # a pipe's temporary files are removed when every input is read
        for i, path in enumerate(args.episodes):
            read, note = inputs.enter_context(spooled_input(path, "episode file"))  # '-' or a pipe: a file
            read_paths.append(read)
            if note is not None:
                print(f"selfimitate learn: {note}", file=sys.stderr)
            if streams.is_stream_path(read):  # a joint-angle (feature) stream, not an episode .npz
                ep = streams.episode_from_stream(read, args)
                ep["stream"]["source"] = str(path)  # as given, not a pipe's temporary file
                if (note := wraps_note(ep["stream"], path)) is not None:
                    print(f"selfimitate learn: {note}", file=sys.stderr)
                names = ep["stream"]["channel_names"] if _named(ep["stream"]["channel_names"]) else None
                fps = float(ep["stream"].get("clock", {}).get("fps", ep["stream"]["fps"]))
            else:
                ep = load_joints(read)
                names = list(JOINT_NAMES) if ep["joints"].shape[1] == len(JOINT_NAMES) else None
                fps = ep.get("fps", FPS)
            if dim is None:
                dim, ref, ref_path, ref_fps = ep["joints"].shape[1], names, path, fps
            elif ep["joints"].shape[1] != dim:
                raise InputError(f"{path} has {ep['joints'].shape[1]} joints, "
                                 f"{'the first episode' if base is None else ref_path} {dim}")
            ep, order = align_channels(ep, names, path, ref, ref_path)
            truth = list(zip(ep["starts"].tolist(), ep["ends"].tolist())) if "starts" in ep else None  # as given
            if abs(fps / ref_fps - 1.0) > 1e-3:  # a model's step is one frame: the library's rate
                n = len(ep["joints"])
                ep = resample_episode(ep, fps, ref_fps)
                print(f"selfimitate learn: {path} is at {fps:.4g} fps, {ref_path} at {ref_fps:.4g}: resampled to "
                      f"{ref_fps:.4g} fps (linear in time, {n} frames to {len(ep['joints'])}), its segments mapped "
                      "onto those frames", file=sys.stderr)
                fps = ref_fps
            if order is not None:
                print(f"selfimitate learn: {path}: its channels are {ref_path}'s in another order; learned in "
                      f"{ref_path}'s", file=sys.stderr)
            if "stream" in ep:
                stream_records.append(ep["stream"])
            if args.segments is not None and "slots" in ep:  # segments in the file's frames, joints on the clock
                # (or resampled to the library's rate): each segment on the rows of its frames' times
                slots = ep["slots"]
                ends = ep.get("end_slots", slots)
                given = load_segments(args.segments[i], len(slots))
                bounds = [(int(slots[s]), max(int(ends[e]), int(slots[s]))) for s, e in given]
                clk = ep.get("stream", {}).get("clock")
                if clk is not None:
                    print(f"selfimitate learn: {path}: {clk['num_slots'] - len(slots)} of the {clk['num_slots']} "
                          f"frames of its recorder's clock ({clk['fps']:.4g} fps) are missing; learned on that clock, "
                          f"{clk['filled']} blended from the frames either side"
                          + (f", {clk['held']} held in stalls" if clk["held"] else ""), file=sys.stderr)
            elif args.segments is not None:
                bounds = given = load_segments(args.segments[i], len(ep["joints"]))
            elif "starts" in ep:
                bounds, given = list(zip(ep["starts"].tolist(), ep["ends"].tolist())), truth
            else:
                raise InputError(f"{path} has no ground-truth starts/ends: pass --segments")
            # frames as given (the file's), seconds from the frames learned (on a recorder's clock, its times)
            seg_rows += [{"input": str(path), "start": int(s), "end": int(e), "start_s": a / fps,
                          "end_s": (b + 1) / fps} for (s, e), (a, b) in zip(given, bounds)]
            if "starts" in ep:
                labels += label_segments(bounds, ep["starts"], ep["ends"], ep["labels"])
            else:
                have_labels = False
            pieces += [ep["joints"][s:e + 1] for s, e in bounds]
    streams.check_stream_flags(args, read_paths)  # a pipe is known once read
    if not pieces:
        raise InputError("no segments to learn")

    cfg = library.LibraryConfig(args.num_models, tgarm.TGARMConfig(args.capacity, dim, args.cov_floor),
                                args.blend)
    check_memory(cfg)
    params = library.make_params(args.rho, args.gamma, loglik_margin=args.margin)
    length = max(len(x) for x in pieces)
    length = -(-length // 16) * 16  # a few compiled shapes, not one per data set
    segs = np.zeros((len(pieces), length, dim), np.float32)
    valid = np.zeros((len(pieces), length), bool)
    for k, x in enumerate(pieces):
        segs[k, :len(x)], valid[k, :len(x)] = x, True

    start = None
    if base is not None:
        start = base["state"]
        if (cfg.num_models, cfg.tgarm.capacity) != (base["cfg"].num_models, base["cfg"].tgarm.capacity):
            _, start = library.grow(base["cfg"], start, cfg.num_models, cfg.tgarm.capacity)
            print(f"grew {args.library} from {base['cfg'].num_models} models × {base['cfg'].tgarm.capacity} nodes "
                  f"to {cfg.num_models} × {cfg.tgarm.capacity}")
    state, info = learn_library(cfg, params, segs, valid, state=start)
    summary = jax.jit(library.summarize, static_argnums=0)(
        cfg, params, state, jax.tree.map(jnp.asarray, info), jnp.asarray(segs), jnp.asarray(valid))
    row = library.summary_row(summary, labels if have_labels else None)
    library.save_library(args.out, state, cfg, params)
    for k, r in enumerate(seg_rows):
        r.update(model=int(info.model[k]), founded=int(bool(info.founded[k])),
                 label=labels[k] if have_labels else "")
    before = [] if base is None else base["segment_rows"]
    table = write_rows_csv(Path(str(args.out) + ".segments.csv"), before + seg_rows, SEGMENT_FIELDS)
    stream_records = ([] if base is None else base["stream_records"]) + stream_records
    if not stream_records:  # a record left by a library this one replaced would describe other channels
        streams.stream_record_path(args.out).unlink(missing_ok=True)
    else:
        rec = streams.write_stream_record(args.out, stream_records)
        r0 = stream_records[0]
        print(f"streams: {len(stream_records)} at {r0.get('learned_fps', r0['fps']):g} fps, channels "
              f"{', '.join(f'{n} [{u}]' for n, u in zip(r0['channel_names'], r0['learned_units']))} "
              f"(as learned; recorded in {rec})")

    num_models = row["num_models"]
    unit = mse_unit(stream_records)
    nodes = np.asarray(state.tgarm.num_active)[:num_models]
    frames = int(valid.sum())
    learned_before = 0
    if base is not None:
        old = base["state"]
        learned_before = int(np.asarray(old.num_samples).sum())
        print(f"continued {args.library}: {int(old.num_models)} models, {learned_before} frames learned before "
              f"({len(before)} segments on record)")
    print(f"learned {len(pieces)} segments ({frames} frames, {dim} joints) from {len(args.episodes)} "
          f"episode(s) with ρ={args.rho:g}, γ={args.gamma:g}: {num_models} models"
          + ("" if base is None else f" ({int(np.asarray(info.founded).sum())} of them new)"))
    print(f"nodes per model: {' '.join(str(int(n)) for n in nodes)} (total {row['num_nodes']})")
    new = "" if base is None else "new "
    print(f"compression ratio {(learned_before + frames) / max(row['num_nodes'], 1):.2f} samples/node; "
          f"MSE {row['mse']:.3g} {unit} (Viterbi path through each {new}segment's model), "
          f"{row['mse_nodes']:.3g} {unit} (each {new}frame to its model's nearest node)")
    print(f"overflow: {row['node_overflow']} frames not learned (node buffers full), "
          f"{row['model_overflow']} segments not learned (library full)")
    if have_labels:
        src = "Inc-KSFA" if args.segments is not None else "ground-truth"
        purity, rand, which = row["purity"], row["adjusted_rand"], f"{src} segments"
        if before and all(r["label"] for r in before):  # every segment on record has its label
            pred = np.array([int(r["model"]) for r in before] + [int(m) for m in info.model])
            true = np.array([r["label"] for r in before] + list(labels))
            purity, rand = library.purity(pred, true), library.adjusted_rand_index(pred, true)
            which = f"all {len(pred)} segments on record, the new ones {src}"
        elif base is not None:
            which = (f"the new {src} segments; the earlier ones have no "
                     + ("labels" if before else "record") + f" beside {args.library}")
        print(f"purity {purity:.3f}, adjusted Rand index {rand:.3f} ({which}, scored with the ground-truth "
              "labels)")
    print(f"wrote {args.out} and {table} (each segment's model)")
    return 0
