"""Imitation: the observer performs what it learned (the seed's Fig. 11, with the loop closed).

After watching (Inc-KSFA segments) and learning (TGAR-HMM library), the observer robot executes each
learned primitive in MJX from its model alone, and the result is measured against the demonstration.

Which model (:func:`recognise_action`). As the paper's robot does, the observer is shown the action,
recognises it with its library and performs the recognised model: each demonstration of the action is
scored against every learned model with the library's own rule (``library.score_segments``, per-frame
log-likelihood), votes for its best model, and the model with the most votes (ties: the higher mean
score) generates the imitation. An action whose segments were merged into another action's model is
recognised as that model and performs it; its error against its own demonstrations shows the merge.
The majority label of each model's learned segments (:func:`match_models`, ground truth, evaluation
only) is reported beside it.

Generation (:func:`generate_targets`). The default is the model's *most likely state chain with expected
durations*, the motion of Fig. 11: the chain :func:`selfimitate_jax.hmm.generate` follows (start at
``argmax π``, move to the most likely next state, stop at a state with no way out or one already visited),
each state's mean reached at the middle of its stay and the means joined linearly, read at the 30 Hz frame
times. The stay of each state is its *expected occupancy* ``n_j / V_j`` — the frames its node won, per
learned segment that visited it (:func:`occupancy`) — not the geometric ``1 / (1 − a_ii)`` that
:func:`hmm.generate` uses: the state in which the training segments end is never left in the data, so
Baum–Welch drives its ``a_ii`` to ≈ 1 (measured: a 6-frame stay estimated as 256 frames, the motion
followed by 8 s of stillness). The chain's total is then, for a model learned from whole
demonstrations, the mean segment length it learned. ``occupancy=None`` gives the pure
``1 / (1 − a_ii)`` stays; ``method="sample"`` draws a state path from ``π`` and ``A`` instead
(:func:`hmm.generate` with a key: one state per frame, emitting its mean) over the same number of frames.

Actuators. The learned observations are the demonstrator's 20 joint angles in servo-ID order
(``sim.JOINT_NAMES``), which is also the actuator order of ``assets/darwin_op.xml``; targets are clipped to
the actuators' control ranges. Self-imitation (the demonstrator's own joints were learned) replays them as
they are; imitating a partner facing you (``mirror=True``) maps them through :func:`mirror_map`: right and
left joints swap and each joint's sign is taken from the MJCF's joint axes, so that the observer performs
the demonstrator's motion reflected across its sagittal plane (a right-arm raise becomes a left-arm raise).

Physics. Targets at the frame rate are interpolated linearly to the 300 Hz physics steps and held for
``cfg.tail_frames`` after the end; the robot starts standing in the settled rest pose
(:func:`selfimitate_jax.sim.model.settled_state`), moves to the motion's first pose during an unscored
lead-in (``cfg.lead_in_frames``), performs the motion, and is rolled out by the sim's MJX
:func:`selfimitate_jax.sim.rollout.rollout_chunk` (``lax.scan``), ``vmap``-ped over a batch of (library,
action) motions. The imitating robot is the scene's free-base DARwIn-OP (same MJCF, floor and solver options as
the demonstrator; the frozen copy in the scene only carries the camera and never touches it).

Scoring (:func:`score`). Time normalisation is by *resampling*: the imitation's measured joints over its
commanded window and the demonstration's recorded joints over its true first..last frame are each
resampled linearly to ``cfg.num_samples`` points; ``joint_mse`` is the mean over samples and the 20 joints
of the squared difference (rad²). Hand (end of the forearm) and foot (centre of the sole) positions come
from forward kinematics of the joint angles in the torso frame; the error is the mean Euclidean distance
over samples and both hands (feet), in cm. In the mirror case the reference joints are the mirrored
demonstration and the reference positions are the demonstration's reflected across the sagittal plane with
right and left exchanged (an independent check of the mapping). ``upright``: over the whole rollout the
torso never tilts more than :data:`MAX_TILT_DEG` from vertical and never drops below
:data:`MIN_HEIGHT_FRACTION` of its starting height.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from selfimitate_jax.errors import InputError

if TYPE_CHECKING:
    from jax import Array

__all__ = [
    "ImitateConfig", "MirrorMap", "mirror_map", "mirror_joints", "reflect_points", "Generated",
    "chain_durations", "generate_targets", "generate_batch", "occupancy", "resample", "normalised_mse",
    "physics_controls", "body_points", "POINT_NAMES", "upright_stats", "is_upright", "MAX_TILT_DEG",
    "MIN_HEIGHT_FRACTION",
    "match_models", "recognise_action", "Recognition", "simulate_imitations", "ImitationRollout", "score",
    "ActionScore",
]

METHODS = ("expected", "sample")
#: The observer counts as fallen if its torso tilts more than this from vertical (the demonstrator's bow
#: tilts it 46°; lying on the floor is 90°).
MAX_TILT_DEG = 60.0
#: ... or its torso drops below this fraction of its starting height (the demonstrator's squat keeps 0.79).
MIN_HEIGHT_FRACTION = 0.5
#: Points scored, in the torso frame: forearm ends and sole centres.
POINT_NAMES = ("handR", "handL", "footR", "footL")


@dataclasses.dataclass(frozen=True)
class ImitateConfig:
    """Static settings of imitation.

    Attributes:
      max_frames: padded length of a generated motion (30 Hz frames); a model whose expected duration is
        longer is cut there and the cut is reported (``ImitationRollout.truncated``).
      num_samples: points of the time normalisation (resampling) used for every error.
      tail_frames: frames the last target is held after the motion (servos settle; upright is judged over
        them too).
      lead_in_frames: the observer starts standing (the rest pose every episode starts from) and first
        moves to the motion's first pose along a raised cosine over two thirds of these frames, then
        holds it for the rest (a "lower" or "up" action starts from a raised or bowed pose, which the robot
        cannot be placed in with its torso level: a bow so placed topples). Not scored, but judged for
        upright.
      method: ``"expected"`` (most likely chain, expected durations) or ``"sample"``.
    """

    max_frames: int = 240
    num_samples: int = 64
    tail_frames: int = 15
    lead_in_frames: int = 45
    method: str = "expected"

    def __post_init__(self):
        for name in ("max_frames", "num_samples"):
            if int(getattr(self, name)) < 2:
                raise InputError(f"imitate {name} must be >= 2, got {getattr(self, name)}")
        if int(self.tail_frames) < 0:
            raise InputError(f"imitate tail_frames must be >= 0, got {self.tail_frames}")
        if int(self.lead_in_frames) < 0:
            raise InputError(f"imitate lead_in_frames must be >= 0, got {self.lead_in_frames}")
        if self.method not in METHODS:
            raise InputError(f"unknown generation method {self.method!r}; valid: {', '.join(METHODS)}")


# ------------------------------------------------------------------------------------------ mirror map

class MirrorMap(NamedTuple):
    """``q_mirrored[..., j] = sign[j] * q[..., perm[j]]``."""

    perm: np.ndarray   # (20,) int: source joint of each observer joint
    sign: np.ndarray   # (20,) float: ±1


def _partner(name: str, names) -> str:
    if name.endswith("R") and name[:-1] + "L" in names:
        return name[:-1] + "L"
    if name.endswith("L") and name[:-1] + "R" in names:
        return name[:-1] + "R"
    return name


def mirror_map(model=None) -> MirrorMap:
    """The left/right mirror of the 20 joints, derived from the model's joint axes.

    Reflecting a motion across the sagittal plane ``S = diag(1, −1, 1)`` turns a rotation by θ about the
    world axis ``a`` into a rotation by θ about ``−S a`` (``S R(a, θ) S = R(det(S)·S a, θ)``). So joint
    ``j`` (axis ``a_j``) mirrors onto its partner ``p`` (same name, R ↔ L; the neck and head are their own
    partners) with sign ``⟨a_p, −S a_j⟩``, which must be ±1 with the joints' anchors reflected onto each
    other; anything else is an asymmetric model and raises. Axes are read at the all-zero pose.

    Args:
      model: a compiled scene holding the demonstrator (``sim.model.load_model()``, the default).
    """
    import mujoco

    from selfimitate_jax.sim.model import Indices, JOINT_NAMES, load_model

    model = load_model() if model is None else model
    data = mujoco.MjData(model)
    idx = Indices(model)
    data.qpos[:] = model.qpos0
    data.qpos[idx.qpos] = 0.0
    mujoco.mj_kinematics(model, data)
    # Anchors relative to the torso, so the base's placement does not matter.
    torso = data.xpos[idx.torso]
    axes = data.xaxis[idx.joint_ids]
    anchors = data.xanchor[idx.joint_ids] - torso
    reflect = np.array([1.0, -1.0, 1.0])
    names = list(JOINT_NAMES)
    perm = np.array([names.index(_partner(n, names)) for n in names])
    sign = np.empty(len(names))
    for j, p in enumerate(perm):
        s = float(axes[p] @ (-reflect * axes[j]))
        if abs(abs(s) - 1.0) > 1e-6 or np.max(np.abs(anchors[p] - reflect * anchors[j])) > 1e-6:
            raise InputError(f"the model is not left/right symmetric at joints {names[j]} / {names[p]} "
                             f"(axis dot {s:.4f}); cannot mirror")
        sign[j] = round(s)
    return MirrorMap(perm, sign)


def mirror_joints(q, mirror: MirrorMap):
    """Joint rows ``(..., 20)`` mirrored (NumPy in, NumPy out; JAX in, JAX out)."""
    if isinstance(q, np.ndarray):
        return q[..., mirror.perm] * mirror.sign.astype(q.dtype)
    import jax.numpy as jnp

    sign = jnp.asarray(mirror.sign, q.dtype).reshape((1,) * (q.ndim - 1) + (-1,))
    return q[..., mirror.perm] * sign


_POINT_SWAP = [POINT_NAMES.index(_partner(n, POINT_NAMES)) for n in POINT_NAMES]


def reflect_points(points: np.ndarray) -> np.ndarray:
    """Points ``(..., 4, 3)`` in POINT_NAMES order reflected across the sagittal plane (y → −y) with
    right and left exchanged: what the mirror of a motion must do with its hands and feet."""
    points = np.asarray(points)
    return points[..., _POINT_SWAP, :] * np.array([1.0, -1.0, 1.0])


# ------------------------------------------------------------------------------------------ generation

class Generated(NamedTuple):
    """A generated motion (leading batch axes allowed)."""

    targets: Array   # (max_frames, D) f32: frame k of the motion; padding holds the last valid frame
    valid: Array     # (max_frames,) bool
    duration: Array  # () f32: the chain's expected duration in frames (before any cut)
    chain_states: Array  # () int32: states the motion passes: on the most likely chain ("expected"), or
    #                      distinct states of the sampled path's frames ("sample")


def chain_durations(hmm, occupancy=None):
    """The most likely chain of a model and the expected stay of each state on it.

    The chain is :func:`hmm.generate`'s (start at ``argmax π``, go to the most likely other state, stop at
    a state with no way out or one already visited). Stays: with ``occupancy`` (K,) — the frames each
    state's node won per learned segment that visited it, ``n_j / V_j`` — those; without, the geometric
    expectation ``1 / (1 − a_ii)`` of the self-transitions.

    Returns:
      ``(states (K,) int32, −1 past the end; stays (K,) f32, 0 past the end)``.
    """
    import jax.numpy as jnp

    from selfimitate_jax import hmm as hmm_lib

    states, durs = hmm_lib._greedy_chain(hmm)
    ok = states >= 0
    if occupancy is not None:
        durs = jnp.where(ok, jnp.asarray(occupancy, jnp.float32)[jnp.maximum(states, 0)], 0.0)
    return states, jnp.where(ok, durs, 0.0).astype(jnp.float32)


def generate_targets(cfg: ImitateConfig, hmm, occupancy=None, key=None) -> Generated:
    """One learned model → a joint-target motion at the frame rate.

    ``method="expected"``: the chain of :func:`chain_durations`, each state's mean reached at the middle of
    its expected stay, joined linearly (as :func:`hmm.generate` does), read at the frame times ``k + ½``
    (``k = 0 … round(Σ stays) − 1``). ``method="sample"``: :func:`hmm.generate` with ``key`` (a state path
    drawn from ``π`` and ``A``, one state per frame, emitting its mean) over the same number of frames.

    Args:
      cfg: static settings.
      hmm: a :class:`selfimitate_jax.hmm.HMM` (one library slot, ``library.model_hmm``).
      occupancy: ``(K,)`` expected stay of each state (:func:`occupancy`: node counts divided by the
        learned segments that visited the node); default: the self-transition estimate.
      key: PRNG key, needed by ``method="sample"``.
    """
    import jax.numpy as jnp

    from selfimitate_jax import hmm as hmm_lib

    states, durs = chain_durations(hmm, occupancy)
    ok = states >= 0
    ends = jnp.cumsum(durs)
    total = ends[-1]
    num = jnp.clip(jnp.round(total), 1, cfg.max_frames).astype(jnp.int32)
    frames = jnp.arange(cfg.max_frames)
    valid = frames < num
    if cfg.method == "sample":
        if key is None:
            raise InputError("generation method 'sample' needs a PRNG key")
        path = hmm_lib.sample_states(hmm, cfg.max_frames, key)[jnp.minimum(frames, num - 1)]
        passed = jnp.zeros(states.shape, jnp.int32).at[path].max(1)  # the frames' states (the last held)
        return Generated(hmm.means[path].astype(jnp.float32), valid, total, jnp.sum(passed))
    mids = ends - 0.5 * durs
    # Knots of the states past the chain's end are pushed beyond it (never bracketing a frame).
    knots = jnp.where(ok, mids, total + 1.0 + jnp.arange(states.shape[0], dtype=jnp.float32))
    pts = hmm.means[jnp.maximum(states, 0)]
    n_ok = jnp.sum(ok.astype(jnp.int32))
    t = jnp.minimum(frames, num - 1).astype(jnp.float32) + 0.5
    hi = jnp.clip(jnp.searchsorted(knots, t), 1, jnp.maximum(n_ok - 1, 1))
    lo = hi - 1
    w = jnp.clip((t - knots[lo]) / jnp.maximum(knots[hi] - knots[lo], 1e-6), 0.0, 1.0)
    w = jnp.where(n_ok > 1, w, 0.0)[:, None]
    return Generated(((1.0 - w) * pts[lo] + w * pts[hi]).astype(jnp.float32), valid, total, n_ok)


def generate_batch(cfg: ImitateConfig, hmms, occupancy=None, key=None) -> Generated:
    """:func:`generate_targets` ``vmap``-ped over the leading axes of a batched HMM (e.g. libraries ×
    actions) and its ``occupancy``; jitted with ``cfg`` static."""
    import jax
    import jax.numpy as jnp

    lead = hmms.log_pi.shape[:-1]
    flat = jax.tree.map(lambda a: a.reshape((-1,) + a.shape[len(lead):]), hmms)
    n = flat.log_pi.shape[0]
    occ = None if occupancy is None else jnp.asarray(occupancy, jnp.float32).reshape(n, -1)
    if cfg.method == "sample" and key is None:
        raise InputError("generation method 'sample' needs a PRNG key")
    keys = jax.random.split(key, n) if cfg.method == "sample" else None
    out = _gen_program(cfg, occ is not None, keys is not None)(flat, occ, keys)
    return jax.tree.map(lambda a: a.reshape(lead + a.shape[1:]), out)


_GEN_CACHE: dict = {}


def _gen_program(cfg: ImitateConfig, with_occupancy: bool, keyed: bool):
    import jax

    k = (cfg, with_occupancy, keyed)
    if k not in _GEN_CACHE:
        axes = (0, 0 if with_occupancy else None, 0 if keyed else None)
        _GEN_CACHE[k] = jax.jit(jax.vmap(lambda h, o, kk: generate_targets(cfg, h, o, kk), in_axes=axes))
    return _GEN_CACHE[k]


def occupancy(state, models) -> Array:
    """``(M, K)`` expected stay of each node of library models ``models``: the frames its node won per
    learned segment that *visited* it, ``n_j / V_j`` (``LibraryState.visits``).

    A model learned from whole demonstrations (every segment visits every node) gets ``n_j / N_p``,
    the mean frames per learned segment. A model learned from fragments (a kick segmented into its
    weight shift, lift, …) has nodes that only some segments visit: dividing by all ``N_p`` would give
    them a fraction of a frame, and its chain would play a 120-frame kick in 10 frames (the observer
    fell, held-out episodes at ρ 0.85)."""
    import jax.numpy as jnp

    models = jnp.asarray(models, jnp.int32)
    counts = state.tgarm.counts[models]
    visits = jnp.maximum(state.visits[models], 1).astype(jnp.float32)
    return counts / visits


def clip_to_actuators(targets: np.ndarray, model) -> np.ndarray:
    """Targets clipped to the actuators' control ranges (the 20 actuators are in servo-ID order)."""
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    return np.clip(targets, lo, hi)


