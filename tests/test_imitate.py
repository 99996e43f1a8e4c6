"""Imitation: generation from hand-made models, mirror mapping, time normalisation, scoring helpers,
the recognition rule, and imitation error against vigilance ρ on a small grid."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from selfimitate_jax import hmm as hmm_lib
from selfimitate_jax import imitate as im
from selfimitate_jax.errors import InputError
from selfimitate_jax.reference import imitate as ref


def _hand_made(durations, means, capacity=6, skip=None):
    """A left-to-right HMM visiting its states in order; state i stays ``durations[i]`` frames on average.

    ``skip = (i, j, p)`` adds a weaker forward edge i → j of probability p (the greedy chain must ignore it).
    """
    k = len(durations)
    d = means.shape[1]
    a = np.zeros((capacity, capacity))
    for i, dur in enumerate(durations):
        stay = 1.0 - 1.0 / dur
        a[i, i] = stay
        if i + 1 < k:
            a[i, i + 1] = 1.0 - stay
    if skip is not None:
        i, j, p = skip
        a[i, i + 1] -= p
        a[i, j] = p
    pi = np.zeros(capacity)
    pi[0] = 1.0
    m = np.zeros((capacity, d))
    m[:k] = means
    active = np.arange(capacity) < k
    with np.errstate(divide="ignore"):
        h = hmm_lib.HMM(jnp.asarray(np.log(pi), jnp.float32), jnp.asarray(np.log(a), jnp.float32),
                        jnp.asarray(m, jnp.float32),
                        jnp.broadcast_to(jnp.eye(d, dtype=jnp.float32) * 0.01, (capacity, d, d)),
                        jnp.asarray(active))
    return h, pi, a, m


MEANS = np.array([[0.0, 1.0], [1.0, 1.0], [1.0, -2.0]])


def test_expected_generation_follows_the_hand_made_chain():
    durations = (4.0, 10.0, 6.0)
    h, pi, a, m = _hand_made(durations, MEANS, skip=(0, 2, 0.05))
    cfg = im.ImitateConfig(max_frames=32)
    g = jax.jit(lambda x: im.generate_targets(cfg, x))(h)
    targets, valid = np.asarray(g.targets), np.asarray(g.valid)
    # Expected stays 1/(1 − a_ii) = 4 + 10 + 6 (the weaker 0 → 2 skip is not the most likely move).
    assert float(g.duration) == pytest.approx(20.0, abs=1e-3)
    assert valid.sum() == 20 and valid[:20].all()
    # By hand: the means are reached at the middles of the stays (frames 2, 9, 17), joined linearly,
    # held outside; frame k is at time k + 1/2.
    t = np.arange(20) + 0.5
    want = np.stack([np.interp(t, [2.0, 9.0, 17.0], MEANS[:, d]) for d in range(2)], axis=1)
    np.testing.assert_allclose(targets[:20], want, atol=1e-5)
    np.testing.assert_allclose(targets[:20], ref.expected_motion(pi, a, m), atol=1e-5)
    # ... which is hmm.generate's motion (Fig. 11) sampled once per frame.
    np.testing.assert_allclose(targets[:20], np.asarray(hmm_lib.generate(h, 20)), atol=1e-5)
    # Padding holds the last valid target.
    np.testing.assert_allclose(targets[20:], np.repeat(targets[19:20], 12, axis=0))


def test_occupancy_is_frames_per_visiting_segment():
    """A node that only some of the model's segments visited (a fragment's node) keeps its full stay."""
    import jax.numpy as jnp

    from selfimitate_jax import library

    cfg = library.LibraryConfig(num_models=2, tgarm=library.tgarm.TGARMConfig(capacity=3, dim=2))
    st = library.init(cfg)
    st = st._replace(tgarm=st.tgarm._replace(counts=jnp.asarray([[20.0, 10.0, 0.0], [6.0, 6.0, 6.0]])),
                     num_seen=jnp.asarray([2, 3], jnp.int32),
                     visits=jnp.asarray([[2, 1, 0], [3, 3, 3]], jnp.int32))
    np.testing.assert_allclose(np.asarray(im.occupancy(st, [0, 1])), [[10.0, 10.0, 0.0], [2.0, 2.0, 2.0]])


def test_generation_with_occupancy_stays():
    h, pi, a, m = _hand_made((4.0, 10.0, 6.0), MEANS)
    occ = np.array([3.0, 5.0, 8.0, 0.0, 0.0, 0.0])      # frames per segment won by each node
    g = im.generate_targets(im.ImitateConfig(max_frames=32), h, jnp.asarray(occ, jnp.float32))
    assert float(g.duration) == pytest.approx(16.0) and int(np.asarray(g.valid).sum()) == 16
    t = np.arange(16) + 0.5
    want = np.stack([np.interp(t, [1.5, 5.5, 12.0], MEANS[:, d]) for d in range(2)], axis=1)
    np.testing.assert_allclose(np.asarray(g.targets)[:16], want, atol=1e-5)
    np.testing.assert_allclose(np.asarray(g.targets)[:16], ref.expected_motion(pi, a, m, occ), atol=1e-5)


def test_generation_cut_at_max_frames_and_batched_equals_loop():
    h1, *_ = _hand_made((4.0, 10.0, 6.0), MEANS)
    h2, *_ = _hand_made((30.0, 30.0, 30.0), MEANS[::-1].copy())
    cfg = im.ImitateConfig(max_frames=48)
    batch = jax.tree.map(lambda *x: jnp.stack(x), h1, h2)
    out = im.generate_batch(cfg, batch)
    assert out.targets.shape == (2, 48, 2)
    np.testing.assert_allclose(np.asarray(out.duration), [20.0, 90.0], atol=1e-3)
    assert np.asarray(out.valid).sum(axis=1).tolist() == [20, 48]      # the second is cut at max_frames
    for i, h in enumerate((h1, h2)):
        one = im.generate_targets(cfg, h)                               # eager
        np.testing.assert_allclose(np.asarray(out.targets[i]), np.asarray(one.targets), atol=1e-5)
        assert np.array_equal(np.asarray(out.valid[i]), np.asarray(one.valid))


def test_sampled_generation_moves_left_to_right_through_state_means():
    h, *_ = _hand_made((3.0, 5.0, 4.0), MEANS)
    cfg = im.ImitateConfig(max_frames=40, method="sample")
    g = im.generate_targets(cfg, h, key=jax.random.key(3))
    tg = np.asarray(g.targets)[: int(np.asarray(g.valid).sum())]
    assert len(tg) == 12
    states = [int(np.argmin(np.abs(MEANS - row).sum(1))) for row in tg]
    np.testing.assert_allclose(tg, MEANS[states], atol=1e-6)       # every frame emits a state's mean
    assert states[0] == 0 and np.all(np.diff(states) >= 0)        # left to right, from the start state
    assert int(g.chain_states) == len(set(states))                # the states its frames pass
    short = im.generate_targets(cfg, h, key=jax.random.key(1))    # a path that ends in the second state
    rows = np.asarray(short.targets)[: int(np.asarray(short.valid).sum())]
    passed = {int(np.argmin(np.abs(MEANS - row).sum(1))) for row in rows}
    assert int(short.chain_states) == len(passed) == 2            # (the expected chain's count was 3)
    expected = im.generate_targets(im.ImitateConfig(max_frames=40), h)
    assert int(expected.chain_states) == 3                        # the hand-made chain's three
    with pytest.raises(InputError, match="PRNG key"):
        im.generate_targets(cfg, h)
    with pytest.raises(InputError, match="method"):
        im.ImitateConfig(method="viterbi")


def test_resample_matches_reference_and_vmaps():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 3)).astype(np.float32)
    for n in (2, 7, 50):
        got = np.asarray(im.resample(jnp.asarray(x), n, 16))
        np.testing.assert_allclose(got, ref.resample(x[:n], 16), atol=1e-5)
    ns = jnp.asarray([5, 13, 50])
    batched = jax.jit(jax.vmap(lambda n: im.resample(jnp.asarray(x), n, 16)))(ns)
    for i, n in enumerate([5, 13, 50]):
        np.testing.assert_allclose(np.asarray(batched[i]), ref.resample(x[:n], 16), atol=1e-5)
    # A motion played at another speed has (nearly) no error after resampling.
    slow = np.sin(np.linspace(0, math.pi, 90))[:, None]
    fast = np.sin(np.linspace(0, math.pi, 30))[:, None]
    assert float(im.normalised_mse(slow, 90, fast, 30, 64)) < 1e-4
    assert float(im.normalised_mse(slow, 90, -fast, 30, 64)) > 0.3


def test_physics_controls_interpolate_then_hold():
    targets = np.zeros((2, 5, 1))
    targets[0, :3, 0] = [0.0, 1.0, 3.0]
    targets[1, :, 0] = [0.0, 2.0, 4.0, 6.0, 8.0]
    ctrl, valid = im.physics_controls(targets, np.array([3, 5]), 4, 2, 9)
    assert ctrl.shape == (2, 8, 4, 1) and valid.shape == (2, 8)
    np.testing.assert_allclose(ctrl[0, 0, :, 0], [0.0, 0.25, 0.5, 0.75])
    np.testing.assert_allclose(ctrl[0, 1, :, 0], [1.0, 1.5, 2.0, 2.5])
    np.testing.assert_allclose(ctrl[0, 2:, :, 0], 3.0)               # held after the motion
    assert valid[0].tolist() == [True] * 4 + [False] * 4            # 2 motion steps + 2 tail frames
    assert valid[1].tolist() == [True] * 6 + [False] * 2
    with pytest.raises(InputError, match="shorter"):
        im.physics_controls(targets, np.array([3, 5]), 4, 2, 6)


def test_match_models_majority_label():
    models = np.array([0, 0, 1, 1, 1, 2, -1, 2, 3])
    labels = ["A", "B", "B", "B", "A", "A", "C", "", "B"]
    # model 0: A/B tie → first in sorted order (A); 1: B (2 of them); 2: A; 3: B (1). A is held by
    # models 0 and 2 with one segment each → the first; B by 1 (2 segments) and 3 (1) → 1; C by none.
    assert im.match_models(models, labels) == {"A": 0, "B": 1}
    with pytest.raises(InputError, match="labels"):
        im.match_models(models, labels[:-1])


def test_recognise_action_votes_then_mean_score():
    ninf = -np.inf
    # Three demonstrations: two recognised as model 1, one as model 2 (slot 3 empty).
    rec = im.recognise_action([[0.0, 5.0, 1.0, ninf], [0.0, 4.0, 3.0, ninf], [0.0, 1.0, 9.0, ninf]])
    assert (rec.model, rec.votes) == (1, 2) and rec.per_demo.tolist() == [1, 1, 2]
    assert rec.score == pytest.approx(10.0 / 3.0)            # mean of all three under model 1
    # A tie of votes goes to the higher mean score over all demonstrations (here the higher index) ...
    rec = im.recognise_action([[5.0, 1.0, ninf], [1.0, 6.0, ninf]])
    assert (rec.model, rec.votes, rec.score) == (1, 1, 3.5)
    rec = im.recognise_action([[6.0, 1.0, ninf], [1.0, 5.0, ninf]])
    assert (rec.model, rec.votes, rec.score) == (0, 1, 3.5)
    # ... and a demonstration no model explains (all −inf; NaN counts as −inf) does not vote.
    rec = im.recognise_action([[ninf, ninf], [np.nan, 2.0]])
    assert (rec.model, rec.votes) == (1, 1) and rec.per_demo.tolist() == [-1, 1] and rec.score == ninf
    empty = im.recognise_action(np.full((2, 3), ninf))
    assert empty.model == -1 and empty.votes == 0
    with pytest.raises(InputError, match="shape"):
        im.recognise_action(np.zeros((0, 3)))
    with pytest.raises(InputError, match="shape"):
        im.recognise_action(np.zeros(3))


# ------------------------------------------------------------------------------------------ mirror

@pytest.fixture(scope="module")
def scene():
    from selfimitate_jax.sim.model import load_model

    return load_model()


def test_mirror_map_swaps_sides_and_flips_yaw(scene):
    from selfimitate_jax.sim import JOINT_NAMES

    mm = im.mirror_map(scene)
    names = list(JOINT_NAMES)
    for j, n in enumerate(names):
        p = names[mm.perm[j]]
        if n in ("Neck", "Head"):
            assert p == n
        else:
            assert p[:-1] == n[:-1] and p[-1] != n[-1]
    # darwin_op.xml mirrors the left roll/yaw axes already, so only the neck pan flips.
    assert [names[j] for j in np.flatnonzero(mm.sign < 0)] == ["Neck"]
    q = np.random.default_rng(1).uniform(-0.5, 0.5, size=(4, 20))
    np.testing.assert_allclose(im.mirror_joints(im.mirror_joints(q, mm), mm), q)
    np.testing.assert_allclose(np.asarray(im.mirror_joints(jnp.asarray(q, jnp.float32), mm)),
                               im.mirror_joints(q, mm), atol=1e-6)


def test_mirrored_right_arm_raise_is_a_left_arm_raise(scene):
    from selfimitate_jax.sim import JOINT_NAMES

    mm = im.mirror_map(scene)
    j = {n: i for i, n in enumerate(JOINT_NAMES)}
    raise_r = np.zeros((1, 20))
    raise_r[0, j["ArmUpperR"]] = math.pi / 2                       # RAR90: right arm out to the side
    raise_l = np.zeros((1, 20))
    raise_l[0, j["ArmUpperL"]] = math.pi / 2
    np.testing.assert_allclose(im.mirror_joints(raise_r, mm), raise_l)
    pts_r = im.body_points(scene, raise_r)[0]
    pts_m = im.body_points(scene, im.mirror_joints(raise_r, mm))[0]
    assert pts_r[0, 1] < -0.2 and abs(pts_r[0, 2]) < 0.05            # right hand out at shoulder height
    assert pts_m[1, 1] > 0.2 and abs(pts_m[1, 2]) < 0.05             # ... mirrored: the left hand
    np.testing.assert_allclose(pts_m, im.reflect_points(pts_r), atol=1e-9)
    # Every joint at once, including the pelvis yaw/roll, foot roll and the neck: positions reflect.
    q = np.random.default_rng(2).uniform(-0.6, 0.6, size=(5, 20))
    np.testing.assert_allclose(im.body_points(scene, im.mirror_joints(q, mm)),
                               im.reflect_points(im.body_points(scene, q)), atol=1e-9)
    # The head camera (moved by the neck pan) reflects too; with the neck's sign left unflipped it
    # would not.
    neck = np.zeros((1, 20))
    neck[0, j["Neck"]] = 0.5
    cam = _camera_in_torso(scene, neck)
    np.testing.assert_allclose(_camera_in_torso(scene, im.mirror_joints(neck, mm)),
                               cam * np.array([1.0, -1.0, 1.0]), atol=1e-9)
    assert abs(cam[1]) > 0.01
    unflipped = im.MirrorMap(mm.perm, np.ones(20))
    assert not np.allclose(_camera_in_torso(scene, im.mirror_joints(neck, unflipped)),
                           cam * np.array([1.0, -1.0, 1.0]), atol=1e-3)
    # Flipping every roll and yaw joint by habit (a model whose left axes were not mirrored would need
    # it; ours does not) puts the left hand inside the body instead of out to the side.
    naive = np.where([n[:-1] in ("ArmUpper", "PelvY", "Pelv", "Foot") for n in JOINT_NAMES], -1.0, 1.0)
    wrong = im.body_points(scene, im.mirror_joints(raise_r, im.MirrorMap(mm.perm, naive * mm.sign)))[0]
    assert np.abs(wrong - im.reflect_points(pts_r)).max() > 0.1


def _camera_in_torso(model, q):
    import mujoco

    from selfimitate_jax.sim import Indices

    idx = Indices(model)
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    data.qpos[idx.qpos] = q[0]
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)      # camera poses are computed here, not by mj_kinematics
    cam = model.camera("demo/head_cam").id
    rot = data.xmat[idx.torso].reshape(3, 3)
    return (data.cam_xpos[cam] - data.xpos[idx.torso]) @ rot


# ------------------------------------------------------------------------------------------ ρ grid

def _demo_segments(labels, speed=1.0):
    """Commanded joint motions of some actions (the sim's schedule), one segment per action."""
    from selfimitate_jax.sim import FPS, build_schedule

    sch = build_schedule(labels, speed, "fixed")
    q = sch.targets(np.arange(sch.num_frames) / FPS)
    starts, ends = sch.frame_bounds()
    return [q[s:e + 1] for s, e in zip(starts, ends)]


def test_imitation_error_falls_as_rho_rises():
    from selfimitate_jax import library

    labels = ("RAR90", "RAL90", "SQD", "SQU")
    demos = _demo_segments(labels)
    segs, valid = library.segments_from_bounds(np.concatenate(demos), _bounds(demos))
    rhos = jnp.asarray([0.3, 0.7, 0.95], jnp.float32)
    cfg = library.default_config(num_models=8)
    params = library.make_params(rho=rhos, gamma=0.01)

    def learn(p):
        state, info = library.learn_segments(cfg, p, jnp.asarray(segs), jnp.asarray(valid))
        return state, info.model, info.node_overflow

    states, models, overflow = jax.jit(jax.vmap(learn))(params)
    assert int(np.asarray(overflow).sum()) == 0          # every frame learned at every ρ
    # Each action is performed by the model its demonstration is recognised as (the imitation rule).
    scores = np.asarray(jax.jit(jax.vmap(library.score_segments, in_axes=(0, None, None)))(
        states, jnp.asarray(segs), jnp.asarray(valid)))
    icfg = im.ImitateConfig(max_frames=128)
    errors = []
    for r in range(len(rhos)):
        ids = [im.recognise_action(scores[r, i:i + 1]).model for i in range(len(labels))]
        assert min(ids) >= 0
        state = jax.tree.map(lambda a: a[r], states)
        hmms = jax.tree.map(lambda *x: jnp.stack(x), *[library.model_hmm(state, m) for m in ids])
        g = im.generate_batch(icfg, hmms, im.occupancy(state, ids))
        errors.append(np.mean([float(im.normalised_mse(g.targets[i], g.valid[i].sum(), demos[i],
                                                       len(demos[i]), 64)) for i in range(len(labels))]))
    assert errors[0] > errors[1] > errors[2], errors
    assert errors[2] < 0.2 * errors[0], errors


def _bounds(demos):
    out, t = [], 0
    for d in demos:
        out.append((t, t + len(d) - 1))
        t += len(d)
    return out


# ------------------------------------------------------------------------------------------ physics

@pytest.mark.slow
@pytest.mark.lenient_promotion
def test_observer_executes_a_raise_and_its_mirror_in_mjx(scene):
    """The observer performs the commanded RAR90 motion and its mirror (one batched MJX rollout): it
    tracks the targets, stays upright, and raises the right (resp. left) hand out to the side."""
    demo = _demo_segments(("RAR90",), speed=2.5)[0]
    n = len(demo)
    cfg = im.ImitateConfig(max_frames=n)
    mm = im.mirror_map(scene)
    targets = np.stack([demo, im.mirror_joints(demo, mm)])
    ro = im.simulate_imitations(cfg, targets, np.ones((2, n), bool), model=scene)
    assert ro.qpos.shape[0] == 2 and ro.num_valid.tolist() == [n, n]
    import jax

    with jax.enable_x64(True):  # MJX in 32 bits also in a 64-bit process (runtime.mjx_scope): same bits
        np.testing.assert_array_equal(
            im.simulate_imitations(cfg, targets, np.ones((2, n), bool), model=scene).qpos, ro.qpos)
    from selfimitate_jax.sim.model import joints_of

    end = ro.start + int(ro.num_frames[0]) - 1
    for b in range(2):
        joints = joints_of(ro.qpos[b, : end + 1], scene)
        assert np.abs(joints[end] - targets[b, -1]).max() < 0.05            # settled on the last target
        tilt, height = im.upright_stats(scene, ro.qpos[b], end + 1)
        assert tilt < 10.0 and height > 0.95
    hands = [im.body_points(scene, joints_of(ro.qpos[b, end:end + 1], scene))[0] for b in range(2)]
    assert hands[0][0, 1] < -0.2 and hands[1][1, 1] > 0.2                   # right hand out; mirrored: left
    np.testing.assert_allclose(hands[1], im.reflect_points(hands[0]), atol=0.01)
    # Scored against the demonstration: self-imitation and mirror imitation both come out small.
    own = im.score(cfg, scene, ro.qpos[0], n, int(ro.num_frames[0]), ro.targets[0], [demo], start=ro.start)
    mirrored = im.score(cfg, scene, ro.qpos[1], n, int(ro.num_frames[1]), ro.targets[1], [demo], mirror=mm,
                        start=ro.start)
    for sc in (own, mirrored):
        assert sc.upright and sc.joint_mse < 5e-3 and sc.hand_error_cm < 3.0 and sc.foot_error_cm < 1.0
    # ... while scoring the mirrored motion as a self-imitation is far off (the hands are swapped).
    wrong = im.score(cfg, scene, ro.qpos[1], n, int(ro.num_frames[1]), ro.targets[1], [demo], start=ro.start)
    assert wrong.hand_error_cm > 10.0


def test_summary_names_the_actions_that_fell():
    from selfimitate_jax import imitate_run

    cases = (("RAR180", 0.01, True), ("RKE", 0.2, False), ("SQD", 0.03, False))
    rows = [{"label": lab, "agrees": True, "joint_mse": mse, "hand_error_cm": 1.0, "foot_error_cm": 0.5,
             "upright": up} for lab, mse, up in cases]
    s = imitate_run.summary(rows)
    assert s["upright"] == 1 and s["fallen"] == "RKE SQD"
    assert s["joint_mse_max"] == pytest.approx(0.2)
    assert imitate_run.upright_text(s) == "upright 1/3 (fell: RKE SQD)"
    assert imitate_run.summary(rows[:1])["fallen"] == ""
    assert imitate_run.upright_text(imitate_run.summary(rows[:1])) == "upright 1/1"


@pytest.mark.parametrize("blend", ["seen", "prior"])
def test_a_one_frame_branch_of_a_later_demonstration_does_not_cut_the_chain(blend):
    """Three demonstrations along a line, then a fourth that leaves it for one frame (a new node whose
    only way on is backward: a dead end of the left-to-right chain). The chain the model plays must
    still be the line (blend "seen"); with the release before's "prior" blend the dead end's entry edge
    keeps most of a0 and the chain takes it and stops (mixed_speeds' 4-frame motions)."""
    import dataclasses

    from selfimitate_jax import library

    n = 30
    line = np.stack([np.linspace(0.0, 1.0, n), np.zeros(n)], axis=1).astype(np.float32)
    branch = line.copy()
    branch[1] = (0.0, 0.3)
    demos = [line, line, line, branch]
    segs, valid = library.segments_from_bounds(np.concatenate(demos), _bounds(demos))
    cfg = dataclasses.replace(library.default_config(dim=2, num_models=2, capacity=32), blend=blend)
    params = library.make_params(rho=0.85, gamma=0.01, loglik_margin=-1e3)  # one model learns all four
    state, info = jax.jit(library.learn_segments, static_argnums=0)(cfg, params, jnp.asarray(segs),
                                                                     jnp.asarray(valid))
    assert np.asarray(info.model).tolist() == [0, 0, 0, 0]
    k = int(state.tgarm.num_active[0])
    dead_end = k - 1                                     # the branch frame's node, made last
    assert bool(info.new_nodes[3] == 1) and float(state.tgarm.means[0, dead_end, 1]) == pytest.approx(0.3)
    hmm = library.model_hmm(state, 0)
    states, stays = im.chain_durations(hmm, im.occupancy(state, jnp.asarray([0]))[0])
    chain = [int(s) for s in np.asarray(states) if s >= 0]
    a = np.exp(np.asarray(hmm.log_A))
    if blend == "seen":
        assert dead_end not in chain
        assert a[0, dead_end] < 0.05 and a[0, 1] > a[0, dead_end]
        assert float(np.sum(stays)) >= 0.8 * n           # the line's frames, not a few
    else:
        assert chain == [0, dead_end]
        assert a[0, dead_end] > a[0, 1]
        assert float(np.sum(stays)) < 0.25 * n
    # reproduce chain_lengths' reading of the same model: chain frames / mean demonstration frames
    from types import SimpleNamespace

    from selfimitate_jax.reproductions.chain_lengths import chain_ratios

    learned = SimpleNamespace(library=lambda g: state, labels=["LINE"] * 4, models=np.asarray(info.model)[None])
    episodes = [SimpleNamespace(starts=[0], ends=[n - 1], labels=["LINE"]) for _ in demos]
    ratio = chain_ratios(learned, episodes, ["LINE", "ABSENT"])
    assert list(ratio) == ["LINE"] and ratio["LINE"] == pytest.approx(float(np.sum(stays)) / n)
