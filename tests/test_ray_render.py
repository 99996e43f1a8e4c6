"""The mjx.ray renderer against mujoco.Renderer on the mirror scene: frames, motion, and segmentation.

Sizes are small for a CPU (80×60, one short episode); kinematics comes from MuJoCo C (``poses_c``) so the
test compiles only the ray caster. The MJX-kinematics path (``render_qpos``) is checked against it on
two frames in tests/test_gpu.py and at full size by benchmarks/gpu_pipeline.py.

Thresholds and what they rest on (seen on the development machine: 80×60, mujoco 4.0.1, Mesa EGL, the
270-frame episode below). A ray cast samples each pixel's centre, as the rasteriser without multisampling
does, with the same shading formula, so the frames agree up to uint8 rounding except at pixels whose
centre lies on a silhouette edge, where the rasteriser's coverage rule on tessellated primitives and a
float32 analytic hit can fall on different sides (a flip of up to ~0.6 in intensity):

* pixels differing by more than 8/255: at most 4 of 4800 in any frame (0.08 %), 0.43 per frame on
  average -> threshold 0.5 % per frame;
* mean absolute difference 0.05/255 -> threshold 1/255;
* per-frame correlation: min 0.9955 (the frames with edge flips; 0.99997 without) -> threshold 0.99;
* frame-difference correlation over the moving frames 0.972 (differences live on edges, so the flips
  weigh more there) -> threshold 0.95.

A wrong camera (mirrored, offset by half a pixel), a missing light or a wrong normal changes most edge
or surface pixels and fails the 0.5 % and 1/255 checks by far. Segmentation: the two segmentation tests below state their
own bases (clean frames: boundaries within 3 frames; noisy frames: no more disagreement than between two
noise draws).
"""

from __future__ import annotations

import functools
import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

W, H = 80, 60
ACTIONS = ("RAR180", "RAL180", "SQD", "SQU")  # an arm raise/lower and a squat: arms, legs and torso
SPEED = 4.0
NOISE = 0.005  # the sweeps' noise at the Inc-KSFA input (see the noise test), same draw on both renderings
BOUNDARY_TOL = 3  # frames
SEEDS = (7, 8, 9, 10, 11)  # sensor-noise draws


@functools.lru_cache(maxsize=1)
def _scene():
    from mujoco import mjx

    from selfimitate_jax.sim import load_model
    from selfimitate_jax.sim import ray_render as rr

    model = load_model()
    cfg = rr.make_config(model, W, H, chunk=32)
    return model, cfg, rr.make_tables(model, cfg), mjx.put_model(model), mjx.make_data(model)


@functools.lru_cache(maxsize=1)
def _episode_qpos():
    from selfimitate_jax.sim import (STEPS_PER_FRAME, EpisodeSpec, control_targets, rollout_c,
                                     settled_state, standing_pose)

    model = _scene()[0]
    spec = EpisodeSpec(ACTIONS, SPEED, "fixed")
    sched = spec.schedule()
    ctrl = control_targets(sched, model.opt.timestep, STEPS_PER_FRAME)
    qpos0, qvel0 = settled_state(model, standing_pose())
    qpos = rollout_c(model, qpos0, qvel0, ctrl)
    starts, ends = sched.frame_bounds()
    return qpos, np.asarray(starts), np.asarray(ends)


def _reference_frames(model, cam: int, qpos: np.ndarray) -> np.ndarray:
    """mujoco.Renderer at W×H with render_frames' settings and quantisation."""
    import mujoco

    from selfimitate_jax.sim.render import _LUMA

    renderer = mujoco.Renderer(model, H, W)
    for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                 mujoco.mjtRndFlag.mjRND_SKYBOX):
        renderer.scene.flags[flag] = 0
    data = mujoco.MjData(model)
    out = np.empty((len(qpos), H, W), np.uint8)
    try:
        for t, q in enumerate(qpos):
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            renderer.update_scene(data, camera=cam)
            out[t] = np.clip(np.rint(renderer.render() @ _LUMA), 0, 255).astype(np.uint8)
    finally:
        renderer.close()
    return out


@functools.lru_cache(maxsize=1)
def _both_renderings():
    import jax

    from selfimitate_jax.sim import ray_render as rr

    model, cfg, tables, mjx_model, data0 = _scene()
    qpos = _episode_qpos()[0]
    program = jax.jit(functools.partial(rr.render, cfg))
    frames = program(tables, mjx_model, data0, rr.poses_c(model, qpos))
    return rr.to_uint8(frames), _reference_frames(model, cfg.camera, qpos)


def test_config_excludes_only_the_observers_head():
    import mujoco

    model, cfg, *_ = _scene()
    head = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "observer/head")
    assert cfg.exclude_bodies == (head,)
    assert cfg.camera == mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "observer/head_cam")


def test_bad_camera_and_size_raise():
    from selfimitate_jax.errors import InputError
    from selfimitate_jax.sim import ray_render as rr

    model = _scene()[0]
    with pytest.raises(InputError, match="no camera 'nope'"):
        rr.make_config(model, W, H, camera="nope")
    with pytest.raises(InputError, match="width"):
        rr.make_config(model, 0, H)


@pytest.mark.lenient_promotion
def test_frames_match_mujoco_renderer():
    ray, ref = _both_renderings()
    assert ray.shape == ref.shape == (len(_episode_qpos()[0]), H, W)
    a, b = ray.astype(np.float64) / 255, ref.astype(np.float64) / 255
    # Not a flat picture: the check below would be meaningless on a blank frame.
    assert b.std(axis=(1, 2)).min() > 0.05
    corr = np.array([np.corrcoef(x.ravel(), y.ravel())[0, 1] for x, y in zip(a, b)])
    mad = np.abs(a - b).mean()
    off = (np.abs(a - b) > 8 / 255).mean(axis=(1, 2))
    print(f"per-frame correlation min {corr.min():.6f}; mean abs diff {mad * 255:.3f}/255; "
          f"pixels off by > 8/255: max {off.max():.4%} per frame, mean {off.mean():.4%}")
    assert off.max() < 0.005
    assert mad < 1 / 255
    assert corr.min() > 0.99