# ------------------------------------------------------------------------------------------ time normalisation

def resample(x, num_valid, num_samples: int):
    """Time normalisation by resampling: the first ``num_valid`` rows of ``x`` (L, D) read at
    ``num_samples`` equally spaced times from the first to the last valid row (linear interpolation).

    Works on NumPy or JAX inputs (JAX: traced ``num_valid`` is fine, so it ``vmap``-s).
    """
    import jax.numpy as jnp

    x = jnp.asarray(x)
    n = jnp.maximum(jnp.asarray(num_valid, jnp.int32), 1)
    # Integer arithmetic for the sample positions i·(n − 1)/(num − 1): the row index is exact and only
    # the fraction within a row is rounded (float32 times of long motions would be off by ~1e-5 rows).
    span = jnp.arange(num_samples, dtype=jnp.int32) * (n - 1)
    lo = span // (num_samples - 1)
    frac = (span % (num_samples - 1)).astype(jnp.float32) / float(num_samples - 1)
    hi = jnp.minimum(lo + 1, n - 1)
    w = frac.reshape((num_samples,) + (1,) * (x.ndim - 1)).astype(x.dtype)
    return (1.0 - w) * x[lo] + w * x[hi]


def normalised_mse(a, n_a, b, n_b, num_samples: int):
    """Mean squared difference of two trajectories after resampling both to ``num_samples`` points."""
    import jax.numpy as jnp

    ra = resample(a, n_a, num_samples)
    rb = resample(b, n_b, num_samples)
    return jnp.mean((ra - rb) ** 2)


