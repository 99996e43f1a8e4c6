"""Observer frames: MuJoCo's C renderer, headless (EGL, else OSMesa), 160×120 grayscale.

Fast settings (DARWIN_OP.md measured default settings at 3–5 fps): no shadows, no reflections, no
skybox, no multisampling, offscreen buffer the size of the image (set in mirror_scene.xml).
"""

from __future__ import annotations

import os

import numpy as np

from selfimitate_jax.sim.model import CAMERA, OBSERVER_PREFIX, camera_id

WIDTH, HEIGHT = 160, 120
MAX_SIZE = 2048  # the largest picture side render_frames draws (1920×1080 fits)
NOISE_CHUNK = 1 << 24  # pixels add_sensor_noise draws at once

# BT.601 luma, the weights OpenCV's RGB2GRAY uses.
_LUMA = np.array([0.299, 0.587, 0.114])


def _headless_context_if_unchosen() -> None:
    """If mujoco was imported before any backend was chosen (it then defaults to GLFW, which needs a
    display), point its renderer at the headless backend :func:`choose_gl_backend` picks."""
    import importlib
    import sys

    from selfimitate_jax.sim._gl import choose_gl_backend

    glc = sys.modules.get("mujoco.rendering.classic.gl_context")
    if glc is None or getattr(glc, "_MUJOCO_GL", None) != "" or not sys.platform.startswith("linux"):
        return
    backend = choose_gl_backend()
    os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    glc.GLContext = importlib.import_module(f"mujoco.{backend}").GLContext
    glc._MUJOCO_GL = backend


def make_renderer(model, height: int = HEIGHT, width: int = WIDTH):
    """A ``mujoco.Renderer`` (default 160×120) on a headless backend (EGL where libEGL loads, else
    OSMesa). The model's offscreen buffer must be at least that size."""
    import mujoco

    _headless_context_if_unchosen()
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as err:  # noqa: BLE001 - surface a clear message, not a GL stack
        backend = os.environ.get("MUJOCO_GL", "unset")
        raise RuntimeError(f"cannot open a headless MuJoCo renderer with MUJOCO_GL={backend}: {err}; "
                           "install libegl1 + libegl-mesa0 (EGL) or libosmesa6 and set "
                           "MUJOCO_GL=osmesa") from err


def _quat_axis(axis: int, angle: float) -> np.ndarray:
    q = np.zeros(4)
    q[0], q[1 + axis] = np.cos(angle / 2.0), np.sin(angle / 2.0)
    return q


class _Head:
    """The observer's neck (pan) and head (tilt) bodies of a model, and their fixed poses."""

    def __init__(self, model):
        import mujoco

        from selfimitate_jax.errors import InputError

        self.model = model
        self.neck, self.skull = (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBSERVER_PREFIX + b)
                                 for b in ("neck", "head"))
        if min(self.neck, self.skull) < 0:
            raise InputError("head motion needs the observer's 'observer/neck' and 'observer/head' bodies")
        self.neck0, self.skull0 = model.body_quat[self.neck].copy(), model.body_quat[self.skull].copy()

    def turn(self, pan: float, tilt: float) -> None:
        import mujoco

        mujoco.mju_mulQuat(self.model.body_quat[self.neck], self.neck0, _quat_axis(2, pan))
        mujoco.mju_mulQuat(self.model.body_quat[self.skull], self.skull0, _quat_axis(1, tilt))


def head_shift(model, head: np.ndarray, point, *, camera: str = CAMERA) -> np.ndarray:
    """``(T, 2)`` how far (pixels of 160×120; + right, down) the observer's head motion ``head``
    (``(T, 2)`` pan, tilt in radians, as :func:`render_frames` takes it) moves the world ``point``
    (3,) in the picture, against the head still: the rotation and the camera's own small travel
    round the neck's and head's axes."""
    import copy
    import math

    import mujoco

    model = copy.copy(model)
    head = np.asarray(head, np.float64)
    pivot = _Head(model)
    data = mujoco.MjData(model)
    cam = camera_id(model, camera)
    focal = (HEIGHT / 2) / math.tan(math.radians(model.cam_fovy[cam]) / 2)

    def pixel(pan, tilt):
        pivot.turn(pan, tilt)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        rel = data.cam_xmat[cam].reshape(3, 3).T @ (np.asarray(point, np.float64) - data.cam_xpos[cam])
        return np.array([focal * rel[0] / -rel[2], -focal * rel[1] / -rel[2]])  # looks along −z, y up

    still = pixel(0.0, 0.0)
    return np.array([pixel(*h) - still for h in head]).reshape(len(head), 2)


