"""The observer's camera as a pure-JAX batched ray caster (``mujoco.mjx.ray``): frames on the GPU.

``mujoco.Renderer`` (OpenGL) renders one frame at a time on the host; MJX's Warp renderer needs
``warp-lang``. This module renders a batch of ``mjx.Data`` in one jitted program instead, one ray per
pixel, so simulation and rendering stay on the device:

* **Camera.** A pinhole at the camera's pose in ``d.cam_xpos / d.cam_xmat`` (``mjx.camlight``), with the
  model's ``cam_fovy`` and the image's aspect ratio, exactly OpenGL's projection: the ray of pixel
  (row i, column j) goes through ``((2 (j + ½) / W − 1) tan(fovy/2) W/H, (1 − 2 (i + ½) / H) tan(fovy/2),
  −1)`` in the camera frame (x right, y up, looking down −z). Row 0 is the top of the image, as
  ``mujoco.Renderer`` returns it.
* **Visibility.** ``mjx.ray`` (nearest hit over every primitive geom of the visible groups). Geoms that
  enclose the camera are invisible to a rasteriser (back faces are culled) but would be hit from inside
  by a ray, so their bodies are excluded (:func:`make_config` finds them; the observer's own head).
  Hits beyond the far plane (``vis.map.zfar × stat.extent``) are misses.
* **Shading.** MuJoCo's fixed-function lighting without specular terms (this scene's lights have zero
  specular, checked in :func:`make_config`): ``colour = emission·rgba + rgba · (Σ ambient + Σ diffuse ·
  max(0, n·l))`` over the headlight (directional, along the camera's view) and the model's directional
  lights, clipped to [0, 1], then BT.601 luma (what :func:`selfimitate_jax.sim.render.render_frames`
  applies to ``mujoco.Renderer``'s RGB). ``n`` is the analytic outward normal of the primitive hit
  (plane, sphere, capsule, ellipsoid, box); ``rgba`` is the material's when the geom has one.
  Misses show the background (black: the renderer's clear colour with the skybox off).

No anti-aliasing (the reference renderer runs without multisampling too), no shadows, no reflections,
no textures (the scene has none; :func:`make_config` refuses models that need them).

Public API::

    cfg = make_config(model, width=80, height=60)          # static (hashable)
    tables = make_tables(model, cfg)                        # small arrays: colours, lights
    frames = render_qpos(cfg, tables, mjx_model, mjx_data0, qpos)   # (B, H, W) float32 in [0, 1]
    frames = render(cfg, tables, mjx_model, mjx_data0, poses_c(model, qpos))  # kinematics in C
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import numpy as np

from selfimitate_jax.errors import InputError
from selfimitate_jax.sim.model import CAMERA, camera_id

#: BT.601 luma weights (OpenCV's RGB2GRAY), as in :mod:`selfimitate_jax.sim.render`.
LUMA = (0.299, 0.587, 0.114)

# mjtGeom codes of the primitives mjx.ray intersects (mesh and heightfield are not rendered here).
_PLANE, _SPHERE, _CAPSULE, _ELLIPSOID, _BOX = 0, 2, 3, 4, 6
_SUPPORTED = (_PLANE, _SPHERE, _CAPSULE, _ELLIPSOID, _BOX)


@dataclasses.dataclass(frozen=True)
class RayRenderConfig:
    """Static settings of the ray caster (hashable: pass it as a static argument).

    Attributes:
      width, height: image size in pixels.
      camera: camera id in the model.
      exclude_bodies: bodies whose geoms are skipped (those that enclose the camera).
      geomgroup: the visible geom groups (``mujoco.MjvOption().geomgroup``: 0, 1 and 2).
      fovy: the camera's vertical field of view (degrees, ``model.cam_fovy``).
      zfar: far clipping distance (m); farther hits are misses.
      background: grey level of a miss, in [0, 1].
      chunk: frames rendered at once inside :func:`render` (``lax.map`` batch size; bounds memory).
    """

    width: int
    height: int
    camera: int
    exclude_bodies: tuple[int, ...]
    geomgroup: tuple[int, ...]
    fovy: float
    zfar: float
    background: float = 0.0
    chunk: int = 256

    def __post_init__(self):
        for name in ("width", "height", "chunk"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= 1):
                raise InputError(f"{name} must be a positive integer, got {v!r}")
        if not 0.0 <= self.background <= 1.0:
            raise InputError(f"background must lie in [0, 1], got {self.background}")


class RayRenderTables(NamedTuple):
    """Per-model arrays the shading needs (traced, so one compiled program serves any colours)."""

    rgba: "object"         # (ngeom, 4) colour of each geom (its material's where it has one)
    emission: "object"     # (ngeom,) material emission (0 without a material)
    ambient: "object"      # (3,) summed ambient of the headlight and the lights
    head_diffuse: "object"  # (3,) headlight diffuse
    light_dir: "object"    # (nlight, 3) world direction each directional light shines along
    light_diffuse: "object"  # (nlight, 3)


def _inside(model, data, g: int, point: np.ndarray) -> bool:
    """Whether ``point`` (world) lies inside primitive geom ``g`` at ``data``'s pose."""
    local = data.geom_xmat[g].reshape(3, 3).T @ (point - data.geom_xpos[g])
    size = model.geom_size[g]
    kind = int(model.geom_type[g])
    if kind == _SPHERE:
        return float(local @ local) < size[0] ** 2
    if kind == _CAPSULE:
        z = np.clip(local[2], -size[1], size[1])
        d = local - np.array([0.0, 0.0, z])
        return float(d @ d) < size[0] ** 2
    if kind == _ELLIPSOID:
        return float(np.sum((local / size) ** 2)) < 1.0
    if kind == _BOX:
        return bool(np.all(np.abs(local) < size))
    return False