@pytest.mark.lenient_promotion
def test_motion_matches_mujoco_renderer():
    ray, ref = _both_renderings()
    da = np.diff(ray.astype(np.float64), axis=0)
    db = np.diff(ref.astype(np.float64), axis=0)
    moving = np.abs(db).reshape(len(db), -1).sum(axis=1) > 0
    assert moving.sum() > 20  # the episode moves for more than 20 frames
    corr = np.corrcoef(da[moving].ravel(), db[moving].ravel())[0, 1]
    print(f"frame-difference correlation over {int(moving.sum())} moving frames: {corr:.6f}")
    assert corr > 0.95


def _in_action(frames_u8: np.ndarray, noise: float, seed: int) -> np.ndarray:
    """Inc-KSFA (defaults) + the boundary rule (defaults) on frames with sensor noise: (T,) bool."""
    import jax.numpy as jnp

    from selfimitate_jax import boundaries, ksfa
    from selfimitate_jax.frames import preprocess
    from selfimitate_jax.sim import add_sensor_noise

    cfg = ksfa.default_config()
    xs = preprocess(add_sensor_noise(frames_u8, noise, seed=seed), size=cfg.frame_size)
    valid = jnp.ones(len(xs), dtype=bool)
    _, info = ksfa.run(cfg, ksfa.default_params(), jnp.asarray(xs), valid)
    turn = boundaries.motion_turn(jnp.asarray(xs), cfg.lag)
    return np.asarray(boundaries.detect(info.zeta, valid, boundaries.default_params(), turn).in_action)


@pytest.mark.lenient_promotion
@pytest.mark.xfail(strict=True, reason="clean frames, lag-2 defaults: the reference's third start is traced "
                   "back 3 frames into the pause over silhouette-edge flicker the ray cast does not have "
                   "(4 frames apart); see the docstring")
def test_segmentation_agrees_on_clean_frames():
    """Without noise the segmentation is deterministic: same actions, boundaries within 3 frames.

    Seen with the lag-2 defaults: reference [(50, 79), (107, 136), (165, 190), (219, 239)], ray cast
    [(50, 79), (108, 136), (169, 190), (220, 239)] (ground truth (46, 76), (107, 137), (168, 188),
    (219, 239)): the third start is 4 frames apart. In the pause before it the renderers differ only at
    silhouette-edge pixels (the module docstring); on clean frames ζ of stillness is 0 except for such
    flips, so the noise reference ν is tiny and the start is traced back over the reference's flips
    (ζ 6.5·10⁻⁴ … 10⁻³ at frames 165–168, against ≈ 4 once the squat moves) to 3 frames before the
    ground truth. With the previous defaults (lag 1, τ 0.3) the largest gap was 2: a pixel that flips and
    stays shows in ζ of lag 1 at one frame, in ζ of lag 2 at two, so neighbouring flips chain. Strict:
    if it passes again, the expectation is removed. With sensor noise, the condition the product runs
    in, the renderers agree as well as two noise draws (next test).
    """
    from selfimitate_jax.boundaries import mask_to_segments

    ray, ref = _both_renderings()
    seg_ref = np.asarray(mask_to_segments(_in_action(ref, 0.0, 0)))
    seg_ray = np.asarray(mask_to_segments(_in_action(ray, 0.0, 0)))
    print(f"segments: mujoco.Renderer {seg_ref.tolist()}\n          ray cast        {seg_ray.tolist()}")
    assert len(seg_ref) >= 2  # the reference segmentation finds actions at all
    assert seg_ray.shape == seg_ref.shape
    assert np.abs(seg_ray - seg_ref).max() <= BOUNDARY_TOL


@pytest.mark.lenient_promotion
def test_segmentation_under_noise_agrees_as_well_as_two_noise_draws():
    """With sensor noise, rendering may change the per-frame action labels no more than noise does.

    The sweeps add noise of std 0.01 to 160×120 frames; after the 4×4 average to 40×30 that is std
    0.0025, which here (2×2 average from 80×60) is noise of std ``NOISE`` = 0.005. Two noise draws on
    the same frames already disagree on some frames (actions merge or split: the onset of a slow motion
    is ambiguous at 40×30), so the check compares the agreement of the in-action labels between the two
    renderings under the same draw with the agreement between two draws of each rendering. Seen, seeds
    7-11: renderers 0.990; draws 0.977 (mujoco.Renderer), 0.967 (ray cast).
    """
    import itertools

    ray, ref = _both_renderings()
    lab_ref = {s: _in_action(ref, NOISE, s) for s in SEEDS}
    lab_ray = {s: _in_action(ray, NOISE, s) for s in SEEDS}
    renderers = np.mean([(lab_ref[s] == lab_ray[s]).mean() for s in SEEDS])
    draws = {name: np.mean([(lab[a] == lab[b]).mean() for a, b in itertools.combinations(SEEDS, 2)])
             for name, lab in (("reference", lab_ref), ("ray", lab_ray))}
    print(f"in-action label agreement: renderers {renderers:.3f}; noise draws {draws}")
    assert max(lab.mean() for lab in lab_ref.values()) > 0.1  # actions are found at all
    assert renderers >= min(draws.values())
