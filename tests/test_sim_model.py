"""The DARwIn-OP model, the mirror scene, the action library, noise and the episode file (no MJX)."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from selfimitate_jax.errors import InputError
from selfimitate_jax.sim import actions as act
from selfimitate_jax.sim import model as mdl
from selfimitate_jax.sim.episode import Episode, EpisodeSpec, load_episode, save_episode
from selfimitate_jax.sim.render import add_sensor_noise

DEG = math.pi / 180


@pytest.fixture(scope="module")
def robot():
    return mujoco.MjModel.from_xml_path(str(mdl.assets_dir() / "darwin_op.xml"))


@pytest.fixture(scope="module")
def scene():
    return mdl.load_model()


def test_robot_has_20_actuated_hinges_with_published_limits(robot):
    assert robot.njnt == 20 and robot.nu == 20
    assert all(robot.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    names = [robot.joint(i).name for i in range(robot.njnt)]
    assert sorted(names) == sorted(mdl.JOINT_NAMES)
    # every actuator is a position servo on one joint, with a 2.5 N m force limit, in servo-ID order
    for a, name in enumerate(mdl.JOINT_NAMES):
        assert robot.actuator(a).name == name
        assert robot.joint(robot.actuator_trnid[a, 0]).name == name
        kp = robot.actuator_gainprm[a, 0]
        assert kp > 0 and robot.actuator_biasprm[a, 1] == -kp
        assert robot.actuator_forcelimited[a] and np.allclose(robot.actuator_forcerange[a], [-2.5, 2.5])
        # its target limited to its joint's range, in radians as the control is (a ctrlrange written in
        # the file's degrees stays degrees: ±190 "rad" limited nothing); inherited as centre ± half-width,
        # so equal to the last bit or so
        assert robot.actuator_ctrllimited[a]
        np.testing.assert_allclose(robot.actuator_ctrlrange[a], robot.jnt_range[robot.actuator_trnid[a, 0]],
                                   rtol=0, atol=1e-12)
    published = {"LegLower": (-6, 130), "Pelv": (-45, 59), "Foot": (-44, 63), "PelvY": (-123, 53),
                 "LegUpper": (-100, 29), "Ankle": (-72, 80)}
    for stem, (lo, hi) in published.items():
        for side in "RL":
            rng = robot.jnt_range[robot.joint(stem + side).id]
            np.testing.assert_allclose(rng, np.array([lo, hi]) * DEG, atol=1e-9)
    assert np.allclose(robot.jnt_range[robot.joint("Neck").id], np.array([-90, 90]) * DEG)
    # the elbow and shoulder-roll ranges have the published magnitudes (signs are ours)
    for stem, mags in {"ArmLower": {70, 95}, "ArmUpper": {75, 135}}.items():
        rng = robot.jnt_range[robot.joint(stem + "R").id] / DEG
        assert {round(abs(x)) for x in rng} == mags


def test_mass_height_geoms_material_camera(robot, scene):
    total = robot.body_subtreemass[robot.body("torso").id]
    assert 2.9 <= total <= 3.2
    primitive = {int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_CAPSULE),
                 int(mujoco.mjtGeom.mjGEOM_SPHERE)}
    assert {int(t) for t in robot.geom_type} <= primitive
    assert robot.nmat >= 1
    # standing height, measured in the scene after settling: sole bottom (floor) to the head's top
    qpos, _ = mdl.settled_state(scene, act.standing_pose())
    data = mujoco.MjData(scene)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(scene, data)
    head = scene.geom("demo/head").id
    top = data.geom_xpos[head, 2] + scene.geom_size[head, 0]
    assert 0.43 <= top <= 0.47, top
    # camera: fovy at 4:3 that gives the published HFOV 1.0123 rad
    cam = scene.camera("observer/head_cam").id
    hfov = 2 * math.atan(math.tan(scene.cam_fovy[cam] * DEG / 2) * 160 / 120)
    assert abs(hfov - 1.0123) < 2e-3


def test_scene_simulates_only_the_demonstrator(scene):
    assert scene.nu == 20 and scene.nq == 27 and scene.nv == 26
    assert all(not scene.joint(j).name.startswith("observer/") for j in range(scene.njnt))
    # only the soles can collide (with the floor), so MJX has few contacts to handle
    colliding = [scene.geom(g).name for g in range(scene.ngeom)
                 if scene.geom_contype[g] or scene.geom_conaffinity[g]]
    assert sorted(colliding) == sorted(["floor", *mdl.SOLES])
    steps = (1 / mdl.FPS) / scene.opt.timestep
    assert abs(steps - mdl.STEPS_PER_FRAME) < 1e-9
    assert scene.vis.quality.shadowsize == 0 and scene.vis.quality.offsamples == 0
    assert (scene.vis.global_.offwidth, scene.vis.global_.offheight) == (160, 120)


def test_mjx_put_model(scene):
    from mujoco import mjx

    m = mjx.put_model(scene)
    assert m.nq == 27 and m.nu == 20


@pytest.mark.skipif(importlib.util.find_spec("warp") is not None, reason="warp-lang is installed: no notice")
def test_library_use_of_mjx_prints_no_warp_notice():
    # MJX prints "Failed to import warp ..." on import without warp-lang; the CLI and the library's own
    # MJX entry points (here the rollout's, as simulate and play.perform reach it) import it quietly.
    code = ("import numpy as np\n"
            "from selfimitate_jax.sim.model import load_model\n"
            "from selfimitate_jax.sim.rollout import mjx_pieces\n"
            "m = load_model()\n"
            "mjx_pieces(m, m.qpos0, np.zeros(m.nv))\n"
            "print('done')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "done", out.stdout


def test_missing_asset_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="missing asset"):
        mdl.load_model(tmp_path / "mirror_scene.xml")


def test_broken_asset_is_an_input_error(tmp_path):
    (tmp_path / "darwin_op.xml").write_text((mdl.assets_dir() / "darwin_op.xml").read_text())
    (tmp_path / "mirror_scene.xml").write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(InputError, match="cannot load"):
        mdl.load_model(tmp_path / "mirror_scene.xml")


def test_settled_state_is_still_and_standing(scene):
    qpos, qvel = mdl.settled_state(scene, act.standing_pose())
    data = mujoco.MjData(scene)
    data.qpos[:] = qpos
    mujoco.mj_step(scene, data)  # one more step barely moves it
    assert np.abs(data.qvel).max() < 0.05
    mujoco.mj_kinematics(scene, data)
    assert abs(data.xpos[mdl.Indices(scene).torso, 2] - 0.3417) < 0.005


# --- action library --------------------------------------------------------------------------------

def test_labels_are_table_3():
    assert len(act.ACTION_LABELS) == 30 and len(set(act.ACTION_LABELS)) == 30
    assert act.ACTION_LABELS[:2] == ("RAR180", "RAL180") and act.ACTION_LABELS[-2:] == ("RKE", "LKE")
    assert set(act.library()) == set(act.ACTION_LABELS)


def _sweep(action: act.Action) -> np.ndarray:
    """The joint-space path of an action from its start pose: (keyframes, 20)."""
    pose = act.standing_pose()
    for j, v in action.start.items():
        pose[act._J[j]] = v
    path = [pose.copy()]
    for key in action.keyframes:
        for j, v in key.items():
            pose[act._J[j]] = v
        path.append(pose.copy())
    return np.array(path)


def test_every_label_is_a_distinct_motion():
    paths = {label: _sweep(a) for label, a in act.library().items()}
    labels = list(paths)
    for i, a in enumerate(labels):
        assert np.abs(np.diff(paths[a], axis=0)).max() > 0.1, a      # it moves
        for b in labels[i + 1:]:
            same = paths[a].shape == paths[b].shape and np.allclose(paths[a], paths[b])
            assert not same, (a, b)
    # a lower action is its raise played backwards
    for up, down in act.PAIRS.items():
        np.testing.assert_allclose(paths[down], paths[up][::-1])


def test_profile_is_smooth_and_reaches_peak_speed():
    for speed in act.SPEEDS:
        for distance in (0.1, 0.25, math.pi / 2, math.pi):
            dur = act.segment_duration(distance, speed)
            t = np.linspace(0, dur, 20001)
            s = act.profile(t, dur)
            assert s[0] == 0 and abs(s[-1] - 1) < 1e-12
            vel = np.gradient(s, t) * distance
            assert vel.min() > -1e-9                              # monotone
            expect = min(speed, distance / act.RAMP_TIME)
            assert abs(vel.max() - expect) < 1e-3 * expect
            acc = np.abs(np.diff(vel)) / (t[1] - t[0])
            assert acc.max() < 1.1 * math.pi / 2 * expect / act.RAMP_TIME   # continuous, bounded


def test_actions_move_at_the_requested_peak_speed():
    t = np.arange(0, 20, 1e-3)
    for label in act.ACTION_LABELS:
        for speed in act.SPEEDS:
            labels = [k for k, v in act.PAIRS.items() if v == label] + [label]
            sch = act.build_schedule(labels, speed, "fixed")
            q = sch.targets(t[t <= sch.duration])
            vel = np.abs(np.diff(q, axis=0)).max(axis=1) / 1e-3
            assert abs(vel.max() - speed) < 0.01 * speed, (label, speed, vel.max())


def test_peak_speeds_match_the_commanded_velocity_and_flag_capped_actions():
    """Schedule.peak_speeds against the targets' finite-difference velocity, also above the speeds a
    move's ramps allow (there the simulate CLI names the capped actions in one line)."""
    from selfimitate_jax.commands.simulate import capped_speed_note

    labels = ("RAR90", "RAL90", "BOD", "BOU", "RKE")
    dt = 1e-3
    for speed in (*act.SPEEDS, 8.0):
        sch = act.build_schedule(labels, speed, "fixed")
        t = np.arange(0, sch.duration, dt)
        vel = np.abs(np.diff(sch.targets(t), axis=0)).max(axis=1) / dt
        peaks = sch.peak_speeds()
        for k in range(len(labels)):
            inside = (t[1:] > sch.t_start[k]) & (t[1:] <= sch.t_end[k])
            assert abs(vel[inside].max() - peaks[k]) < 0.01 * peaks[k], (labels[k], speed)
        note = capped_speed_note(sch, speed)
        if speed in act.SPEEDS:
            np.testing.assert_allclose(peaks, speed)
            assert note is None
        else:  # a move of d rad cannot cruise faster than d / 0.25 s: π/2 of shoulder roll, 1 rad of hip
            np.testing.assert_allclose(peaks[:4], [2 * math.pi, 2 * math.pi, 4.0, 4.0])
            assert note.startswith("note: 5 of 5 actions peak below 8 rad/s (rad/s: RAR90 6.28, RAL90 6.28, "
                                   "BOD 4.00, BOU 4.00, RKE 4.80)"), note
    # one speed per action: only those asked above what their moves allow are named
    each = [1.0, 8.0, 2.5, 8.0, 1.0]
    note = capped_speed_note(act.build_schedule(labels, each, "fixed"), each)
    assert note.startswith("note: 2 of 5 actions peak below their own speeds (rad/s: RAL90 6.28, BOU 4.00)"), note