def make_config(model, width: int = 80, height: int = 60, camera: str = CAMERA, *,
                chunk: int = 256) -> RayRenderConfig:
    """The ray caster's settings for ``model``'s camera ``camera`` at ``width × height``.

    The camera must be fixed to the world's rigid tree or move with its body (modes fixed/track); the
    bodies excluded are those with a geom enclosing the camera at ``qpos0``.

    Raises:
      InputError: unknown camera, a visible geom of a type the ray caster does not shade (mesh, hfield,
        cylinder), a textured material, a light that is not directional or has a specular term, or bad
        sizes.
    """
    import mujoco

    cam = camera_id(model, camera)
    groups = tuple(int(v) for v in mujoco.MjvOption().geomgroup)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    eye = data.cam_xpos[cam].copy()
    exclude = sorted({int(model.geom_bodyid[g]) for g in range(model.ngeom)
                      if _inside(model, data, g, eye)})
    for g in range(model.ngeom):
        if not groups[min(int(model.geom_group[g]), len(groups) - 1)]:
            continue
        if int(model.geom_bodyid[g]) in exclude:
            continue
        if int(model.geom_type[g]) not in _SUPPORTED:
            raise InputError(f"geom {g} ({model.geom(g).name or 'unnamed'}) has type "
                             f"{mujoco.mjtGeom(model.geom_type[g]).name}, which the ray renderer does not draw")
        mat = int(model.geom_matid[g])
        if mat >= 0 and np.any(model.mat_texid[mat] >= 0):
            raise InputError(f"geom {g} has a textured material, which the ray renderer does not draw")
    for i in range(model.nlight):
        if int(model.light_type[i]) != int(mujoco.mjtLightType.mjLIGHT_DIRECTIONAL):
            raise InputError(f"light {i} is not directional; the ray renderer shades directional lights only")
        if np.any(model.light_specular[i] > 0):
            raise InputError(f"light {i} has a specular term, which the ray renderer does not shade")
    if np.any(model.vis.headlight.specular > 0):
        raise InputError("the headlight has a specular term, which the ray renderer does not shade")
    zfar = float(model.vis.map.zfar * model.stat.extent)
    return RayRenderConfig(width=int(width), height=int(height), camera=int(cam),
                           exclude_bodies=tuple(exclude), geomgroup=groups,
                           fovy=float(model.cam_fovy[cam]), zfar=zfar, chunk=int(chunk))


