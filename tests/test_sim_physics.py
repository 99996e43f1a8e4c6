"""Physics of the demonstration: balance in every action at every speed, MJX vs the C engine, vmap vs a
loop, and the rendered frames against the ground truth.

Which engine checks what: the 90 (action, speed) balance cases run on MuJoCo's C engine
(``mujoco.rollout``, seconds), because MJX on a CPU would take minutes; MJX is held to the C engine on
one multi-action episode (:data:`QPOS_TOL`), which is what carries the balance result over to MJX.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from selfimitate_jax.sim import actions as act
from selfimitate_jax.sim import model as mdl
from selfimitate_jax.sim.episode import EpisodeSpec, make_episode, torso_pose
from selfimitate_jax.sim.render import render_frames
from selfimitate_jax.sim.rollout import rollout_batch_mjx, rollout_c

# Stated bounds.
MIN_TORSO_HEIGHT = 0.25      # m (standing 0.341, deepest squat 0.270)
MAX_TILT = math.radians(5)   # torso tilt outside bows
BOW_LEAN = -(act.BOW_HIP + act.BOW_ANKLE)  # rad: the torso's intended forward lean at the bottom of a bow
MAX_BOW_EXCESS = math.radians(3)
MAX_SOLE_TILT = math.radians(2)
MAX_SLIDE = 0.005            # m, support sole drift over the episode
TARGET_TOL = 0.03            # rad, joint error after the 1 s hold that follows each action
TRACK_TOL = 0.08             # rad, joint error while moving
QPOS_TOL = 2e-3              # MJX (float32) vs C (float64), any qpos entry, whole episode

# Episodes for the MJX checks: one of each family (arms lateral / sagittal, squat, kick), and a short one.
SHORT = EpisodeSpec(("RAR90", "RAL90", "RRAF90", "LRAF90", "SQD", "SQU", "RKE"), 1.0, "fixed")
OTHER = EpisodeSpec(("BOD", "BOU"), 4.0, "fluid")


def _with_prerequisite(label):
    return [k for k, v in act.PAIRS.items() if v == label] + [label]


@pytest.fixture(scope="module")
def scene():
    model = mdl.load_model()
    qpos0, qvel0 = mdl.settled_state(model, act.standing_pose())
    return model, qpos0, qvel0


@pytest.fixture(scope="module")
def balance_runs(scene):
    """All 30 actions × 3 speeds on the C engine, as one batched ``mujoco.rollout``."""
    model, qpos0, qvel0 = scene
    cases = [(label, speed) for label in act.ACTION_LABELS for speed in act.SPEEDS]
    schedules = [act.build_schedule(_with_prerequisite(l), s, "fixed") for l, s in cases]
    ctrls = [act.control_targets(s, model.opt.timestep, mdl.STEPS_PER_FRAME) for s in schedules]
    longest = max(len(c) for c in ctrls)
    batch = np.stack([np.concatenate([c, np.repeat(c[-1:], longest - len(c), 0)]) for c in ctrls])
    qpos = rollout_c(model, qpos0, qvel0, batch)
    return cases, schedules, [q[: s.num_frames] for q, s in zip(qpos, schedules)]


def _soles(model, qpos_seq):
    idx = mdl.Indices(model)
    data = mujoco.MjData(model)
    xy, tilt = [], []
    for q in qpos_seq:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        xy.append(data.geom_xpos[idx.soles, :2].copy())
        tilt.append(np.arccos(np.clip(data.geom_xmat[idx.soles, 8], -1, 1)))
    return np.array(xy), np.array(tilt)


def test_every_action_at_every_speed_stays_up_and_reaches_its_targets(scene, balance_runs):
    model, _, _ = scene
    idx = mdl.Indices(model)
    failures = []
    for (label, speed), sch, qpos in zip(*balance_runs):
        height, tilt = torso_pose(model, qpos)
        xy, sole_tilt = _soles(model, qpos)
        bow = label in ("BOD", "BOU")
        max_tilt = BOW_LEAN + MAX_BOW_EXCESS if bow else MAX_TILT
        support = {"RKE": [1], "LKE": [0]}.get(label, [0, 1])
        joints = qpos[:, idx.qpos]
        times = np.arange(sch.num_frames) / mdl.FPS
        cmd = sch.targets(times)
        slide = np.abs(xy[:, support] - xy[0, support]).max()
        checks = {
            "height": height.min() >= MIN_TORSO_HEIGHT,
            "tilt": tilt.max() <= max_tilt,
            "sole tilt": sole_tilt[:, support].max() <= MAX_SOLE_TILT,
            "slide": slide <= MAX_SLIDE,
            "feet back": np.abs(xy[-1] - xy[0]).max() <= MAX_SLIDE,
            "target": np.abs(joints[-1] - cmd[-1]).max() <= TARGET_TOL,
            "tracking": np.abs(joints - cmd).max() <= TRACK_TOL,
        }
        # each action of the episode reached its pose by the end of the hold after it
        for end in sch.t_end:
            k = min(int(round((end + act.FIXED_PAUSE) * mdl.FPS)) - 1, sch.num_frames - 1)
            checks["target"] &= np.abs(joints[k] - cmd[k]).max() <= TARGET_TOL
        bad = [name for name, ok in checks.items() if not ok]
        if bad:
            failures.append((label, speed, bad, round(math.degrees(tilt.max()), 1),
                             round(float(height.min()), 3), round(float(slide) * 1000, 1)))
    assert not failures, failures


@pytest.fixture(scope="module")
def mjx_runs(scene):
    """SHORT and OTHER through MJX: as one padded vmapped batch and one at a time (batch of 1)."""
    model, qpos0, qvel0 = scene
    schedules = [SHORT.schedule(), OTHER.schedule()]
    rows = [act.control_targets(s, model.opt.timestep, mdl.STEPS_PER_FRAME)
            .reshape(s.num_frames - 1, mdl.STEPS_PER_FRAME, model.nu) for s in schedules]
    longest = max(len(r) for r in rows)
    ctrl = np.stack([np.concatenate([r, np.repeat(r[-1:], longest - len(r), 0)]) for r in rows])
    valid = np.stack([np.arange(longest) < len(r) for r in rows])
    batched = rollout_batch_mjx(model, qpos0, qvel0, ctrl, valid)
    twins = rollout_batch_mjx(model, qpos0, qvel0, ctrl[[0, 0]], valid[[0, 0]])
    single = [rollout_batch_mjx(model, qpos0, qvel0, r[None], np.ones((1, len(r)), bool))[0]
              for r in rows]
    return schedules, rows, batched, single, twins


# A batch-of-1 program and a batch-of-2 program round float32 differently (XLA vectorises them
# differently); over 800 frames of contact dynamics that grows to ~3e-4 (measured), so the loop is held
# to VMAP_TOL, half the MJX-vs-C tolerance. Within one compiled program the rows must match exactly.
VMAP_TOL = 1e-3


@pytest.mark.lenient_promotion
def test_vmap_over_episodes_equals_a_loop(mjx_runs):
    schedules, _, batched, single, twins = mjx_runs
    for b, (sch, alone) in enumerate(zip(schedules, single)):
        assert alone.shape[0] == sch.num_frames
        np.testing.assert_allclose(batched[b, : sch.num_frames], alone, atol=VMAP_TOL)
        # padding holds the last valid state
        np.testing.assert_array_equal(batched[b, sch.num_frames:], np.broadcast_to(
            batched[b, sch.num_frames - 1], batched[b, sch.num_frames:].shape))
    # episodes in one batch do not interact: SHORT beside itself gives the rows it gives beside OTHER
    np.testing.assert_array_equal(twins[0], twins[1])
    np.testing.assert_array_equal(batched[0], twins[0])


@pytest.mark.lenient_promotion
def test_a_process_in_64_bit_mode_gets_the_same_rollout(scene, mjx_runs):
    # MJX 4.1 fails under jax_enable_x64 (a scan carry TypeError: contact geoms int32 in, int64 out);
    # the package runs its MJX programs in 32 bits (runtime.mjx_scope), the same program and bits.
    import jax

    model, qpos0, qvel0 = scene
    schedules, rows, batched, _, _ = mjx_runs
    longest = max(len(r) for r in rows)
    ctrl = np.stack([np.concatenate([r, np.repeat(r[-1:], longest - len(r), 0)]) for r in rows])
    valid = np.stack([np.arange(longest) < len(r) for r in rows])
    with jax.enable_x64(True):
        again = rollout_batch_mjx(model, qpos0, qvel0, ctrl, valid)
        assert jax.config.jax_enable_x64  # the scope is left as it was
    np.testing.assert_array_equal(again, batched)


@pytest.mark.lenient_promotion
def test_mjx_agrees_with_the_c_engine(scene, mjx_runs):
    model, qpos0, qvel0 = scene
    schedules, rows, _, single, _ = mjx_runs
    for sch, r, mjx_qpos in zip(schedules, rows, single):
        c_qpos = rollout_c(model, qpos0, qvel0, r.reshape(-1, model.nu))
        err = np.abs(mjx_qpos - c_qpos).max()
        assert err < QPOS_TOL, (sch.labels, err)
        assert np.isfinite(mjx_qpos).all()


def frame_motion(frames):
    """Mean absolute grey-level change between consecutive frames, ``(T - 1,)``."""
    f = frames.astype(np.float32)
    return np.abs(np.diff(f, axis=0)).mean(axis=(1, 2))


SETTLE = 15  # frames after a commanded end that may still sway (0.5 s)


def check_frames_follow_ground_truth(episode):
    """Frames move during every action and are still in the pauses (returns the visible start lags).

    Still frames: commanded velocity zero and more than SETTLE frames after the last action's end.
    Required: the opening stillness is exactly still (< 0.005 grey levels); every still frame changes
    less than 0.03 grey levels; each action's mean change over its frames is at least twice the largest
    still change; and motion above that still level is visible within 6 frames of each start.
    """
    d = frame_motion(episode.frames)
    still = np.ones(len(d), dtype=bool)
    for s, e in zip(episode.starts, episode.ends):
        still[max(s - 1, 0): e + 1 + SETTLE] = False
    assert d[: episode.starts[0] - 1].max() < 0.005
    still_max = d[still].max()
    assert still_max < 0.03, still_max
    lags = []
    for label, s, e in zip(episode.labels, episode.starts, episode.ends):
        assert d[s - 1: e + 1].mean() >= 2 * still_max, (label, d[s - 1: e + 1].mean(), still_max)
        visible = np.nonzero(d[s - 1: s + 6] > still_max)[0]
        assert len(visible), label
        lags.append(int(visible[0]))
    return lags


@pytest.mark.lenient_promotion
def test_rendered_frames_move_in_actions_and_rest_in_pauses(scene, mjx_runs):
    model, _, _ = scene
    schedules, _, _, single, _ = mjx_runs
    frames = render_frames(model, single[0])
    assert frames.shape == (schedules[0].num_frames, 120, 160) and frames.dtype == np.uint8
    episode = make_episode(model, SHORT, schedules[0], single[0], frames)
    lags = check_frames_follow_ground_truth(episode)
    assert max(lags) <= 6


@pytest.mark.slow
@pytest.mark.lenient_promotion
def test_full_table_3_episode_frames_follow_ground_truth():
    """The acceptance episode: ``--actions all --speed 1.0 --group fixed`` (cached after one run)."""
    from selfimitate_jax.sim import simulate

    episode = simulate(EpisodeSpec(act.ACTION_LABELS, 1.0, "fixed"), progress=False)
    assert episode.num_frames == act.build_schedule(act.ACTION_LABELS, 1.0, "fixed").num_frames
    check_frames_follow_ground_truth(episode)
    assert np.degrees(episode.torso_tilt).max() < np.degrees(BOW_LEAN + MAX_BOW_EXCESS)