def test_schedule_timing_and_ground_truth():
    sch = act.build_schedule(("RAR90", "RAL90", "BOD", "BOU"), 2.5, "fixed")
    assert sch.t_start[0] == act.LEAD_IN
    np.testing.assert_allclose(sch.t_start[1:] - sch.t_end[:-1], act.FIXED_PAUSE)
    assert abs(sch.duration - sch.t_end[-1] - act.TAIL) < 1e-12
    fluid = act.build_schedule(("RAR90", "RAL90", "BOD", "BOU"), 2.5, "fluid")
    np.testing.assert_allclose(fluid.t_start[1:], fluid.t_end[:-1])
    starts, ends = sch.frame_bounds()
    times = np.arange(sch.num_frames) / mdl.FPS
    moving = sch.moving(times)
    q = sch.targets(times)
    for s, e in zip(starts, ends):
        assert moving[s] and moving[e] and not moving[s - 1] and not moving[e + 1]
        assert np.abs(q[s] - q[s - 1]).max() > 0 and np.abs(q[e + 1] - q[e]).max() > 0
        assert np.abs(q[s - 1] - q[s - 2]).max() == 0 and np.abs(q[e + 2] - q[e + 1]).max() == 0
    assert moving.sum() == sum(e - s + 1 for s, e in zip(starts, ends))