def make_tables(model, cfg: RayRenderConfig) -> RayRenderTables:
    """Colours and lights of ``model`` as float32 device arrays."""
    import jax.numpy as jnp

    del cfg
    rgba = np.array(model.geom_rgba, dtype=np.float64)
    emission = np.zeros(model.ngeom)
    for g in range(model.ngeom):
        mat = int(model.geom_matid[g])
        if mat >= 0:
            rgba[g] = model.mat_rgba[mat]
            emission[g] = model.mat_emission[mat]
    active = np.asarray(model.light_active, bool) if model.nlight else np.zeros(0, bool)
    ambient = np.array(model.vis.headlight.ambient, dtype=np.float64)
    if model.nlight:
        ambient = ambient + (model.light_ambient * active[:, None]).sum(axis=0)
    # Lights attached to the world keep their model direction (every light of the mirror scene).
    if model.nlight and np.any(model.light_bodyid != 0):
        raise InputError("the ray renderer shades lights fixed to the world only")
    dirs = np.array(model.light_dir, dtype=np.float64).reshape(-1, 3)
    dirs = dirs / np.maximum(np.linalg.norm(dirs, axis=1, keepdims=True), 1e-12)
    diffuse = np.array(model.light_diffuse, dtype=np.float64).reshape(-1, 3) * active[:, None]
    f32 = lambda x: jnp.asarray(np.asarray(x, np.float32))  # noqa: E731
    return RayRenderTables(rgba=f32(rgba), emission=f32(emission), ambient=f32(ambient),
                           head_diffuse=f32(model.vis.headlight.diffuse), light_dir=f32(dirs),
                           light_diffuse=f32(diffuse))


def pixel_directions(cfg: RayRenderConfig) -> np.ndarray:
    """``(H·W, 3)`` unit ray directions in the camera frame (x right, y up, −z forward), row-major."""
    t = math.tan(math.radians(cfg.fovy) / 2.0)
    aspect = cfg.width / cfg.height
    xs = (2.0 * (np.arange(cfg.width) + 0.5) / cfg.width - 1.0) * t * aspect
    ys = (1.0 - 2.0 * (np.arange(cfg.height) + 0.5) / cfg.height) * t
    gx, gy = np.meshgrid(xs, ys)
    dirs = np.stack([gx, gy, -np.ones_like(gx)], axis=-1).reshape(-1, 3)
    return dirs / np.linalg.norm(dirs, axis=1, keepdims=True)


def _normal_local(kind, size, p):
    """Outward normal at local point ``p`` of a primitive of type ``kind`` (traced) and ``size``."""
    import jax.numpy as jnp

    def unit(v):
        return v / jnp.maximum(jnp.linalg.norm(v), 1e-12)

    plane = jnp.array([0.0, 0.0, 1.0], p.dtype)
    sphere = unit(p)
    capsule = unit(p - jnp.array([0.0, 0.0, 1.0], p.dtype) * jnp.clip(p[2], -size[1], size[1]))
    ellipsoid = unit(p / jnp.maximum(size * size, 1e-12))
    rel = jnp.abs(p) / jnp.maximum(size, 1e-12)
    axis = jnp.argmax(rel)
    box = jnp.where(jnp.arange(3) == axis, jnp.sign(p), 0.0).astype(p.dtype)
    return jnp.select([kind == _PLANE, kind == _SPHERE, kind == _CAPSULE, kind == _ELLIPSOID],
                      [plane, sphere, capsule, ellipsoid], box)


class Pose(NamedTuple):
    """What the ray caster reads of a simulation state (leading axis B when batched)."""

    geom_xpos: "object"  # (ngeom, 3)
    geom_xmat: "object"  # (ngeom, 3, 3)
    cam_xpos: "object"   # (ncam, 3)
    cam_xmat: "object"   # (ncam, 3, 3)


