"""Camera shake: the stabiliser (frames.stabilize_frames, segment --stabilize), the observer's moving head
and supersampled renders (sim.render_frames), the textured room, and the camera-shake report."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from selfimitate_jax import frames as fr
from selfimitate_jax.cli import main
from selfimitate_jax.errors import InputError

cv2 = pytest.importorskip("cv2")


def _world(rng, num=160, scale=1):
    """A textured room (smoothed noise) with a bright block that slides across it (the demonstrator:
    its motion is not shake), seen by a camera that shakes by a known shift: jitter of 0.3 pixels and a
    slow drift of 2 pixels. The scene is band-limited and shifted by a phase ramp of its Fourier
    transform, an exact sub-pixel shift (an interpolating warp would add its own error of a few
    hundredths of a pixel). ``scale``: the same world at ``scale`` times the size (shifts in its pixels).
    Returns float32 frames (T, 120·scale, 160·scale) and the true shifts (T, 2)."""
    h, w = 160 * scale, 200 * scale
    ky, kx = np.fft.fftfreq(h)[:, None], np.fft.fftfreq(w)[None, :]
    blur = np.exp(-(kx ** 2 + ky ** 2) * (2 * np.pi * 1.5 * scale) ** 2 / 2)  # Gaussian, 1.5 pixels
    room = np.real(np.fft.ifft2(np.fft.fft2(rng.random((h, w))) * blur ** 2))
    room = 0.2 + 0.6 * (room - room.min()) / (room.max() - room.min())
    t = np.arange(num)
    shift = np.stack([0.3 * rng.standard_normal(num) + 2.0 * np.sin(t / 40),
                      0.3 * rng.standard_normal(num) - 1.5 * np.sin(t / 55)], axis=1)
    shift = (shift - shift[0]) * scale
    frames = np.empty((num, 120 * scale, 160 * scale), np.float32)
    for i in t:
        scene = room.copy()
        x = (80 + int(i * 0.4)) * scale
        scene[90 * scale:120 * scale, x:x + 24 * scale] = 0.95
        moved = np.fft.ifft2(np.fft.fft2(scene) * blur * np.exp(-2j * np.pi * (kx * shift[i, 0] + ky * shift[i, 1])))
        frames[i] = np.real(moved)[20 * scale:140 * scale, 20 * scale:180 * scale]  # content moves by +shift
    noisy = frames + rng.normal(0, 0.004, frames.shape).astype(np.float32)
    return np.clip(noisy, 0, 1), shift


def test_stabilize_finds_the_shake_and_not_the_demonstrator():
    frames, truth = _world(np.random.default_rng(0))
    steady, shifts, failed, state = fr.stabilize_frames(frames)
    assert not failed.any() and state.num_failed == 0 and state.num_frames == len(frames)
    err = np.hypot(*(shifts - truth).T)
    # below the shake Inc-KSFA's defaults already see: jitter of 0.01° (0.025 pixels) adds segments and
    # costs them a few points of starts, 0.05° many (results/camera_shake.md)
    assert np.median(err) < 0.02 and err.max() < 0.05, (np.median(err), err.max())
    # steadied, the room stands still where the block is not (away from the borders the warp fills)
    room = np.ones((120, 160), bool)
    room[60:110, 50:160] = False  # the block's path, and the smoothing round it
    room[:6], room[-6:], room[:, :6], room[:, -6:] = False, False, False, False
    before = np.abs(frames[1:] - frames[:1])[:, room].mean()
    after = np.abs(steady[1:] - steady[:1])[:, room].mean()
    assert after < 0.25 * before, (before, after)
    np.testing.assert_array_equal(steady[0], frames[0])  # the reference passes as it is


def test_stabilize_registers_a_large_frame_at_a_smaller_size():
    # 640×480 registers at REGISTER_WIDTH (320) wide; the shifts come back in the frame's own pixels
    frames, truth = _world(np.random.default_rng(6), num=60, scale=4)
    steady, shifts, failed, state = fr.stabilize_frames(frames)
    assert not failed.any() and steady.shape == frames.shape
    err = np.hypot(*(shifts - truth).T) / 4  # in pixels of 160
    assert np.median(err) < 0.02 and err.max() < 0.05, (np.median(err), err.max())


def test_stabilize_carries_its_state_across_chunks():
    frames, _ = _world(np.random.default_rng(1), num=90)
    whole = fr.stabilize_frames(frames)
    state, parts = None, []
    for lo, hi in ((0, 1), (1, 40), (40, 90)):
        out, sh, fa, state = fr.stabilize_frames(frames[lo:hi], state)
        parts.append((out, sh, fa))
    for i in range(3):
        np.testing.assert_array_equal(np.concatenate([p[i] for p in parts]), whole[i])
    assert state.num_frames == whole[3].num_frames == 90


def test_stabilize_counts_what_it_cannot_register_and_renews_its_reference():
    frames, _ = _world(np.random.default_rng(2), num=120)
    frames[:3] = 0.0     # black: no reference yet, these pass unchanged
    frames[50:52] = 1.0  # saturated: not registered, keep the shift before them
    other, _ = _world(np.random.default_rng(3), num=40)
    frames[70:110] = other  # another scene: nothing tracks, then it becomes the reference
    out, shifts, failed, state = fr.stabilize_frames(frames)
    assert failed[:3].all() and failed[50:52].all() and not failed[3:50].any()
    np.testing.assert_array_equal(out[:3], frames[:3])
    np.testing.assert_array_equal(shifts[50], shifts[49])
    assert failed[70:70 + fr.RENEW_AFTER].all() and state.num_renewed == 1
    assert state.num_failed == failed.sum() >= 3 + 2 + fr.RENEW_AFTER
    assert np.isfinite(out).all() and np.isfinite(shifts).all()
    rep = fr.stabilize_report(shifts, failed, state)
    assert rep["frames"] == 120 and rep["failed"] == failed.sum() and rep["renewed"] == 1
    assert rep["failed_frames"][:5] == [0, 1, 2, 50, 51] and len(rep["shift"]) == 120


def test_stabilize_leaves_a_steady_camera_alone():
    rng = np.random.default_rng(4)
    frames, _ = _world(rng, num=60)
    still = np.repeat(frames[:1], 60, axis=0) + rng.normal(0, 0.004, (60, 120, 160)).astype(np.float32)
    steady, shifts, failed, _ = fr.stabilize_frames(np.clip(still, 0, 1))
    assert not failed.any() and np.abs(shifts).max() < 0.02
    assert np.abs(steady - np.clip(still, 0, 1)).max() < 0.02


def _shaky_episode(path, rng):
    frames, _ = _world(rng, num=150)
    u8 = np.rint(frames * 255).astype(np.uint8)
    u8[100:102] = 0
    np.savez(path, frames=u8, starts=np.array([20, 90]), ends=np.array([59, 129]))
    return u8


def test_segment_stabilize_flag(tmp_path, capsys, write_video, small_video_chunks):
    path = tmp_path / "shaky.npz"
    u8 = _shaky_episode(path, np.random.default_rng(5))
    out = tmp_path / "seg.json"
    assert main(["segment", str(path), "--stabilize", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning: 2 of 150 frames could not be steadied" in err and "first 100, 101" in err
    res = json.loads(out.read_text())
    assert res["settings"]["stabilize"] is True and "--stabilize" in res["settings"]["given"]
    rep = res["stabilize"]
    assert rep["frames"] == 150 and rep["failed"] == 2 and len(rep["shift"]) == 150
    from selfimitate_jax.commands.segment import segment_frames

    lib = segment_frames(u8, stabilize=True, progress=False)
    assert res["segments"] == lib["segments"] and lib["stabilize"]["failed"] == 2
    np.testing.assert_allclose(res["zeta"], lib["zeta"], rtol=1e-6)
    np.testing.assert_allclose(rep["shift"], lib["stabilize"]["shift"])
    assert main(["segment", str(path), "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["settings"]["stabilize"] is False and "stabilize" not in res

    # a video, read in chunks: the stabiliser's state carries across them
    video = tmp_path / "shaky.avi"
    write_video(video, u8)
    decoded = fr.read_video(video)
    stats: dict = {}
    np.testing.assert_array_equal(fr.preprocess_video(video, stabilize=True, stats=stats),
                                  fr.preprocess(decoded, stabilize=True))
    assert stats["stabilize"]["frames"] == 150 and stats["frames_read"] == 150

    stream = tmp_path / "s.csv"
    np.savetxt(stream, np.random.default_rng(0).normal(size=(50, 3)), delimiter=",")
    out.unlink()
    capsys.readouterr()
    assert main(["segment", str(stream), "--stabilize", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--stabilize applies to frame inputs" in err and "\n" not in err and not out.exists()


@pytest.fixture(scope="module")
def standing():
    from selfimitate_jax.sim import actions as act
    from selfimitate_jax.sim import model as mdl

    scene = mdl.load_model()
    return scene, mdl.standing_qpos(scene, act.standing_pose())[None]


def test_render_head_motion_and_supersampling(standing):
    import mujoco

    from selfimitate_jax.reproductions.camera_shake import torso_point
    from selfimitate_jax.sim.render import head_shift, render_frames

    scene, qpos = standing
    plain = render_frames(scene, qpos)
    np.testing.assert_array_equal(render_frames(scene, qpos, head=np.zeros((1, 2))), plain)
    quat, size = scene.body_quat.copy(), scene.vis.global_.offwidth
    fine = render_frames(scene, qpos, supersample=4)
    assert np.abs(fine.astype(int) - plain).mean() < 3  # the same picture, its edges averaged
    assert len(np.unique(fine)) > len(np.unique(plain))
    # a camera of 640×480 pixels sees what the supersampled render averages: each 4×4 block of it is one
    # of fine's pixels, but for the rounding (fine rounds the block's mean, big each of its pixels)
    big = render_frames(scene, qpos, size=(640, 480))
    assert big.shape == (1, 480, 640) and big.dtype == np.uint8
    np.testing.assert_allclose(big.reshape(1, 120, 4, 160, 4).mean(axis=(2, 4)), fine, atol=1.0)
    assert render_frames(scene, qpos, size=(200, 100)).shape == (1, 100, 200)

    # head_shift of a far point on the optical axis is the rotation alone: focal · tan(angle), the pan's
    # shortened by the cosine of the camera's pitch (the neck's axis is vertical, the camera looks down)
    data = mujoco.MjData(scene)
    mujoco.mj_kinematics(scene, data)
    mujoco.mj_camlight(scene, data)
    cam = mujoco.mj_name2id(scene, mujoco.mjtObj.mjOBJ_CAMERA, "observer/head_cam")
    axes = data.cam_xmat[cam].reshape(3, 3)
    far, focal = data.cam_xpos[cam] - 1e4 * axes[:, 2], 60.0 / math.tan(math.radians(scene.cam_fovy[cam]) / 2)
    one = focal * math.tan(math.radians(1.0))
    pan, tilt = head_shift(scene, np.radians([[1.0, 0.0], [0.0, 1.0]]), far)
    assert pan == pytest.approx([one * axes[2, 1], 0.0], rel=5e-3, abs=5e-3)
    assert tilt == pytest.approx([0.0, -one], rel=5e-3, abs=5e-3)

    torso = torso_point(scene, qpos[0])
    for turn in ((1.0, 0.0), (0.0, 1.0), (0.5, -0.5)):
        head = np.radians([turn])
        moved = render_frames(scene, qpos, supersample=4, head=head)
        (dx, dy), _ = cv2.phaseCorrelate(fine[0].astype(np.float64), moved[0].astype(np.float64))
        want = head_shift(scene, head, torso)[0]
        # a pan turns the observer to its left (the picture moves right), a tilt looks down (it moves
        # up); the whole picture moves about as the torso does: the camera's travel round the neck's
        # pivot moves the nearer robot and the farther floor and wall by slightly different amounts
        big = np.abs(want) > 0.5
        assert (np.sign(np.array([dx, dy])[big]) == np.sign(want[big])).all()
        assert np.hypot(dx - want[0], dy - want[1]) < 0.1 * np.hypot(*want), ((dx, dy), want)
    np.testing.assert_array_equal(scene.body_quat, quat)  # the caller's model is not edited
    assert scene.vis.global_.offwidth == size
    for bad, says in (({"supersample": 0}, "supersample must be a whole number from 1 to 8"),
                      ({"supersample": 2.5}, "got 2.5"),
                      ({"head": np.zeros((2, 2))}, r"head must be \(1, 2\)"),
                      ({"head": np.full((1, 2), np.nan)}, "finite pan and tilt"),
                      ({"camera": "observer/no_cam"}, "model has no camera 'observer/no_cam'"),
                      ({"size": (640, 0)}, r"size must be \(width, height\), whole numbers from 1 to 2048, "
                                           r"got \(640, 0\)"),
                      ({"size": (640.5, 480)}, "got .640.5, 480."), ({"size": 640}, "got 640")):
        with pytest.raises(InputError, match=says):
            render_frames(scene, qpos, **bad)
    with pytest.raises(InputError, match=rf"qpos_seq must have shape \(T, {scene.nq}\), got \(1, 3\)"):
        render_frames(scene, qpos[:, :3])
    with pytest.raises(InputError, match="model has no camera 'head'"):
        head_shift(scene, np.zeros((1, 2)), torso, camera="head")


def test_textured_room_changes_only_the_room(standing):
    from selfimitate_jax.sim import model as mdl
    from selfimitate_jax.sim.render import render_frames

    scene, qpos = standing
    room = mdl.load_model(textured=True)
    assert scene.ntex == 0 and room.ntex == 2
    for field in ("body_pos", "body_mass", "qpos0", "jnt_range", "actuator_gainprm", "geom_size"):
        np.testing.assert_array_equal(getattr(room, field), getattr(scene, field))
    a, b = render_frames(scene, qpos)[0], render_frames(room, qpos)[0]
    assert (a != b).mean() > 0.3  # the wall and floor
    robot = a > 200
    np.testing.assert_array_equal(a[robot], b[robot])  # the demonstrator's light parts as they were


def test_camera_shake_report(tmp_path):
    from selfimitate_jax.reproductions import camera_shake as cs

    jit = cs.head_motion("jitter", 0.088, 3000)
    assert jit.shape == (3000, 2) and np.degrees(jit.std(axis=0)) == pytest.approx([0.088, 0.088], rel=0.05)
    sway = cs.head_motion("sway", 0.5, 300)
    assert np.degrees(np.abs(sway).max(axis=0)) == pytest.approx([0.5, 0.5], abs=1e-3)
    assert not cs.head_motion("steady", 0.0, 5).any()
    with pytest.raises(ValueError, match="unknown shake"):
        cs.head_motion("wobble", 1.0, 5)
    base = dict(room="textured", shake="sway 0.5°", amplitude_deg=0.5, group="fixed", speed=2.5,
                err_start=1.0, err_end=2.0, actions=30, frames=1000)
    rows = [dict(base, stabilize=False, acc_start=30.0, acc_end=20.0, f1=0.1, segments=20, failed="",
                 median_shift_px="", max_shift_px="", shift_error_px=""),
            dict(base, stabilize=True, acc_start=90.0, acc_end=92.0, f1=0.8, segments=31, failed=25,
                 median_shift_px=0.9, max_shift_px=1.3, shift_error_px=0.04)]
    csv_path, md_path = cs.write(rows, tmp_path, "selfimitate reproduce camera_shake")
    text = md_path.read_text()
    assert "| textured | sway 0.5° | off | 30.00 | 20.00 | 0.100 | 0.3500 | – | – | – | 20 |" in text
    assert "| textured | sway 0.5° | on | 90.00 | 92.00 | 0.800 | 1.7100 | 0.040 | 2.5 | 1.3 | 31 |" in text
    assert csv_path.read_text().splitlines()[0] == ",".join(cs.FIELDS)


def test_a_held_frame_stays_a_copy_when_steadied():
    """A shaking camera's pictures each three times (a 10 fps camera in a 30 fps file): each copy keeps
    its picture's shift, so the steadied copies are copies (what rate.find_repeats reads), the pictures
    steadied as the 10 fps stream's are, in chunks or whole; a copy of a frame that was not registered
    is not either, and counts."""
    from selfimitate_jax import rate

    frames, _ = _world(np.random.default_rng(5), num=40)
    frames[20] = 1.0  # saturated: not registered
    tri = np.repeat(frames, 3, axis=0)
    out, shifts, failed, state = fr.stabilize_frames(tri)
    pics, pic_shifts, pic_failed, _ = fr.stabilize_frames(frames)
    np.testing.assert_array_equal(out[::3], pics)
    np.testing.assert_array_equal(out[1::3], pics)
    np.testing.assert_array_equal(shifts[2::3], pic_shifts)
    np.testing.assert_array_equal(failed, np.repeat(pic_failed, 3))
    assert failed[60:63].all() and state.num_failed == failed.sum()
    a, b, _, st = fr.stabilize_frames(tri[:50])
    c, _, _, _ = fr.stabilize_frames(tri[50:], st)
    np.testing.assert_array_equal(np.concatenate([a, c]), out)
    xs = fr.preprocess(tri, (40, 30), stabilize=True)
    assert rate.find_repeats(xs, span=2).repeated == 80