def _assert_same_schedule(a, b):
    assert a.num_frames == b.num_frames
    np.testing.assert_array_equal(a.t_start, b.t_start)
    np.testing.assert_array_equal(a.t_end, b.t_end)
    times = np.arange(a.num_frames) / mdl.FPS
    np.testing.assert_array_equal(a.targets(times), b.targets(times))


def test_pauses_set_the_still_time_between_actions():
    labels = ("RAR90", "RAL90", "BOD", "BOU")
    default = act.build_schedule(labels, 2.5, "fixed")
    one = act.build_schedule(labels, 2.5, "fixed", 0.25)
    each = act.build_schedule(labels, 2.5, "fixed", [0.0, 2.0, 0.5])
    np.testing.assert_allclose(one.t_start[1:] - one.t_end[:-1], 0.25)
    np.testing.assert_allclose(each.t_start[1:] - each.t_end[:-1], [0.0, 2.0, 0.5])
    # the actions themselves are the same, only moved in time
    np.testing.assert_allclose(each.t_end - each.t_start, default.t_end - default.t_start)
    _assert_same_schedule(act.build_schedule(labels, 2.5, "fixed", 1.0), default)
    with pytest.raises(InputError, match="4 actions need 3 pauses, got 2"):
        act.build_schedule(labels, 2.5, "fixed", [1.0, 1.0])
    with pytest.raises(InputError, match="a pause must be a number of seconds >= 0, got -1.0"):
        act.build_schedule(labels, 2.5, "fixed", [1.0, -1.0, 1.0])
    with pytest.raises(InputError, match="the 'fluid' group has none"):
        act.build_schedule(labels, 2.5, "fluid", 0.5)
    for huge in (1200.0, 1e308):  # an hour's cap, and a pause whose sum overflows
        with pytest.raises(InputError, match=r"the episode would last .* s, more than 3600 s"):
            act.build_schedule(labels, 2.5, "fixed", huge)