def pose_of(data) -> Pose:
    """The :class:`Pose` of an ``mjx.Data`` (batched or not) after kinematics and camlight."""
    return Pose(data.geom_xpos, data.geom_xmat, data.cam_xpos, data.cam_xmat)


def poses_c(model, qpos_seq) -> Pose:
    """Poses ``(T, …)`` float32 of positions ``(T, nq)`` from MuJoCo C (``mj_kinematics``, ``mj_camlight``).

    For checks on a CPU, where compiling MJX kinematics costs more than the frames.
    """
    import mujoco

    qpos_seq = np.asarray(qpos_seq, np.float64)
    data = mujoco.MjData(model)
    num = len(qpos_seq)
    out = Pose(np.empty((num, model.ngeom, 3), np.float32), np.empty((num, model.ngeom, 3, 3), np.float32),
               np.empty((num, model.ncam, 3), np.float32), np.empty((num, model.ncam, 3, 3), np.float32))
    for t, q in enumerate(qpos_seq):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        out.geom_xpos[t] = data.geom_xpos
        out.geom_xmat[t] = data.geom_xmat.reshape(-1, 3, 3)
        out.cam_xpos[t] = data.cam_xpos
        out.cam_xmat[t] = data.cam_xmat.reshape(-1, 3, 3)
    return out


def _render_one(cfg: RayRenderConfig, tables: RayRenderTables, m, d, dirs_cam):
    """One frame ``(H, W)`` from one ``mjx.Data`` whose geom and camera poses are set."""
    import jax
    import jax.numpy as jnp
    from selfimitate_jax.runtime import import_mjx_quietly

    mjx = import_mjx_quietly()

    eye = d.cam_xpos[cfg.camera]
    rot = d.cam_xmat[cfg.camera]
    dirs = dirs_cam @ rot.T  # (P, 3) world directions
    ray = lambda v: mjx.ray(m, d, eye, v, geomgroup=cfg.geomgroup,  # noqa: E731
                            bodyexclude=list(cfg.exclude_bodies) or -1)
    dist, geom = jax.vmap(ray)(dirs)
    hit = (geom >= 0) & (dist <= cfg.zfar)
    g = jnp.maximum(geom, 0)
    point = eye + dist[:, None] * dirs
    xmat = d.geom_xmat[g]  # (P, 3, 3)
    local = jnp.einsum("pji,pj->pi", xmat, point - d.geom_xpos[g])
    kinds = jnp.asarray(np.asarray(m.geom_type))[g]
    sizes = jnp.asarray(m.geom_size)[g]
    n_local = jax.vmap(_normal_local)(kinds, sizes, local)
    normal = jnp.einsum("pij,pj->pi", xmat, n_local)
    # Headlight: directional, shining along the view (towards the scene), so l = −forward = cam z axis.
    to_head = rot[:, 2]
    light = tables.ambient[None, :] + tables.head_diffuse[None, :] * jnp.maximum(normal @ to_head, 0.0)[:, None]
    if tables.light_dir.shape[0]:
        lam = jnp.maximum(-(normal @ tables.light_dir.T), 0.0)  # (P, nlight)
        light = light + lam @ tables.light_diffuse
    rgba = tables.rgba[g]
    colour = jnp.clip(tables.emission[g][:, None] * rgba[:, :3] + rgba[:, :3] * light, 0.0, 1.0)
    gray = colour @ jnp.asarray(LUMA, colour.dtype)
    gray = jnp.where(hit, gray, jnp.asarray(cfg.background, gray.dtype))
    return gray.reshape(cfg.height, cfg.width)


def _dirs(cfg: RayRenderConfig):
    import jax.numpy as jnp

    return jnp.asarray(pixel_directions(cfg), jnp.float32)