# ------------------------------------------------------------------------------------------ physics

def physics_controls(targets: np.ndarray, num_valid: np.ndarray, steps_per_frame: int,
                     tail_frames: int, num_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Frame-rate targets → servo targets at the physics rate for :func:`sim.rollout.rollout`.

    Args:
      targets: ``(B, L, nu)`` motions (frame k of the motion is commanded at frame time k).
      num_valid: ``(B,)`` frames of each motion.
      steps_per_frame: physics steps per frame.
      tail_frames: frames the last target is held after the motion.
      num_frames: ``T`` frames of the rollout (≥ max(num_valid) + tail_frames).

    Returns:
      ``(ctrl (B, T − 1, steps_per_frame, nu), valid (B, T − 1) bool)``: step ``i`` of frame ``k``
      commands ``q_k + (i / steps)(q_{k+1} − q_k)``; after the motion the last target is held; rows past
      ``num_valid + tail_frames`` are padding (``valid`` False: the rollout holds the state).
    """
    targets = np.asarray(targets, np.float64)
    b, length, nu = targets.shape
    num_valid = np.asarray(num_valid, np.int64)
    if np.any(num_valid < 1) or np.any(num_valid > length):
        raise InputError(f"motion lengths {num_valid.tolist()} outside 1..{length}")
    need = int(num_valid.max()) + tail_frames
    if num_frames < need:
        raise InputError(f"rollout of {num_frames} frames is shorter than the longest motion plus tail "
                         f"({need})")
    k = np.arange(num_frames)
    rows = np.minimum(k[None, :], num_valid[:, None] - 1)                     # (B, T)
    q = np.take_along_axis(targets, rows[..., None], axis=1)                 # (B, T, nu)
    frac = np.arange(steps_per_frame) / steps_per_frame
    ctrl = q[:, :-1, None, :] + frac[None, None, :, None] * (q[:, 1:, None, :] - q[:, :-1, None, :])
    valid = k[None, :-1] < (num_valid[:, None] - 1 + tail_frames)
    return ctrl, valid


class ImitationRollout(NamedTuple):
    qpos: np.ndarray        # (B, T, nq) f64: the observer's state at each frame (lead-in first)
    start: int              # frame of qpos at which the motion starts (after the lead-in)
    targets: np.ndarray     # (B, L, 20) f64: the commanded motion (clipped, mirrored if asked)
    num_valid: np.ndarray   # (B,) int: frames of each motion
    num_frames: np.ndarray  # (B,) int: frames simulated (motion + tail)
    truncated: np.ndarray   # (B,) bool: the model's expected duration exceeded cfg.max_frames


_ROLLOUT: dict = {}
#: Rollout batches are padded to a multiple of this (one compiled program for many batch sizes).
BATCH_MULTIPLE = 32


def _chunk_program():
    """``jit(vmap(sim.rollout.rollout_chunk))`` over start states, controls and masks (model shared):
    the program the sim's batched episodes use, so one compile serves any motion length."""
    if "fn" not in _ROLLOUT:
        import jax

        from selfimitate_jax.sim.rollout import rollout_chunk

        _ROLLOUT["fn"] = jax.jit(jax.vmap(rollout_chunk, in_axes=(None, 0, 0, 0)))
    return _ROLLOUT["fn"]


def simulate_imitations(cfg: ImitateConfig, targets: np.ndarray, valid: np.ndarray,
                        durations: np.ndarray | None = None, *, mirror: MirrorMap | None = None,
                        model=None, show_progress: bool = False) -> ImitationRollout:
    """The observer executes a batch of generated motions in MJX (one ``vmap``-ped ``lax.scan``).

    Args:
      targets: ``(B, L, 20)`` generated joint motions (from :func:`generate_batch`, flattened).
      valid: ``(B, L)`` bool.
      durations: ``(B,)`` uncut expected durations (frames), to report truncation.
      mirror: map the motions through a :class:`MirrorMap` first (imitating a partner facing you).
      model: the scene (default ``sim.model.load_model()``).
      show_progress: a progress bar over the rollout's chunks of frames.
    """
    import jax
    import jax.numpy as jnp

    from selfimitate_jax.io import progress
    from selfimitate_jax.runtime import mjx_scope
    from selfimitate_jax.sim.model import STEPS_PER_FRAME, load_model, settled_state
    from selfimitate_jax.sim.rollout import CHUNK_FRAMES, mjx_pieces

    model = load_model() if model is None else model
    targets = np.asarray(targets, np.float64)
    valid = np.asarray(valid, bool)
    if targets.ndim != 3 or targets.shape[-1] != model.nu or valid.shape != targets.shape[:2]:
        raise InputError(f"targets {targets.shape} / valid {valid.shape} do not match (B, L, {model.nu})")
    if not np.all(np.isfinite(targets)):
        raise InputError(f"{int(np.sum(~np.isfinite(targets)))} generated targets are not finite")
    if mirror is not None:
        targets = mirror_joints(targets, mirror)
    targets = clip_to_actuators(targets, model)
    num_valid = valid.sum(axis=1).astype(np.int64)
    # Lead-in: from the rest pose to each motion's first pose (raised cosine), then held.
    lead = int(cfg.lead_in_frames)
    rest = np.zeros(targets.shape[-1])
    move = max(int(round(2 * lead / 3)), 1) if lead else 0
    s_in = 0.5 - 0.5 * np.cos(np.pi * np.minimum(np.arange(lead) / move, 1.0)) if lead else np.zeros(0)
    lead_in = rest + s_in[None, :, None] * (targets[:, :1] - rest)                   # (B, lead, nu)
    targets_all = np.concatenate([lead_in, targets], axis=1)
    need = lead + int(num_valid.max()) + cfg.tail_frames
    total = int(math.ceil(need / CHUNK_FRAMES) * CHUNK_FRAMES) + 1
    ctrl, ctrl_valid = physics_controls(targets_all, num_valid + lead, STEPS_PER_FRAME, cfg.tail_frames,
                                        total)

    batch = targets.shape[0]
    settled = settled_state(model, rest)
    starts = [settled] * batch
    # Pad the batch to a multiple of BATCH_MULTIPLE (repeating the last motion, dropped afterwards): one
    # compiled program (minutes on a CPU) serves every batch size.
    padded = int(math.ceil(batch / BATCH_MULTIPLE) * BATCH_MULTIPLE)
    rows = np.minimum(np.arange(padded), batch - 1)
    ctrl, ctrl_valid = ctrl[rows], ctrl_valid[rows]
    chunks = range(0, ctrl.shape[1], CHUNK_FRAMES)
    groups = []
    with mjx_scope():
        mjx_model = None
        datas = []
        for qpos0, qvel0 in starts:
            m, d = mjx_pieces(model, qpos0, qvel0)
            mjx_model = m if mjx_model is None else mjx_model
            datas.append(d)
        step = _chunk_program()
        # Groups of BATCH_MULTIPLE motions, one after the other through the same compiled program: one
        # program of a few hundred motions at once hung in XLA:CPU's runtime here (every thread waiting).
        for g0 in range(0, padded, BATCH_MULTIPLE):
            sel = rows[g0:g0 + BATCH_MULTIPLE]
            data = jax.tree.map(lambda *xs, sel=sel: jnp.stack([xs[r] for r in sel]), *datas)
            out = [np.stack([starts[r][0] for r in sel])[:, None]]
            for start in progress(chunks, desc=f"imitate mjx {g0 + len(sel)}/{padded}", unit="chunk",
                                  enabled=show_progress):
                sl = slice(start, start + CHUNK_FRAMES)
                data, q = step(mjx_model, data, jnp.asarray(ctrl[g0:g0 + len(sel), sl], jnp.float32),
                               jnp.asarray(ctrl_valid[g0:g0 + len(sel), sl]))
                out.append(np.asarray(q, np.float64))
            groups.append(np.concatenate(out, axis=1))
    qpos = np.concatenate(groups, axis=0)[:batch]
    if not np.all(np.isfinite(qpos)):
        raise RuntimeError(f"MJX produced {int(np.sum(~np.isfinite(qpos)))} non-finite qpos values")
    dur = np.zeros(len(num_valid)) if durations is None else np.asarray(durations, np.float64)
    return ImitationRollout(qpos, lead, targets, num_valid, num_valid + cfg.tail_frames,
                            np.round(dur) > valid.shape[1])


# ------------------------------------------------------------------------------------------ measuring

def _point_ids(model):
    """(forearm geoms r/l, sole geoms r/l) of the demonstrator slot of the scene."""
    from selfimitate_jax.sim.model import DEMO_PREFIX

    return (model.geom(_forearm_geom(model, DEMO_PREFIX + "lower_arm_r")).id,
            model.geom(_forearm_geom(model, DEMO_PREFIX + "lower_arm_l")).id,
            model.geom(DEMO_PREFIX + "sole_r").id, model.geom(DEMO_PREFIX + "sole_l").id)


def _forearm_geom(model, body_name: str) -> int:
    body = model.body(body_name).id
    ids = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body]
    if len(ids) != 1:
        raise InputError(f"expected one geom on {body_name}, found {len(ids)}")
    return ids[0]


