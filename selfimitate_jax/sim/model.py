"""The mirror scene: loading the MJCF, the demonstrator's joints, and its settled standing state.

``assets/mirror_scene.xml`` attaches two copies of ``assets/darwin_op.xml``: ``demo/…`` (free base) and
``observer/…`` (torso fixed to the world). :func:`load_model` freezes the observer — its 20 joints and
actuators are removed and its head is tilted down by :data:`OBSERVER_HEAD_TILT` — so the simulated
system is the demonstrator alone (nq = 27, nv = 26, nu = 20) and the observer is a rigid tree that only
carries the camera ``observer/head_cam``.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from selfimitate_jax.errors import InputError
from selfimitate_jax.runtime import package_file

#: The 20 demonstrator joints in servo-ID order (Webots motor names): the columns of ``joints``.
JOINT_NAMES: tuple[str, ...] = (
    "ShoulderR", "ShoulderL", "ArmUpperR", "ArmUpperL", "ArmLowerR", "ArmLowerL",
    "PelvYR", "PelvYL", "PelvR", "PelvL", "LegUpperR", "LegUpperL", "LegLowerR", "LegLowerL",
    "AnkleR", "AnkleL", "FootR", "FootL", "Neck", "Head",
)
NUM_JOINTS = len(JOINT_NAMES)

#: Physics steps per 30 Hz camera frame (timestep 1/300 s in mirror_scene.xml).
FPS = 30.0
STEPS_PER_FRAME = 10

#: The observer looks down by this much (rad) so that its camera frames the whole demonstrator.
OBSERVER_HEAD_TILT = 0.15

DEMO_PREFIX = "demo/"
OBSERVER_PREFIX = "observer/"
CAMERA = "observer/head_cam"
TORSO = "demo/torso"
SOLES = ("demo/sole_r", "demo/sole_l")


def assets_dir() -> Path:
    """The MJCF folder: the checkout's ``assets/``, or its copy in an installed package."""
    return package_file("assets")


def scene_path() -> Path:
    return assets_dir() / "mirror_scene.xml"


def _require(path: Path) -> Path:
    if not path.is_file():
        raise InputError(f"missing asset {path}")
    return path


def load_spec(path: str | Path | None = None):
    """The mirror scene as an editable ``mujoco.MjSpec`` with the observer frozen."""
    import mujoco

    path = _require(Path(path) if path is not None else scene_path())
    _require(path.parent / "darwin_op.xml")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except ValueError as err:  # mujoco reports parse errors as ValueError
        raise InputError(f"cannot load {path}: {err}") from None
    for act in list(spec.actuators):
        if act.name.startswith(OBSERVER_PREFIX):
            spec.delete(act)
    for joint in list(spec.joints):
        if joint.name.startswith(OBSERVER_PREFIX):
            spec.delete(joint)
    for geom in spec.geoms:
        if geom.name.startswith(OBSERVER_PREFIX) or _in_observer(geom):
            geom.contype, geom.conaffinity = 0, 0  # a static tree: nothing to collide
    half = OBSERVER_HEAD_TILT / 2.0  # the Head joint's axis is +y; + looks down
    spec.body(OBSERVER_PREFIX + "head").quat = [math.cos(half), 0.0, math.sin(half), 0.0]
    return spec


def _in_observer(element) -> bool:
    body = element.parent
    while body is not None and body.name != "world":
        if body.name.startswith(OBSERVER_PREFIX) or body.name == "observer":
            return True
        body = body.parent
    return False


@functools.lru_cache(maxsize=4)
def _compiled(path: str, textured: bool = False):
    spec = load_spec(path)
    if textured:
        _texture_room(spec)
    return spec.compile()


def _texture_room(spec) -> None:
    """Give the back wall a pattern of random light marks and the floor a checker of 0.75 m tiles (the
    scene's own colours), so that a picture of the room has structure of its own: a real room's."""
    import mujoco

    spec.add_texture(name="wall_marks", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_FLAT, width=64, height=64,
                     rgb1=[0.30, 0.32, 0.36], rgb2=[0.30, 0.32, 0.36], mark=mujoco.mjtMark.mjMARK_RANDOM,
                     random=0.08, markrgb=[0.75, 0.75, 0.70])
    spec.add_texture(name="floor_tiles", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=64, height=64,
                     rgb1=[0.55, 0.55, 0.52], rgb2=[0.42, 0.42, 0.40])
    for material, texture, repeat in (("wall", "wall_marks", 2), ("floor", "floor_tiles", 4)):
        m = spec.material(material)
        m.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = texture
        m.rgba, m.texrepeat = [1, 1, 1, 1], [repeat, repeat]


def load_model(path: str | Path | None = None, *, textured: bool = False):
    """The mirror scene as a ``mujoco.MjModel`` (demonstrator simulated, observer frozen).

    ``textured``: the room with a marked back wall and a tiled floor instead of plain ones; the robots
    and the physics are the same (results/camera_shake.md). Returns a fresh copy each call (the
    compiled model is cached), so callers may edit it.
    """
    import copy

    path = Path(path) if path is not None else scene_path()
    return copy.copy(_compiled(str(path), bool(textured)))


