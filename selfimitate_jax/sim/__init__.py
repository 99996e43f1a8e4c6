"""DARwIn-OP demonstrations (paper §5, Table 3) simulated in MJX and seen by the observer's camera.

Public API::

    from selfimitate_jax.sim import ACTION_LABELS, JOINT_NAMES, EpisodeSpec, simulate
    ep = simulate(EpisodeSpec(ACTION_LABELS, 1.0, "fixed"))   # cached after the first call
    ep.frames   # (T, 120, 160) uint8     ep.joints  # (T, 20) float32 rad
    ep.labels, ep.starts, ep.ends, ep.fps

The pieces, for batched / at-scale work: :func:`load_model`, :func:`build_schedule` and
:func:`control_targets` (servo targets at the physics rate, shared by the MJX and C paths),
:func:`rollout` (pure MJX ``lax.scan``), :func:`rollout_c` (MuJoCo C), :func:`render_frames`
(with :func:`place_observer` for another camera pose).
Importing this package does no JAX work and no file I/O; it only picks MuJoCo's headless GL backend
(``MUJOCO_GL``, read when mujoco is first imported) unless the user already chose one.
"""

from selfimitate_jax.sim._gl import choose_gl_backend

choose_gl_backend()

from selfimitate_jax.sim.actions import (
    ACTION_LABELS,
    DESCRIPTIONS,
    FIXED_PAUSE,
    GROUPS,
    LEAD_IN,
    PAIRS,
    SPEEDS,
    TAIL,
    Schedule,
    build_schedule,
    control_targets,
    library,
    shuffled_units,
    standing_pose,
)
from selfimitate_jax.sim.episode import (
    Episode,
    EpisodeSpec,
    cache_path,
    load_episode,
    save_episode,
    simulate,
    simulate_at_rate,
    simulate_batch,
    torso_pose,
)
from selfimitate_jax.sim.model import (
    FPS,
    JOINT_NAMES,
    STEPS_PER_FRAME,
    Indices,
    load_model,
    place_observer,
    settled_state,
)
from selfimitate_jax.sim.render import add_sensor_noise, render_frames
from selfimitate_jax.sim.rollout import rollout, rollout_batch_mjx, rollout_c, rollout_chunk

__all__ = [
    "ACTION_LABELS", "DESCRIPTIONS", "FIXED_PAUSE", "FPS", "GROUPS", "JOINT_NAMES", "LEAD_IN", "PAIRS",
    "SPEEDS", "STEPS_PER_FRAME", "TAIL", "Episode", "EpisodeSpec", "Indices", "Schedule",
    "add_sensor_noise", "build_schedule", "cache_path", "control_targets", "library", "load_episode",
    "load_model", "place_observer", "render_frames", "rollout", "rollout_batch_mjx", "rollout_c",
    "rollout_chunk", "save_episode", "settled_state", "shuffled_units", "simulate", "simulate_at_rate",
    "simulate_batch", "standing_pose", "torso_pose",
]