def test_spec_pauses_are_seeded_and_keep_the_default_keys():
    base = EpisodeSpec(act.ACTION_LABELS, 2.5, "fixed", seed=3, noise=0.01)
    assert "pause" not in base.to_json() and base.pauses() is None
    # a spec written before the pause fields existed reads back as the same spec, with the same key
    old = json.loads(base.to_json())
    assert EpisodeSpec.from_json(json.dumps(old)) == base
    _assert_same_schedule(EpisodeSpec(act.ACTION_LABELS, 2.5, "fixed", pause=1.0).schedule(),
                          base.schedule())
    spread = EpisodeSpec(act.ACTION_LABELS, 2.5, "fixed", seed=3, pause=0.25, pause_max=2.0)
    gaps = spread.pauses()
    assert gaps.shape == (29,) and gaps.min() >= 0.25 and gaps.max() <= 2.0 and gaps.std() > 0.3
    np.testing.assert_array_equal(gaps, spread.pauses())
    assert not np.array_equal(gaps, dataclasses.replace(spread, seed=4).pauses())
    sch = spread.schedule()
    np.testing.assert_allclose(sch.t_start[1:] - sch.t_end[:-1], gaps)
    # the seed shapes the motion now, so the cached clean episode keeps it; noise alone does not
    assert spread.clean().seed == 3 and EpisodeSpec.from_json(spread.to_json()) == spread
    assert base.clean().seed == 0
    assert spread.key() != dataclasses.replace(spread, seed=4).key()


def test_per_action_speeds_and_a_seeded_speed_range():
    labels = ("RAR90", "RAL90", "BOD", "BOU")
    slow, fast = act.build_schedule(labels, 1.0, "fixed"), act.build_schedule(labels, 4.0, "fixed")
    mixed = act.build_schedule(labels, [1.0, 4.0, 4.0, 1.0], "fixed")
    np.testing.assert_allclose(mixed.t_end - mixed.t_start, [
        (slow.t_end - slow.t_start)[0], (fast.t_end - fast.t_start)[1], (fast.t_end - fast.t_start)[2],
        (slow.t_end - slow.t_start)[3]])
    _assert_same_schedule(act.build_schedule(labels, [2.5] * 4, "fixed"), act.build_schedule(labels, 2.5, "fixed"))
    _assert_same_schedule(act.build_schedule(labels, np.float32(2.5), "fixed"),
                          act.build_schedule(labels, 2.5, "fixed"))
    with pytest.raises(InputError, match="4 actions need 1 or 4 speeds, got 3"):
        act.build_schedule(labels, [1.0, 2.0, 3.0], "fixed")
    with pytest.raises(InputError, match="speed must be a positive number of rad/s, got -1"):
        act.build_schedule(labels, [1.0, -1.0, 1.0, 1.0], "fixed")
    spec = EpisodeSpec(act.ACTION_LABELS, 1.0, "fluid", seed=5, speed_max=4.0)
    v = spec.speeds()
    assert v.shape == (30,) and v.min() >= 1.0 and v.max() <= 4.0 and v.std() > 0.5
    assert not np.array_equal(v, dataclasses.replace(spec, seed=6).speeds())
    np.testing.assert_allclose(spec.schedule().peak_speeds()[[0, 1, 24]], v[[0, 1, 24]])  # RAR180, RAL180, BOD
    assert spec.clean().seed == 5 and EpisodeSpec.from_json(spec.to_json()) == spec
    assert "speed_max" not in EpisodeSpec(act.ACTION_LABELS, 1.0, "fluid").to_json()
    with pytest.raises(InputError, match="speed_max 0.5 rad/s is below speed 1 rad/s"):
        EpisodeSpec(act.ACTION_LABELS, 1.0, "fluid", speed_max=0.5)