#: The observer's distance in the scene (m, torso to torso): ``mirror_scene.xml``'s ``observer`` body.
OBSERVER_DISTANCE = 0.95


def place_observer(model, distance: float = OBSERVER_DISTANCE, yaw_deg: float = 0.0,
                   lateral: float = 0.0):
    """A copy of ``model`` with the observer moved, still upright and facing the demonstrator's start
    position (the world origin): on the circle of radius ``distance`` m at ``yaw_deg`` degrees
    counter-clockwise from the scene's front view (+x; 90 = the demonstrator's left side), then
    ``lateral`` m to its own left without turning (the demonstrator then stands right of the picture's
    centre). Only the picture changes (the observer is a rigid tree that touches nothing); the
    defaults give the scene as it is.

    Raises:
      InputError: a distance not > 0.3 m (inside the demonstrator), or a value that is not finite.
    """
    import copy

    import mujoco

    vals = {"distance": distance, "yaw_deg": yaw_deg, "lateral": lateral}
    for k, v in vals.items():
        if not (isinstance(v, (int, float)) and math.isfinite(v)):
            raise InputError(f"place_observer: {k} must be a finite number, got {v!r}")
    if distance <= 0.3:
        raise InputError(f"place_observer: distance must be > 0.3 m, got {distance}")
    model = copy.copy(model)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "observer")
    yaw = math.radians(yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    # at (d·c, d·s) its x axis points at the origin and its y axis, its left, is (s, −c)
    x, y = distance * c + lateral * s, distance * s - lateral * c
    model.body_pos[body] = [x, y, model.body_pos[body][2]]
    half = (math.pi + yaw) / 2.0
    model.body_quat[body] = [math.cos(half), 0.0, 0.0, math.sin(half)]
    return model


class Indices:
    """Addresses of the demonstrator's pieces in a compiled scene model."""

    def __init__(self, model):
        import mujoco

        names = [DEMO_PREFIX + n for n in JOINT_NAMES]
        self.joint_ids = np.array([model.joint(n).id for n in names])
        self.qpos = np.array([model.jnt_qposadr[j] for j in self.joint_ids])
        self.qvel = np.array([model.jnt_dofadr[j] for j in self.joint_ids])
        self.actuators = np.array([model.actuator(n).id for n in names])
        if not np.array_equal(self.actuators, np.arange(NUM_JOINTS)):
            raise InputError("actuators of mirror_scene.xml are not in servo-ID order")
        self.root_qpos = model.jnt_qposadr[model.joint("demo_root").id]
        self.torso = model.body(TORSO).id
        self.soles = np.array([model.geom(g).id for g in SOLES])
        self.camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA)


def camera_id(model, camera: str) -> int:
    """``camera``'s index in ``model``; :class:`InputError` naming it when the model has none."""
    import mujoco

    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cam < 0:
        raise InputError(f"model has no camera {camera!r}")
    return cam


def joints_of(qpos: np.ndarray, model) -> np.ndarray:
    """The 20 joint angles (servo-ID order) from qpos rows ``(..., nq)``."""
    return np.asarray(qpos)[..., Indices(model).qpos]


def standing_qpos(model, pose: np.ndarray) -> np.ndarray:
    """qpos with the demonstrator in ``pose`` (20 angles), torso level, soles 1 mm above the floor."""
    import mujoco

    idx = Indices(model)
    data = mujoco.MjData(model)
    qpos = model.qpos0.copy()
    qpos[idx.qpos] = pose
    qpos[idx.root_qpos: idx.root_qpos + 7] = [0, 0, 0, 1, 0, 0, 0]
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    lowest = min(_sole_bottom(model, data, g) for g in idx.soles)
    qpos[idx.root_qpos + 2] = 0.001 - lowest
    return qpos


def _sole_bottom(model, data, geom_id: int) -> float:
    half = model.geom_size[geom_id]
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    world = data.geom_xpos[geom_id] + corners @ data.geom_xmat[geom_id].reshape(3, 3).T
    return float(world[:, 2].min())


def settled_state(model, pose: np.ndarray, seconds: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """``(qpos, qvel)`` after holding ``pose`` for ``seconds`` from :func:`standing_qpos` (C engine).

    Every episode starts from this state, so the recorded opening stillness is truly still (the drop
    onto the floor and the servos taking the load happen before frame 0).
    """
    import mujoco

    data = mujoco.MjData(model)
    data.qpos[:] = standing_qpos(model, pose)
    data.ctrl[:] = pose
    for _ in range(int(round(seconds / model.opt.timestep))):
        mujoco.mj_step(model, data)
    return data.qpos.copy(), np.zeros(model.nv)