def body_points(model, joints: np.ndarray) -> np.ndarray:
    """Hand and foot positions ``(T, 4, 3)`` (m, POINT_NAMES order) in the torso frame, by forward
    kinematics of joint rows ``(T, 20)``. A hand is the far end of the forearm capsule (the end farther
    from the elbow), a foot the centre of the sole."""
    import mujoco

    from selfimitate_jax.sim.model import Indices

    joints = np.asarray(joints, np.float64)
    idx = Indices(model)
    data = mujoco.MjData(model)
    hr, hl, fr, fl = _point_ids(model)
    out = np.empty((len(joints), 4, 3))
    qpos = model.qpos0.copy()
    for t, q in enumerate(joints):
        qpos[idx.qpos] = q
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        rot = data.xmat[idx.torso].reshape(3, 3)
        origin = data.xpos[idx.torso]
        pts = []
        for g in (hr, hl):
            axis = data.geom_xmat[g].reshape(3, 3)[:, 2] * model.geom_size[g, 1]
            elbow = data.xpos[model.geom_bodyid[g]]
            ends = data.geom_xpos[g][None] + np.stack([axis, -axis])
            pts.append(ends[np.argmax(np.linalg.norm(ends - elbow, axis=1))])
        pts += [data.geom_xpos[fr], data.geom_xpos[fl]]
        out[t] = (np.stack(pts) - origin) @ rot
    return out