def render(cfg: RayRenderConfig, tables: RayRenderTables, m, data0, pose: Pose):
    """Frames ``(B, H, W)`` float32 in [0, 1] of a batch of poses (:class:`Pose`, leading axis B).

    ``data0`` is any ``mjx.Data`` of the model (its other fields are not read). Pure: jit it with
    ``cfg`` static. Frames are computed :attr:`cfg.chunk` at a time (``lax.map``), so memory stays
    bounded at any batch size.
    """
    import jax

    dirs = _dirs(cfg)

    def one(p):
        d = data0.replace(geom_xpos=p.geom_xpos, geom_xmat=p.geom_xmat, cam_xpos=p.cam_xpos,
                          cam_xmat=p.cam_xmat)
        return _render_one(cfg, tables, m, d, dirs)

    pose = Pose(*(jax.numpy.asarray(x, data0.geom_xpos.dtype) for x in pose))
    return jax.lax.map(one, pose, batch_size=min(cfg.chunk, pose.geom_xpos.shape[0]))


def render_qpos(cfg: RayRenderConfig, tables: RayRenderTables, m, data0, qpos):
    """Frames ``(B, H, W)`` float32 in [0, 1] of positions ``qpos`` ``(B, nq)``. Pure (jit, cfg static).

    ``mjx.kinematics`` and ``mjx.camlight`` run per frame inside the chunked map, so no batched
    ``mjx.Data`` of size B is ever materialised.
    """
    import jax
    from selfimitate_jax.runtime import import_mjx_quietly

    mjx = import_mjx_quietly()

    dirs = _dirs(cfg)

    def one(q):
        d = data0.replace(qpos=q.astype(data0.qpos.dtype))
        d = mjx.camlight(m, mjx.kinematics(m, d))
        return _render_one(cfg, tables, m, d, dirs)

    return jax.lax.map(one, qpos, batch_size=min(cfg.chunk, qpos.shape[0]))


def render_frames_ray(model, qpos_seq, *, camera: str = CAMERA, width: int = 160,
                      height: int = 120, chunk: int = 256, progress: bool = False) -> np.ndarray:
    """A drop-in for :func:`selfimitate_jax.sim.render.render_frames` on the default JAX device.

    Same signature and output — ``(T, height, width)`` uint8 of positions ``(T, nq)`` — but the frames
    come from the ray caster (MJX kinematics + ``mjx.ray``), :attr:`chunk` frames per compiled call.
    """
    import jax.numpy as jnp
    from selfimitate_jax.runtime import import_mjx_quietly, mjx_scope

    mjx = import_mjx_quietly()

    del progress
    qpos_seq = np.asarray(qpos_seq)
    if qpos_seq.ndim != 2 or qpos_seq.shape[1] != model.nq:
        raise InputError(f"qpos_seq must have shape (T, {model.nq}), got {qpos_seq.shape}")
    cfg = make_config(model, width, height, camera, chunk=chunk)
    num = len(qpos_seq)
    pad = (-num) % cfg.chunk  # one compiled shape: whole chunks
    q = np.concatenate([qpos_seq, np.repeat(qpos_seq[-1:], pad, 0)]) if pad else qpos_seq
    with mjx_scope():
        tables = make_tables(model, cfg)
        m, d0 = mjx.put_model(model), mjx.make_data(model)
        program = _jitted_render_qpos()  # one compiled program per (cfg, shapes), shared across calls
        out = [to_uint8(program(cfg, tables, m, d0, jnp.asarray(q[i: i + cfg.chunk], jnp.float32)))
               for i in range(0, len(q), cfg.chunk)]
    return np.concatenate(out)[:num]


@functools.lru_cache(maxsize=1)
def _jitted_render_qpos():
    import jax

    return jax.jit(render_qpos, static_argnums=0)


def to_uint8(frames) -> np.ndarray:
    """Float frames in [0, 1] → uint8 the way ``render_frames`` quantises (round half to even)."""
    return np.clip(np.rint(np.asarray(frames, np.float64) * 255.0), 0, 255).astype(np.uint8)


__all__ = ["LUMA", "Pose", "RayRenderConfig", "RayRenderTables", "make_config", "make_tables",
           "pixel_directions", "pose_of", "poses_c", "render", "render_frames_ray", "render_qpos", "to_uint8"]