def render_frames(model, qpos_seq: np.ndarray, *, camera: str = CAMERA, progress: bool = False,
                  supersample: int = 1, head: np.ndarray | None = None,
                  size: tuple[int, int] = (WIDTH, HEIGHT)) -> np.ndarray:
    """Render the observer's view of each qpos row.

    Args:
      model: the compiled mirror scene (``load_model()``); not modified.
      qpos_seq: ``(T, nq)`` positions (velocities do not matter for a picture).
      camera: the camera name.
      progress: show a progress bar.
      supersample: render ``k × k`` samples per pixel and average them, as a camera's pixel integrates
        the light over its area (1: one sample at each pixel's centre, the scene's own setting and
        Table 3's frames: an edge then jumps a whole pixel at once).
      head: ``(T, 2)`` the observer's head pan (about its neck's vertical axis; + turns to its left)
        and tilt (+ looks down), in radians, added to its fixed pose frame by frame: the jitter or
        sway of its head servos (results/camera_shake.md). None: still.
      size: ``(width, height)`` of the picture, the same camera and field of view (its height spans the
        camera's ``fovy``): a camera with more pixels (results/codecs.md). Default 160×120, the scene's.

    Returns:
      ``(T, height, width)`` uint8 grayscale frames (``(T, 120, 160)`` by default).

    Raises:
      InputError: ``qpos_seq`` not ``(T, nq)``, no camera ``camera`` in ``model``, ``supersample`` not a
        whole number from 1 to 8, ``head`` not ``(T, 2)`` finite, or ``size`` not two whole numbers from 1
        to :data:`MAX_SIZE`.
    """
    import copy

    import mujoco

    from selfimitate_jax.errors import InputError
    from selfimitate_jax.io import progress as bar

    qpos_seq = np.asarray(qpos_seq, dtype=np.float64)
    if qpos_seq.ndim != 2 or qpos_seq.shape[1] != model.nq:
        raise InputError(f"qpos_seq must have shape (T, {model.nq}), got {qpos_seq.shape}")
    cam = camera_id(model, camera)
    if not (isinstance(supersample, (int, np.integer)) and 1 <= supersample <= 8):
        raise InputError(f"supersample must be a whole number from 1 to 8, got {supersample!r}")
    k = int(supersample)
    try:
        width, height = (int(v) for v in size)
        whole = all(float(v) == int(v) for v in size)
    except (TypeError, ValueError):
        whole = False
    if not whole or not (1 <= width <= MAX_SIZE and 1 <= height <= MAX_SIZE):
        raise InputError(f"size must be (width, height), whole numbers from 1 to {MAX_SIZE}, got {size!r}")
    if head is not None:
        head = np.asarray(head, np.float64)
        if head.shape != (len(qpos_seq), 2) or not np.all(np.isfinite(head)):
            raise InputError(f"head must be ({len(qpos_seq)}, 2) finite pan and tilt angles (radians), "
                             f"got shape {head.shape}")
    if k > 1 or head is not None or (width, height) != (WIDTH, HEIGHT):
        model = copy.copy(model)  # the caller's model keeps its buffer size and head pose
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width * k)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height * k)
    data = mujoco.MjData(model)
    renderer = make_renderer(model, height * k, width * k)
    flags = renderer.scene.flags
    for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                 mujoco.mjtRndFlag.mjRND_SKYBOX):
        flags[flag] = 0
    pivot = _Head(model) if head is not None else None
    out = np.empty((len(qpos_seq), height, width), dtype=np.uint8)
    opt = mujoco.MjvOption()
    try:
        quiet = {} if progress else {"disable": True}   # else the SELFIMITATE_NO_PROGRESS default
        rows = bar(range(len(qpos_seq)), desc="render", unit="frame", **quiet)
        for t in rows:
            if pivot is not None:
                pivot.turn(*head[t])
            data.qpos[:] = qpos_seq[t]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            renderer.update_scene(data, camera=cam, scene_option=opt)
            gray = renderer.render() @ _LUMA
            if k > 1:
                gray = gray.reshape(height, k, width, k).mean(axis=(1, 3))
            out[t] = np.clip(np.rint(gray), 0, 255).astype(np.uint8)
    finally:
        renderer.close()
    return out


def add_sensor_noise(frames: np.ndarray, std: float, seed: int) -> np.ndarray:
    """Gaussian sensor noise of ``std`` on the [0, 1] intensity scale, re-quantised to uint8.

    Args:
      frames: ``(T, H, W)`` uint8.
      std: noise standard deviation in units of full-scale intensity (0 returns the frames unchanged).
      seed: NumPy seed (the same seed gives the same noise).

    Drawn :data:`NOISE_CHUNK` pixels at a time, so that a long episode at a camera's size (640×480) is
    not held as float64 noise whole; the values are those of one draw.
    """
    frames = np.asarray(frames)
    if std == 0:
        return frames.copy()
    if std < 0:
        from selfimitate_jax.errors import InputError

        raise InputError(f"noise std must be >= 0, got {std}")
    rng = np.random.default_rng(seed)
    out = np.empty(frames.shape, np.uint8)
    step = max(1, NOISE_CHUNK // max(1, frames[:1].size))
    for i in range(0, len(frames), step):  # one generator drawn in order: the same values as in one draw
        part = frames[i:i + step]
        noisy = part.astype(np.float32) / 255.0 + rng.normal(0.0, std, part.shape).astype(np.float32)
        out[i:i + step] = np.clip(np.rint(noisy * 255.0), 0, 255)
    return out