def upright_stats(model, qpos: np.ndarray, num_frames: int) -> tuple[float, float]:
    """``(max torso tilt from vertical in degrees, min torso height / starting height)`` over the first
    ``num_frames`` rows of a rollout ``(T, nq)`` (the sim's :func:`torso_pose`)."""
    from selfimitate_jax.sim.episode import torso_pose

    height, tilt = torso_pose(model, np.asarray(qpos, np.float64)[:num_frames])
    return float(np.degrees(tilt.max())), float(height.min() / height[0])


def is_upright(max_tilt_deg, min_height_fraction):
    """The observer stayed upright: its torso never tilted more than :data:`MAX_TILT_DEG` nor dropped below
    :data:`MIN_HEIGHT_FRACTION` of its starting height (:func:`upright_stats`' two numbers; arrays too)."""
    return (np.asarray(max_tilt_deg) <= MAX_TILT_DEG) & (np.asarray(min_height_fraction) >= MIN_HEIGHT_FRACTION)


class ActionScore(NamedTuple):
    joint_mse: float          # rad², imitation (measured joints) vs demonstration, after resampling
    target_mse: float         # rad², generated targets vs demonstration (model error alone)
    hand_error_cm: float
    foot_error_cm: float
    max_tilt_deg: float
    min_height_fraction: float
    upright: bool