def test_shuffle_keeps_pairs_in_order_and_is_seeded():
    a = act.shuffled_units(3)
    assert sorted(a) == sorted(act.ACTION_LABELS) and a != act.ACTION_LABELS
    assert a == act.shuffled_units(3) and a != act.shuffled_units(4)
    for up, down in act.PAIRS.items():
        assert a.index(down) == a.index(up) + 1
    act.build_schedule(a, 1.0, "fluid")  # every action starts from the pose it expects


@pytest.mark.parametrize("labels, match", [
    ((), "empty"), (("RAR180", "XYZ"), "unknown action 'XYZ'; valid labels: RAR180,RAL180"),
    (("RAL180",), "put RAR180 before it"), (("RAR180", "RAR180"), "expects ShoulderR=0.000"),
    (("RAR180", "LAR180", "BAR180"), r"at 3.142 \(RAR180 at position 1 left it there: put RAL180 before BAR180\)"),
])
def test_bad_schedules(labels, match):
    with pytest.raises(InputError, match=match):
        act.build_schedule(labels, 1.0, "fixed")


@pytest.mark.parametrize("speed", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_speed(speed):
    with pytest.raises(InputError, match="speed"):
        EpisodeSpec(("RAR90", "RAL90"), speed, "fixed")


def test_static_balance_of_the_tuned_poses(scene):
    """Bow and kick constants put the static centre of mass over the support (within 3 mm)."""
    idx = mdl.Indices(scene)
    data = mujoco.MjData(scene)

    def com_offset(pose, soles):
        data.qpos[:] = scene.qpos0
        data.qpos[idx.qpos] = pose
        mujoco.mj_kinematics(scene, data)
        mujoco.mj_comPos(scene, data)
        centre = data.geom_xpos[soles].mean(axis=0)
        rot = data.geom_xmat[soles[0]].reshape(3, 3)
        return (rot.T @ (data.subtree_com[idx.torso] - centre))[:2]

    lib = act.library()
    bow = _sweep(lib["BOD"])[-1]
    assert np.abs(com_offset(bow, idx.soles)).max() < 3e-3
    for label, support in (("RKE", idx.soles[1:]), ("LKE", idx.soles[:1])):
        for pose in _sweep(lib[label])[2:4]:   # foot lifted, kick extended
            assert np.abs(com_offset(pose, support)).max() < 3e-3, label


# --- noise and files -------------------------------------------------------------------------------

def test_sensor_noise():
    frames = np.full((20, 120, 160), 128, np.uint8)
    noisy = add_sensor_noise(frames, 0.02, seed=1)
    assert noisy.dtype == np.uint8
    assert abs((noisy.astype(float) - 128).std() / 255 - 0.02) < 0.001
    np.testing.assert_array_equal(noisy, add_sensor_noise(frames, 0.02, seed=1))
    assert not np.array_equal(noisy, add_sensor_noise(frames, 0.02, seed=2))
    np.testing.assert_array_equal(add_sensor_noise(frames, 0.0, seed=1), frames)
    assert add_sensor_noise(np.full((1, 4, 4), 255, np.uint8), 0.5, 0).max() == 255  # clipped
    with pytest.raises(InputError):
        add_sensor_noise(frames, -0.1, 0)


def test_sensor_noise_drawn_in_chunks_is_one_draw(monkeypatch):
    """A few frames at a time (a long episode at 640×480) gives the values of the whole draw."""
    from selfimitate_jax.sim import render

    frames = np.random.default_rng(3).integers(0, 256, (7, 12, 16), dtype=np.uint8)
    whole = frames.astype(np.float32) / 255.0 + np.random.default_rng(5).normal(
        0.0, 0.03, frames.shape).astype(np.float32)
    want = np.clip(np.rint(whole * 255.0), 0, 255).astype(np.uint8)
    np.testing.assert_array_equal(add_sensor_noise(frames, 0.03, seed=5), want)
    monkeypatch.setattr(render, "NOISE_CHUNK", 2 * 12 * 16 + 5)  # two frames at a time, the last alone
    np.testing.assert_array_equal(add_sensor_noise(frames, 0.03, seed=5), want)


def _fake_episode(num_frames=12):
    rng = np.random.default_rng(0)
    spec = EpisodeSpec(("RAR90", "RAL90"), 2.5, "fluid", seed=4, noise=0.01)
    return Episode(
        frames=rng.integers(0, 255, (num_frames, 120, 160), dtype=np.uint8),
        joints=rng.normal(size=(num_frames, 20)).astype(np.float32), labels=("RAR90", "RAL90"),
        starts=np.array([2, 6]), ends=np.array([5, 9]), fps=30.0, spec=spec,
        commanded=np.zeros((num_frames, 20), np.float32), moving=np.zeros(num_frames, bool),
        qpos=np.zeros((num_frames, 27), np.float32), torso_height=np.zeros(num_frames, np.float32),
        torso_tilt=np.zeros(num_frames, np.float32))


def test_npz_round_trip(tmp_path):
    ep = _fake_episode()
    path = save_episode(ep, tmp_path / "ep.npz")
    with np.load(path, allow_pickle=False) as z:
        assert z["frames"].dtype == np.uint8 and z["frames"].shape == (12, 120, 160)
        assert z["joints"].dtype == np.float32 and list(z["labels"]) == ["RAR90", "RAL90"]
        assert float(z["fps"]) == 30.0 and z["starts"].dtype.kind == "i"
    back = load_episode(path)
    assert back.spec == ep.spec and back.labels == ep.labels
    for key in ("frames", "joints", "starts", "ends", "qpos"):
        np.testing.assert_array_equal(getattr(back, key), getattr(ep, key))
    assert [p.name for p in tmp_path.iterdir()] == ["ep.npz"]   # no temporary file left


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", broken)
    with pytest.raises(OSError):
        save_episode(_fake_episode(), tmp_path / "ep.npz")
    assert list(tmp_path.iterdir()) == []


def test_load_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_episode(tmp_path / "nope.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(InputError, match="cannot read"):
        load_episode(bad)
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(InputError, match="cannot read"):
        load_episode(tmp_path / "other.npz")
    # a rate that cannot be one (it was taken as float(fps) whatever it was)
    with np.load(save_episode(_fake_episode(), tmp_path / "ep.npz"), allow_pickle=False) as z:
        arrays = dict(z)
    np.savez(tmp_path / "nan_fps.npz", **{**arrays, "fps": np.float64("nan")})
    with pytest.raises(InputError, match="'fps' must be one positive number, got nan"):
        load_episode(tmp_path / "nan_fps.npz")


def test_spec_key_is_stable_and_distinguishes():
    a = EpisodeSpec(act.ACTION_LABELS, 1.0, "fixed")
    assert a.key() == EpisodeSpec(list(act.ACTION_LABELS), 1, "fixed").key()
    keys = {a.key(), EpisodeSpec(act.ACTION_LABELS, 2.5, "fixed").key(),
            EpisodeSpec(act.ACTION_LABELS, 1.0, "fluid").key(),
            EpisodeSpec(act.ACTION_LABELS, 1.0, "fixed", noise=0.01).key(),
            EpisodeSpec(act.ACTION_LABELS, 1.0, "fixed", seed=1, shuffle=True).key()}
    assert len(keys) == 5
    assert EpisodeSpec(act.ACTION_LABELS, 1.0, "fixed", noise=0.01).clean().key() == a.key()


def test_spec_key_changes_with_the_simulator_version(monkeypatch):
    """A cached episode is what one simulator release made of the spec: another release misses the cache."""
    from selfimitate_jax.sim import episode as ep_mod

    spec = EpisodeSpec(act.ACTION_LABELS, 1.0, "fixed")
    before = spec.key()
    real = ep_mod._version
    monkeypatch.setattr(ep_mod, "_version", lambda d: "0.0.0" if d == "mujoco-mjx" else real(d))
    assert spec.key() != before
    monkeypatch.setattr(ep_mod, "_version", real)
    assert spec.key() == before
