"""Sweep grids as TOML config: ρ × γ × τ × σ over a set of simulated episodes.

A config file has up to four tables (every key optional except the grid's ``rho``)::

    [episodes]              # which simulated episodes the grid runs over
    actions = "all"         # "all" (Table 3 order) or a list of labels
    speeds = [1.0]          # peak joint speeds, rad/s
    groups = ["fixed"]      # "fixed" (pauses) and/or "fluid"
    seeds = [0]
    noise = 0.01            # sensor noise std on the [0, 1] intensity scale
    shuffle = false         # perform the actions in a seeded random order of their pairs
    pause = 1.0             # s still between actions of the fixed-group episodes (fluid: none)
    pause_max = 2.0         # with pause: each pause uniform in [pause, pause_max] s, seeded
    speed_max = 4.0         # each action's speed uniform in [speed, speed_max] rad/s, seeded

    [grid]
    rho = [0.5, 0.6, 0.7]   # vigilance, each in (0, 1)
    gamma = [0.01]          # initial covariance γ (Γ = γ I), each > 0
    tau = [...]             # ζ threshold, each >= 0 (default: Inc-KSFA's chosen τ)
    sigma = [...]           # RBF kernel width, each > 0 (default: Inc-KSFA's chosen σ)

    [run]
    segments = "ksfa"       # "ksfa" (learn what Inc-KSFA segments) or "truth" (ground-truth segments)
    chunk_size = 64         # grid points per compiled call (bounds memory)

    [segmentation]          # the rest of the start/end rule, one value each (default: the package's)
    noise_gate = 4.0        # any of hysteresis, noise_gate, onset_gate (numbers) and min_duration,
    smooth = 2              # min_gap, smooth, join_gap, start_lead (frames); boundaries.make_params checks
    join_gap = 16           # them (these seven with grid tau = [0.2] are boundaries.NOISY_CAMERA,
    hysteresis = 0.3        # for a noisy camera); reversal, the reversal cue's threshold (a cosine in
    onset_gate = 1.0        # [-1, 1]; -1: off; the sweep computes each episode's motion cue); bridge
                            # and bridge_rest, the opt-in bridge (results/bridge_calibration.md; the
                            # sweep then computes each episode's motion energy)
    min_gap = 1
    start_lead = 0

Unknown keys and out-of-range values raise :class:`InputError` naming the key and the value, as do
``tau``, ``sigma`` and ``[segmentation]`` with ``segments = "truth"`` (they would change nothing).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import tomllib
from pathlib import Path

import numpy as np

from selfimitate_jax.errors import InputError


@dataclasses.dataclass(frozen=True)
class EpisodeSet:
    actions: tuple[str, ...] | str = "all"
    speeds: tuple[float, ...] = (1.0,)
    groups: tuple[str, ...] = ("fixed",)
    seeds: tuple[int, ...] = (0,)
    noise: float = 0.01
    shuffle: bool = False
    pause: float | None = None  # None: the scene's 1.0 s (sim.FIXED_PAUSE)
    pause_max: float | None = None
    speed_max: float | None = None  # None: every action at its episode's speed

    #: the keys that are left out of the digest while at their default (added after configs existed)
    LATER = (("shuffle", False), ("pause", None), ("pause_max", None), ("speed_max", None))


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    episodes: EpisodeSet
    rho: tuple[float, ...]
    gamma: tuple[float, ...]
    tau: tuple[float, ...] | None = None  # None: Inc-KSFA's default τ
    sigma: tuple[float, ...] | None = None  # None: Inc-KSFA's default σ
    segments: str = "ksfa"
    chunk_size: int = 64
    rule: tuple[tuple[str, float | int], ...] = ()  # [segmentation]: boundaries.make_params overrides

    def to_json(self) -> dict:
        return dataclasses.asdict(self)

    def digest(self) -> str:
        """A stable hash of everything that changes the results (the chunk size does not; an empty
        [segmentation] table, and [episodes] shuffle / pause / pause_max / speed_max at their defaults, hash as the
        configs written before they existed)."""
        d = self.to_json()
        d.pop("chunk_size")
        if not d["rule"]:
            d.pop("rule")
        for key, default in EpisodeSet.LATER:
            if d["episodes"][key] == default:
                d["episodes"].pop(key)
        blob = json.dumps(d, sort_keys=True, default=list).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


_TABLES = {
    "episodes": {"actions", "speeds", "groups", "seeds", "noise", "shuffle", "pause", "pause_max", "speed_max"},
    "grid": {"rho", "gamma", "tau", "sigma"},
    "run": {"segments", "chunk_size"},
    "segmentation": {"hysteresis", "noise_gate", "onset_gate", "min_duration", "min_gap", "smooth", "join_gap",
                     "start_lead", "reversal", "bridge", "bridge_rest"},
}


def _floats(source: str, table: str, key: str, value, *, lo=None, hi=None, lo_open=False,
            hi_open=False) -> tuple[float, ...]:
    """Finite numbers (one or a list), each in range; an error names the file, the key and the value."""
    values = value if isinstance(value, list) else [value]
    where = f"{source}: [{table}] {key}"
    if not values:
        raise InputError(f"{where} is an empty list: the grid would be empty")
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"{where} = {v!r} is not a finite number")
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise InputError(f"{where} = {v!r} is out of range (must be {'>' if lo_open else '>='} {lo})")
        if hi is not None and (v >= hi if hi_open else v > hi):
            raise InputError(f"{where} = {v!r} is out of range (must be {'<' if hi_open else '<='} {hi})")
        out.append(float(v))
    return tuple(out)


def _one_float(source: str, table: str, key: str, value, **bounds) -> float:
    """A single number (not a list), range-checked as :func:`_floats` does."""
    if isinstance(value, list):
        raise InputError(f"{source}: [{table}] {key} = {value!r} must be one number, not a list")
    return _floats(source, table, key, value, **bounds)[0]


def parse_config(raw: dict, *, source: str = "config") -> SweepConfig:
    """Validate a parsed TOML document into a :class:`SweepConfig`."""
    for table, body in raw.items():
        if table not in _TABLES and not isinstance(body, dict):  # a key outside any table
            home = [t for t, keys in _TABLES.items() if table in keys]
            raise InputError(f"{source}: {table} = ... stands outside any table"
                             + (f"; it belongs in [{home[0]}]" if home else f"; tables: {', '.join(_TABLES)}"))
        if table not in _TABLES:
            raise InputError(f"{source}: unknown table [{table}]; valid: {', '.join(_TABLES)}")
        if not isinstance(body, dict):
            raise InputError(f"{source}: [{table}] must be a table")
        for key in body:
            if key not in _TABLES[table]:
                raise InputError(f"{source}: unknown key {key!r} in [{table}]; valid: "
                                 f"{', '.join(sorted(_TABLES[table]))}")
    ep = raw.get("episodes", {})
    grid = raw.get("grid", {})
    run = raw.get("run", {})
    if "rho" not in grid:
        raise InputError(f"{source}: [grid] rho is required")

    actions = ep.get("actions", "all")
    if actions != "all":
        if not isinstance(actions, list) or not actions or not all(isinstance(a, str) for a in actions):
            raise InputError(f"{source}: [episodes] actions = {actions!r} must be \"all\" or a non-empty list of "
                             "labels")
        from selfimitate_jax.sim import ACTION_LABELS

        unknown = [a for a in actions if a not in ACTION_LABELS]
        if unknown:
            raise InputError(f"{source}: unknown action {unknown[0]!r}; valid: {', '.join(ACTION_LABELS)}")
        actions = tuple(actions)
    groups = ep.get("groups", ["fixed"])
    groups = groups if isinstance(groups, list) else [groups]
    if not groups or any(g not in ("fixed", "fluid") for g in groups):
        raise InputError(f"{source}: [episodes] groups = {groups!r}; valid: fixed, fluid")
    seeds = ep.get("seeds", [0])
    seeds = seeds if isinstance(seeds, list) else [seeds]
    if not seeds or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds):
        raise InputError(f"{source}: [episodes] seeds = {seeds!r} must be non-negative integers")
    shuffle = ep.get("shuffle", False)
    if not isinstance(shuffle, bool):
        raise InputError(f"{source}: [episodes] shuffle = {shuffle!r} must be true or false")
    pause, pause_max = (_one_float(source, "episodes", k, ep[k], lo=0) if k in ep else None
                        for k in ("pause", "pause_max"))
    if pause_max is not None and pause is None:
        raise InputError(f"{source}: [episodes] pause_max = {pause_max!r} needs a pause (the shortest) as well")
    if pause_max is not None and pause_max < pause:
        raise InputError(f"{source}: [episodes] pause_max = {pause_max!r} is below pause = {pause!r}")
    if pause is not None and "fixed" not in groups:
        raise InputError(f"{source}: [episodes] pause = {pause!r} is for the fixed group, and groups = "
                         f"{groups!r} has none")
    speeds = _floats(source, "episodes", "speeds", ep.get("speeds", [1.0]), lo=0, lo_open=True)
    speed_max = (_one_float(source, "episodes", "speed_max", ep["speed_max"], lo=0, lo_open=True)
                 if "speed_max" in ep else None)
    if speed_max is not None and speed_max < max(speeds):
        raise InputError(f"{source}: [episodes] speed_max = {speed_max!r} is below speeds = {list(speeds)!r} "
                         "(each episode's actions are drawn from [speed, speed_max])")
    episodes = EpisodeSet(
        actions=actions,
        speeds=speeds,
        groups=tuple(groups),
        seeds=tuple(int(s) for s in seeds),
        noise=_one_float(source, "episodes", "noise", ep.get("noise", 0.01), lo=0),
        shuffle=shuffle,
        pause=pause,
        pause_max=pause_max,
        speed_max=speed_max,
    )
    segments = run.get("segments", "ksfa")
    if segments not in ("ksfa", "truth"):
        raise InputError(f"{source}: [run] segments = {segments!r}; valid: ksfa, truth")
    if segments == "truth":  # the ground-truth segments take no τ, σ or decision rule: a grid would repeat
        unused = [f"[grid] {k}" for k in ("tau", "sigma") if k in grid] + (["[segmentation]"]
                                                                           if raw.get("segmentation") else [])
        if unused:
            raise InputError(f"{source}: {', '.join(unused)} has no effect with [run] segments = \"truth\" "
                             "(the ground-truth segments); remove it, or segment with \"ksfa\"")
    chunk = run.get("chunk_size", 64)
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise InputError(f"{source}: [run] chunk_size = {chunk!r} must be a positive integer")
    return SweepConfig(
        episodes=episodes,
        rho=_floats(source, "grid", "rho", grid["rho"], lo=0, hi=1, lo_open=True, hi_open=True),
        gamma=_floats(source, "grid", "gamma", grid.get("gamma", [0.01]), lo=0, lo_open=True),
        tau=_floats(source, "grid", "tau", grid["tau"], lo=0) if "tau" in grid else None,
        sigma=_floats(source, "grid", "sigma", grid["sigma"], lo=0, lo_open=True) if "sigma" in grid else None,
        segments=segments,
        chunk_size=chunk,
        rule=_rule(raw.get("segmentation", {}), source),
    )


def _rule(body: dict, source: str) -> tuple:
    """The [segmentation] table as sorted (name, value) pairs, each checked by boundaries.make_params."""
    if not body:
        return ()
    from selfimitate_jax import boundaries

    out = []
    for key in sorted(body):
        v = body[key]
        if key in boundaries.INT_FIELDS:
            if isinstance(v, bool) or not isinstance(v, int):
                raise InputError(f"{source}: [segmentation] {key} = {v!r} must be a whole number of frames")
        elif isinstance(v, list):
            raise InputError(f"{source}: [segmentation] {key} = {v!r} must be one number (τ is the grid's "
                             "axis; the rest of the rule is fixed per sweep)")
        else:
            v = _one_float(source, "segmentation", key, v)
        out.append((key, v))
    try:
        boundaries.make_params(**dict(out))
    except InputError as err:
        raise InputError(f"{source}: [segmentation] {err}") from None
    return tuple(out)


def load_config(path: str | Path) -> SweepConfig:
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"config {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"cannot read config {path}: {err}") from None
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"config {path} is not valid TOML: {err}") from None
    return parse_config(raw, source=str(path))


def grid_points(rho, gamma, tau, sigma) -> dict[str, np.ndarray]:
    """The Cartesian grid, in the order (σ, τ, γ, ρ) slowest to fastest, as flat float arrays."""
    pts = list(itertools.product(sigma, tau, gamma, rho))
    arr = np.asarray(pts, dtype=np.float64).reshape(-1, 4)
    return {"sigma": arr[:, 0], "tau": arr[:, 1], "gamma": arr[:, 2], "rho": arr[:, 3]}