def score(cfg: ImitateConfig, model, qpos: np.ndarray, num_valid: int, num_frames: int,
          targets: np.ndarray, demos: list[np.ndarray], *, mirror: MirrorMap | None = None,
          demo_points: list[np.ndarray] | None = None, start: int = 0) -> ActionScore:
    """Measure one imitation against the demonstrations of its action (mean over demonstrations).

    Args:
      qpos: ``(T, nq)`` the observer's rollout; rows ``start … start + num_valid − 1`` are the commanded
        window, the rows before it the lead-in (judged for upright with the rest).
      targets: ``(L, 20)`` the commanded motion (already mirrored when ``mirror`` is given).
      demos: each demonstration's recorded joints ``(n_i, 20)``, true first to last frame.
      mirror: score against the mirrored demonstration (joints) and reflected positions (hands, feet).
      demo_points: optional precomputed :func:`body_points` of each demo (saves forward kinematics).
    """
    from selfimitate_jax.sim.model import joints_of

    if not demos:
        raise InputError("no demonstration to score against")
    n = int(num_valid)
    imit = joints_of(qpos[start:start + n], model)
    imit_pts = np.asarray(resample(body_points(model, imit), n, cfg.num_samples))
    r_imit = np.asarray(resample(imit, n, cfg.num_samples))
    r_tgt = np.asarray(resample(np.asarray(targets)[:n], n, cfg.num_samples))
    mses, tmses, hands, feet = [], [], [], []
    for i, demo in enumerate(demos):
        demo = np.asarray(demo, np.float64)
        ref = mirror_joints(demo, mirror) if mirror is not None else demo
        r_ref = np.asarray(resample(ref, len(ref), cfg.num_samples))
        pts = body_points(model, demo) if demo_points is None else demo_points[i]
        pts = reflect_points(pts) if mirror is not None else pts
        r_pts = np.asarray(resample(pts.reshape(len(pts), -1), len(pts), cfg.num_samples)).reshape(-1, 4, 3)
        dist = np.linalg.norm(imit_pts.reshape(-1, 4, 3) - r_pts, axis=-1)       # (num_samples, 4)
        mses.append(np.mean((r_imit - r_ref) ** 2))
        tmses.append(np.mean((r_tgt - r_ref) ** 2))
        hands.append(100.0 * dist[:, :2].mean())
        feet.append(100.0 * dist[:, 2:].mean())
    tilt, height = upright_stats(model, qpos, start + num_frames)
    return ActionScore(float(np.mean(mses)), float(np.mean(tmses)), float(np.mean(hands)),
                       float(np.mean(feet)), tilt, height,
                       bool(is_upright(tilt, height)))


