"""Episodes: specification, MJX simulation + rendering, the on-disk cache and the .npz format."""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import json
import math
import numbers
from pathlib import Path

import numpy as np

from selfimitate_jax.errors import InputError
from selfimitate_jax.io import check_file, npz_frame_rate, read_npz
from selfimitate_jax.sim import actions as act
from selfimitate_jax.sim.model import FPS, JOINT_NAMES, STEPS_PER_FRAME, Indices, assets_dir

#: Bump when the physics or the renderer change in a way the fingerprint below cannot see.
DATASET_VERSION = 1


@dataclasses.dataclass(frozen=True)
class EpisodeSpec:
    """Everything that determines an episode.

    Attributes:
      actions: labels in the order performed (``ACTION_LABELS`` for the whole of Table 3).
      speed: peak joint speed in rad/s (the paper uses 1.0, 2.5, 4.0).
      group: ``"fixed"`` (``FIXED_PAUSE`` s still between actions) or ``"fluid"`` (no pause).
      seed: seeds the sensor noise and, with ``shuffle``, the order of the action pairs.
      noise: Gaussian sensor noise std on the [0, 1] intensity scale (0 = clean frames).
      shuffle: perform ``actions`` in a seeded random order of their units (pairs stay together).
      pause: s still between actions in the "fixed" group (None: ``FIXED_PAUSE``, 1.0 s).
      pause_max: with ``pause``, each pause is drawn uniformly from [pause, pause_max], seeded by
        ``seed`` (a demonstrator who does not keep time); None: every pause is ``pause``.
      speed_max: each action's peak speed drawn uniformly from [speed, speed_max], seeded by ``seed``
        (a demonstrator who does not keep one pace); None: every action at ``speed``.

    The pause and speed_max fields are left out of the JSON (and so of the cache key) while they are
    None, so the episodes of the default schedule keep the keys they had before the fields existed.
    """

    actions: tuple[str, ...]
    speed: float
    group: str
    seed: int = 0
    noise: float = 0.0
    shuffle: bool = False
    pause: float | None = None
    pause_max: float | None = None
    speed_max: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "actions", act.check_labels(self.actions))
        if not (isinstance(self.speed, (int, float)) and math.isfinite(self.speed) and self.speed > 0):
            raise InputError(f"speed must be a positive number of rad/s, got {self.speed}")
        object.__setattr__(self, "speed", float(self.speed))
        if self.group not in act.GROUPS:
            raise InputError(f"unknown group {self.group!r}; valid: {', '.join(act.GROUPS)}")
        if not (isinstance(self.noise, (int, float)) and math.isfinite(self.noise) and self.noise >= 0):
            raise InputError(f"noise std must be a number >= 0, got {self.noise}")
        object.__setattr__(self, "noise", float(self.noise))
        if isinstance(self.seed, bool) or not isinstance(self.seed, numbers.Integral) or self.seed < 0:
            raise InputError(f"seed must be an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "shuffle", bool(self.shuffle))
        for name in ("pause", "pause_max"):
            value = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value)
                                               and value >= 0):
                raise InputError(f"{name} must be a number of seconds >= 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.pause is None and self.pause_max is not None:
            raise InputError(f"pause_max {self.pause_max:g} s needs a pause (the shortest) as well")
        if self.pause_max is not None and self.pause_max < self.pause:
            raise InputError(f"pause_max {self.pause_max:g} s is below pause {self.pause:g} s")
        if self.speed_max is not None:
            if isinstance(self.speed_max, bool) or not (isinstance(self.speed_max, (int, float))
                                                        and math.isfinite(self.speed_max)):
                raise InputError(f"speed_max must be a number of rad/s, got {self.speed_max!r}")
            if self.speed_max < self.speed:
                raise InputError(f"speed_max {self.speed_max:g} rad/s is below speed {self.speed:g} rad/s")
            object.__setattr__(self, "speed_max", float(self.speed_max))
        if self.pause is not None and self.group != "fixed":
            raise InputError(f"pause {self.pause:g} s is for the 'fixed' group; the {self.group!r} group "
                             "has no pauses")

    @property
    def order(self) -> tuple[str, ...]:
        """The labels in the order they are performed."""
        return act.shuffled_units(self.seed, self.actions) if self.shuffle else self.actions

    def pauses(self) -> np.ndarray | None:
        """The pause before each action but the first (s), or None for the group's default."""
        if self.pause is None:
            return None
        gaps = max(len(self.actions) - 1, 0)
        if self.pause_max is None:
            return np.full(gaps, self.pause)
        # Its own stream of the seed: the shuffle's order and the sensor noise draw from others.
        return np.random.default_rng([self.seed, 1]).uniform(self.pause, self.pause_max, gaps)

    def speeds(self) -> np.ndarray | float:
        """Each action's peak speed in the order performed (rad/s), or ``speed`` for all."""
        if self.speed_max is None:
            return self.speed
        # Its own stream of the seed, as the pauses'.
        return np.random.default_rng([self.seed, 2]).uniform(self.speed, self.speed_max, len(self.actions))

    def schedule(self) -> act.Schedule:
        return act.build_schedule(self.order, self.speeds(), self.group, self.pauses())

    def clean(self) -> "EpisodeSpec":
        """The same motion without sensor noise (what the cache stores).

        The seed only matters to the motion through ``shuffle``, ``pause_max`` and ``speed_max``; without
        them, the clean spec has seed 0 so that every noise seed of an episode shares one simulation.
        """
        seeded = self.shuffle or self.pause_max is not None or self.speed_max is not None
        return dataclasses.replace(self, noise=0.0, seed=self.seed if seeded else 0)

    def to_json(self) -> str:
        d = dataclasses.asdict(self)
        for name in ("pause", "pause_max", "speed_max"):
            if d[name] is None:
                del d[name]
        return json.dumps(d, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "EpisodeSpec":
        d = json.loads(text)
        d["actions"] = tuple(d["actions"])
        return cls(**d)

    def key(self) -> str:
        """A stable hash of the spec and of everything that shapes the simulation (cache key)."""
        h = hashlib.sha256()
        h.update(self.to_json().encode())
        h.update(_fingerprint().encode())
        return h.hexdigest()[:24]


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "absent"


def _fingerprint() -> str:
    """The model files, the action table, the timing constants and the simulator's version, hashed.

    The versions count because an episode is what the simulator made of the schedule: an episode cached
    by one mujoco / mujoco-mjx / jax release is not reused by another, which may simulate or render the
    same spec a little differently.
    """
    h = hashlib.sha256(f"v{DATASET_VERSION}".encode())
    h.update(repr([(name, _version(name)) for name in ("mujoco", "mujoco-mjx", "jax", "jaxlib")]).encode())
    for name in ("mirror_scene.xml", "darwin_op.xml"):
        path = assets_dir() / name
        h.update(path.read_bytes() if path.is_file() else b"missing")
    lib = act.library()
    h.update(repr([(a.label, sorted(a.start.items()), [sorted(k.items()) for k in a.keyframes])
                   for a in lib.values()]).encode())
    h.update(repr((act.RAMP_TIME, act.FIXED_PAUSE, act.LEAD_IN, act.TAIL, STEPS_PER_FRAME, FPS)).encode())
    from selfimitate_jax.sim import model as mdl

    h.update(repr((mdl.OBSERVER_HEAD_TILT,)).encode())
    return h.hexdigest()


@dataclasses.dataclass(frozen=True, eq=False)
class Episode:
    """A simulated, rendered episode with its exact ground truth.

    Attributes:
      frames: ``(T, 120, 160)`` uint8 grayscale observer view (noise added if ``spec.noise > 0``).
      joints: ``(T, 20)`` float32 demonstrator joint angles (rad, ``JOINT_NAMES`` order) at 30 Hz.
      labels: ``(A,)`` action labels in performed order.
      starts, ends: ``(A,)`` int64 first / last frame of commanded motion of each action.
      fps: 30.0.
      spec: the :class:`EpisodeSpec`.
      commanded: ``(T, 20)`` float32 servo targets at the frame times.
      moving: ``(T,)`` bool, some joint commanded to move at that frame.
      qpos: ``(T, nq)`` float32 full demonstrator state positions (free base first).
      torso_height: ``(T,)`` float32 m, torso origin above the floor.
      torso_tilt: ``(T,)`` float32 rad, angle between the torso's up axis and the vertical.
    """

    frames: np.ndarray
    joints: np.ndarray
    labels: tuple[str, ...]
    starts: np.ndarray
    ends: np.ndarray
    fps: float
    spec: EpisodeSpec
    commanded: np.ndarray
    moving: np.ndarray
    qpos: np.ndarray
    torso_height: np.ndarray
    torso_tilt: np.ndarray

    @property
    def num_frames(self) -> int:
        return int(self.frames.shape[0])


_ARRAY_KEYS = ("frames", "joints", "starts", "ends", "commanded", "moving", "qpos", "torso_height",
               "torso_tilt")


def save_episode(episode: Episode, path: str | Path) -> Path:
    """Write ``episode`` as an .npz (no pickles), atomically (temporary file, then rename)."""
    from selfimitate_jax.io import atomic_path, check_writable

    path = check_writable(path)
    arrays = {k: getattr(episode, k) for k in _ARRAY_KEYS}
    arrays["labels"] = np.array(episode.labels, dtype=str)
    arrays["joint_names"] = np.array(JOINT_NAMES, dtype=str)
    arrays["fps"] = np.float64(episode.fps)
    arrays["spec"] = np.array(episode.spec.to_json())
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
    return path


def load_episode(path: str | Path) -> Episode:
    """Read an .npz written by :func:`save_episode`.

    Raises:
      InputError: the file is missing, not an .npz, or lacks a key.
    """
    path = check_file(path, "episode file")
    keys = (*_ARRAY_KEYS, "labels", "fps", "spec")
    z, names = read_npz(path, what="an episode file", keys=keys)
    missing = [k for k in keys if k not in z]
    if missing:
        raise InputError(f"cannot read {path} as an episode file: no {', '.join(missing)} "
                         f"(keys: {', '.join(names)})")
    arrays = {k: z[k] for k in _ARRAY_KEYS}
    try:
        labels = tuple(str(s) for s in z["labels"])
        fps = npz_frame_rate(z["fps"], path)
        spec = EpisodeSpec.from_json(str(z["spec"]))
    except InputError:
        raise
    except Exception as err:  # noqa: BLE001 - a malformed label, rate or spec means "not our file"
        raise InputError(f"cannot read episode file {path}: {type(err).__name__}: {err}") from None
    from selfimitate_jax.metrics import check_ground_truth

    arrays["starts"], arrays["ends"], _ = check_ground_truth(arrays["starts"], arrays["ends"], labels,
                                                             len(arrays["frames"]), path)
    return Episode(labels=labels, fps=fps, spec=spec, **arrays)


def cache_path(spec: EpisodeSpec) -> Path:
    """Where the clean (noise-free) episode of ``spec`` is cached."""
    from selfimitate_jax.runtime import cache_dir

    return cache_dir("episodes") / f"{spec.clean().key()}.npz"


def _with_noise(episode: Episode, spec: EpisodeSpec) -> Episode:
    from selfimitate_jax.sim.render import add_sensor_noise

    frames = add_sensor_noise(episode.frames, spec.noise, spec.seed)
    return dataclasses.replace(episode, frames=frames, spec=spec)


def simulate(spec: EpisodeSpec, *, cache: bool = True, progress: bool = True) -> Episode:
    """The episode of ``spec``: MJX rollout + observer render, from the cache when there.

    The cache holds the clean episode; sensor noise (seeded by ``spec.seed``) is added on the way out.
    """
    return simulate_batch([spec], cache=cache, progress=progress)[0]


def simulate_batch(specs, *, cache: bool = True, progress: bool = True, batch: bool | None = None) -> list[Episode]:
    """Episodes of ``specs``; those not cached are simulated by MJX, as one vmapped rollout (``batch``
    True) or one rollout each (False). None, the default: one each on the CPU, one batch on an
    accelerator.

    Why one each on the CPU: there an episode's bits depend on how many episodes one vmapped rollout
    simulates with it (its batch size; not which ones, their order or their lengths). Alone, in a batch
    of two and of three, one episode's joint angles were up to 4·10⁻⁶ rad apart and its frames differed
    in a few hundred pixels, and since the cache keeps whichever was simulated first, a report's numbers
    depended on which reports had filled the cache before it (README, "On one machine"). One rollout
    each makes an episode the same bits however it is asked for, and on a few cores it is also faster:
    a batch is padded to its longest episode (padded frames are not stepped but still scanned), and
    Table 3's six episodes took 115 s one at a time against 159 s as one batch on a 2-core CPU.

    In a batch, episodes of different lengths are padded to the longest with a ``valid`` mask and cut
    back to their own length afterwards.
    """
    specs = list(specs)
    if not specs:
        raise InputError("no episodes to simulate")
    clean = [s.clean() for s in specs]
    found: dict[str, Episode] = {}
    if cache:
        for s in clean:
            path = cache_path(s)
            if path.is_file() and s.key() not in found:
                try:
                    found[s.key()] = load_episode(path)
                except InputError:
                    path.unlink(missing_ok=True)  # a corrupt cache entry is rebuilt
    todo = list({s.key(): s for s in clean if s.key() not in found}.values())
    if todo:
        if batch is None:
            import jax

            batch = jax.default_backend() != "cpu"
        for group in [todo] if batch else [[s] for s in todo]:
            for s, ep in zip(group, _simulate_clean(group, progress=progress)):
                found[s.key()] = ep
                if cache:
                    save_episode(ep, cache_path(s))
    return [_with_noise(found[c.key()], s) for c, s in zip(clean, specs)]


def simulate_at_rate(spec: EpisodeSpec, fps: float, *, cache: bool = True,
                     progress: bool = False) -> Episode:
    """The episode of ``spec`` as a camera at ``fps`` frames per second records it (sensor noise per
    recorded frame), for the segmenter's held-out frame rates (results/frame_rates.md).

    The dataset itself is 30 fps from MJX (:func:`simulate`). Here MuJoCo's C engine steps the same servo
    targets at the physics rate and the state is sampled every ``1 / fps`` s, so ``fps`` must divide the
    physics rate (300 Hz: 15, 20, 50, 60, 100, 150, ...). At 30 fps its frames are those of MJX to 0.004–
    0.055 grey levels on average (of 255). Ground truth: :meth:`Schedule.frame_bounds` at ``fps``.
    Cached (clean) beside the MJX episodes.
    """
    from selfimitate_jax.sim.model import load_model, settled_state
    from selfimitate_jax.sim.render import render_frames
    from selfimitate_jax.sim.rollout import rollout_c

    model = load_model()
    per = 1.0 / (float(fps) * model.opt.timestep)
    if not (np.isfinite(per) and per >= 1 and abs(per - round(per)) < 1e-6):
        raise InputError(f"fps must divide the physics rate ({1 / model.opt.timestep:g} Hz), got {fps!r}")
    per = int(round(per))
    path = cache_path(spec).with_name(f"{spec.clean().key()}_{float(fps):g}fps_c.npz")
    if cache and path.is_file():
        try:
            return _with_noise(load_episode(path), spec)
        except InputError:
            path.unlink(missing_ok=True)
    sch = spec.schedule()
    n = int(math.floor(sch.duration * fps + 1e-9)) + 1
    ctrl = sch.targets(np.arange((n - 1) * per) * model.opt.timestep)
    qpos0, qvel0 = settled_state(model, act.standing_pose())
    qpos = rollout_c(model, qpos0, qvel0, ctrl, steps_per_frame=per)
    ep = make_episode(model, spec.clean(), sch, qpos, render_frames(model, qpos, progress=progress), fps)
    if cache:
        save_episode(ep, path)
    return _with_noise(ep, spec)


def _simulate_clean(specs: list[EpisodeSpec], *, progress: bool) -> list[Episode]:
    from selfimitate_jax.sim.model import load_model, settled_state
    from selfimitate_jax.sim.render import render_frames
    from selfimitate_jax.sim.rollout import rollout_batch_mjx

    model = load_model()
    schedules = [s.schedule() for s in specs]
    qpos0, qvel0 = settled_state(model, act.standing_pose())
    lengths = [sch.num_frames for sch in schedules]
    longest = max(lengths)
    ctrl = np.empty((len(specs), longest - 1, STEPS_PER_FRAME, model.nu))
    valid = np.zeros((len(specs), longest - 1), dtype=bool)
    for b, sch in enumerate(schedules):
        rows = act.control_targets(sch, model.opt.timestep, STEPS_PER_FRAME)
        rows = rows.reshape(sch.num_frames - 1, STEPS_PER_FRAME, model.nu)
        ctrl[b, : len(rows)] = rows
        ctrl[b, len(rows):] = rows[-1]
        valid[b, : len(rows)] = True
    qpos = rollout_batch_mjx(model, qpos0, qvel0, ctrl, valid, progress=progress)
    episodes = []
    for b, (spec, sch) in enumerate(zip(specs, schedules)):
        q = qpos[b, : sch.num_frames]
        if not np.isfinite(q).all():
            raise RuntimeError(f"MJX produced {np.count_nonzero(~np.isfinite(q))} non-finite qpos values")
        frames = render_frames(model, q, progress=progress)
        episodes.append(make_episode(model, spec, sch, q, frames))
    return episodes


def torso_pose(model, qpos_seq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(height, tilt)`` of the demonstrator's torso for each qpos row (m, rad)."""
    import mujoco

    idx = Indices(model)
    data = mujoco.MjData(model)
    height = np.empty(len(qpos_seq))
    tilt = np.empty(len(qpos_seq))
    for t, q in enumerate(qpos_seq):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        height[t] = data.xpos[idx.torso, 2]
        tilt[t] = math.acos(float(np.clip(data.xmat[idx.torso, 8], -1.0, 1.0)))
    return height, tilt


def make_episode(model, spec: EpisodeSpec, schedule: act.Schedule, qpos: np.ndarray,
                 frames: np.ndarray, fps: float = FPS) -> Episode:
    """Assemble an :class:`Episode` from a rollout's qpos and its rendered frames (``fps`` apart)."""
    idx = Indices(model)
    times = np.arange(len(qpos)) / fps
    starts, ends = schedule.frame_bounds(fps)
    height, tilt = torso_pose(model, qpos)
    return Episode(
        frames=frames, joints=qpos[:, idx.qpos].astype(np.float32), labels=schedule.labels,
        starts=starts, ends=ends, fps=float(fps), spec=spec.clean(),
        commanded=schedule.targets(times).astype(np.float32), moving=schedule.moving(times),
        qpos=qpos.astype(np.float32), torso_height=height.astype(np.float32),
        torso_tilt=tilt.astype(np.float32),
    )