# ------------------------------------------------------------------------------------------ matching

class Recognition(NamedTuple):
    """Which model an action's demonstrations are recognised as (:func:`recognise_action`)."""

    model: int            # the recognised model (−1: no demonstration is explained by any model)
    votes: int            # demonstrations recognised as it
    score: float          # mean per-frame log-likelihood of all the demonstrations under it (−inf if none)
    per_demo: np.ndarray  # (n,) int: each demonstration's best model (−1: none)


def recognise_action(scores) -> Recognition:
    """The model an action is recognised as, from its demonstrations' scores against a library.

    The observer is shown the action (its demonstrations) and recognises it with the library's own rule
    (``library.score_segments``: highest per-frame log-likelihood ``log P(O | λ_m) / T``, the score a
    segment is assigned by while learning). Each demonstration votes for the model it is recognised as;
    the action is recognised as the model with the most votes, ties broken by the higher mean score of
    all the action's demonstrations under the tied models (then by the lower model index).

    Args:
      scores: ``(n, M)`` per-frame log-likelihood of each of the action's ``n`` demonstrations under each
        model slot (−inf for empty slots).

    Raises:
      InputError: ``scores`` is not a non-empty ``(n, M)`` array.
    """
    scores = np.asarray(scores, np.float64)
    if scores.ndim != 2 or scores.shape[0] < 1 or scores.shape[1] < 1:
        raise InputError(f"recognition scores must be (demonstrations, models) with at least one of each, "
                         f"got shape {scores.shape}")
    scores = np.where(np.isnan(scores), -np.inf, scores)
    finite = np.isfinite(scores)
    per_demo = np.where(finite.any(axis=1), np.argmax(scores, axis=1), -1)
    if np.all(per_demo < 0):
        return Recognition(-1, 0, -math.inf, per_demo)
    votes = np.bincount(per_demo[per_demo >= 0], minlength=scores.shape[1])
    with np.errstate(invalid="ignore"):
        mean = np.where(finite.all(axis=0), scores.mean(axis=0), -np.inf)
    tied = np.flatnonzero(votes == votes.max())
    best = int(tied[np.argmax(mean[tied])])
    return Recognition(best, int(votes[best]), float(mean[best]), per_demo)


def match_models(models: np.ndarray, labels, num_models: int | None = None) -> dict[str, int]:
    """Each learned model's ground-truth label is the majority label of the segments it learned
    (evaluation only); each label is matched to the model that learned the most of its segments among
    the models whose majority it is. Imitation does not use this (it recognises each action:
    :func:`recognise_action`); it is reported beside it as ``majority_model``. A label whose segments
    were all merged into models of other actions has no match.

    Args:
      models: ``(S,)`` the model that learned each segment (−1: not learned).
      labels: ``S`` ground-truth labels ('' for a segment that overlaps no true action).

    Returns:
      ``{label: model}`` for every label some model holds as its majority label.
    """
    models = np.asarray(models)
    labels = list(labels)
    if len(labels) != len(models):
        raise InputError(f"{len(labels)} labels for {len(models)} segments")
    counts: dict[int, dict[str, int]] = {}
    for m, lab in zip(models.tolist(), labels):
        if m < 0 or not lab:
            continue
        counts.setdefault(m, {}).setdefault(lab, 0)
        counts[m][lab] += 1
    best: dict[str, tuple[int, int]] = {}
    for m in sorted(counts):
        c = counts[m]
        lab = max(sorted(c), key=lambda k: c[k])
        if lab not in best or c[lab] > best[lab][1]:
            best[lab] = (m, c[lab])
    return {lab: m for lab, (m, _) in best.items()}
