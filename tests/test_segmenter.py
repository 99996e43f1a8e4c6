"""The online segmenter (selfimitate_jax.segmenter): one frame at a time, the same segments as the
whole-series path (Inc-KSFA's ζ, then boundaries.detect)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from selfimitate_jax import boundaries, frames, ksfa, segmenter

SMALL = ksfa.KSFAConfig(frame_size=(10, 8), capacity=16, rank=8, num_slow=3, lag=2)
SMALL_PARAMS = ksfa.make_params(sigma=0.15, admit=0.7)
# fixed values, not the calibrated defaults (which may change)
RULE = boundaries.make_params(tau=0.3, hysteresis=0.3, noise_gate=1.5, onset_gate=1.0, min_duration=3, min_gap=1,
                              join_gap=12, start_lead=0, reversal=-1.0)


def moving_blob(num=260, moves=((30, 70, 0.0, 5.0), (70, 110, 5.0, 1.0), (150, 200, 1.0, 6.0)),
                seed=0, size=(10, 8)):
    """A blob at rest, then moving (cosine ease) through the given (start, stop, from, to) moves:
    (h·w,) frames in [0, 1] with sensor noise. The first two moves meet without a pause."""
    w, h = size
    rng = np.random.default_rng(seed)
    pos = np.zeros(num)
    cur = moves[0][2]
    for t in range(num):
        for a, b, p0, p1 in moves:
            if a <= t <= b:
                cur = p0 + (p1 - p0) * (0.5 - 0.5 * np.cos(np.pi * (t - a) / (b - a)))
        pos[t] = cur
    yy, xx = np.mgrid[0:h, 0:w]
    img = 0.3 + 0.6 * np.exp(-((xx[None] - 2 - pos[:, None, None]) ** 2 + (yy[None] - h / 2) ** 2) / 4.5)
    img = img + rng.normal(0.0, 0.01, img.shape)
    return np.clip(img, 0, 1).reshape(num, -1).astype(np.float32)


def _whole_series(cfg, kparams, bparams, xs, valid):
    """The two-stage path: ζ over the episode, then the rule over ζ."""
    _, info = ksfa.run(cfg, kparams, jnp.asarray(xs), jnp.asarray(valid))
    binfo = boundaries.detect(info.zeta, jnp.asarray(valid), bparams)
    return np.asarray(info.zeta), binfo


def test_online_run_equals_zeta_then_detect():
    xs = moving_blob()
    valid = np.ones(len(xs), bool)
    state, info = segmenter.run(SMALL, SMALL_PARAMS, RULE, jnp.asarray(xs), jnp.asarray(valid))
    zeta, binfo = _whole_series(SMALL, SMALL_PARAMS, RULE, xs, valid)
    np.testing.assert_array_equal(np.asarray(info.ksfa.zeta), zeta)
    segs = segmenter.segments(info.decision, segmenter.finish(state))
    want, decided = boundaries.segments_from_info(binfo)
    assert len(want) >= 3 and np.asarray(info.decision.joined).any()  # the first two moves join
    assert segs == want
    # each decision is made at the frame detect reports as its decision time
    d = jax.tree.map(np.asarray, info.decision)
    starts_at = {int(d.start[t]): int(t) for t in np.nonzero(d.started)[0]}
    assert [starts_at[s] for s, _ in segs] == [a for a, _ in decided]
    assert np.all(d.start[d.started] <= np.nonzero(d.started)[0])  # a start is never in the future


def test_online_run_with_the_reversal_cue_equals_zeta_then_detect():
    """With the reversal rule on, the live path (the cue from each frame as it comes,
    boundaries.turn_step) gives the segments of ζ then detect with boundaries.motion_turn of the frames;
    the blob's first two moves turn back at frame 70."""
    xs = moving_blob()
    valid = np.ones(len(xs), bool)
    rule = RULE._replace(reversal=jnp.asarray(-0.5, RULE.tau.dtype))
    state, info = segmenter.run(SMALL, SMALL_PARAMS, rule, jnp.asarray(xs), jnp.asarray(valid))
    _, info_z = ksfa.run(SMALL, SMALL_PARAMS, jnp.asarray(xs), jnp.asarray(valid))
    binfo = boundaries.detect(info_z.zeta, jnp.asarray(valid), rule, boundaries.motion_turn(jnp.asarray(xs), SMALL.lag))
    assert segmenter.segments(info.decision, segmenter.finish(state)) == boundaries.segments_from_info(binfo)[0]
    assert float(boundaries.motion_turn(jnp.asarray(xs), SMALL.lag)[68:74].min()) < -0.5


def test_frame_by_frame_update_equals_run_and_state_size_is_fixed():
    xs = moving_blob(num=180)
    step = jax.jit(functools.partial(segmenter.update, SMALL))
    state = segmenter.init(SMALL, SMALL_PARAMS, RULE)
    shapes = jax.tree.map(jnp.shape, state)
    decs = []
    for x in xs:
        state, info = step(SMALL_PARAMS, RULE, state, jnp.asarray(x))
        decs.append(info.decision)
    assert jax.tree.map(jnp.shape, state) == shapes
    online = jax.tree.map(lambda *a: np.stack(a), *decs)
    st_run, info_run = segmenter.run(SMALL, SMALL_PARAMS, RULE, jnp.asarray(xs), jnp.ones(len(xs), bool))
    got = segmenter.segments(online, segmenter.finish(state))
    assert got == segmenter.segments(info_run.decision, segmenter.finish(st_run))
    assert len(got) >= 2


def test_padding_and_vmap_over_tau_equal_separate_runs():
    xs = moving_blob()
    n = len(xs) - 40
    valid = np.arange(len(xs)) < n
    taus = np.asarray([0.2, 0.3, 1.0], np.float32)
    rules = boundaries.make_params(tau=taus, hysteresis=np.full(3, 0.3), noise_gate=np.full(3, 1.5),
                                   noise_rate=np.full(3, 0.05), noise_init=np.ones(3),
                                   onset_gate=np.ones(3), min_duration=np.full(3, 3),
                                   min_gap=np.ones(3, np.int32), smooth=np.ones(3, np.int32),
                                   join_gap=np.full(3, 12), join_at_min=np.ones(3, bool),
                                   start_lead=np.zeros(3, np.int32), reversal=np.full(3, -1.0),
                                   bridge=np.zeros(3), bridge_rest=np.full(3, 3))
    batched = jax.vmap(segmenter.run, in_axes=(None, None, 0, None, None))
    st_b, info_b = batched(SMALL, SMALL_PARAMS, rules, jnp.asarray(xs), jnp.asarray(valid))
    for i, tau in enumerate(taus):
        rule = RULE._replace(tau=jnp.asarray(tau))
        st, info = segmenter.run(SMALL, SMALL_PARAMS, rule, jnp.asarray(xs[:n]), jnp.ones(n, bool))
        member = jax.tree.map(lambda a: a[i], (st_b, info_b))
        got = segmenter.segments(member[1].decision, segmenter.finish(member[0]))
        assert got == segmenter.segments(info.decision, segmenter.finish(st))
        assert not np.asarray(member[1].decision.started[n:]).any()
        assert int(member[0].decision.t) == len(xs) and int(st.decision.t) == n


def test_finish_closes_an_action_open_at_the_end():
    xs = moving_blob(num=170)  # ends inside the third move
    state, info = segmenter.run(SMALL, SMALL_PARAMS, RULE, jnp.asarray(xs), jnp.ones(len(xs), bool))
    last = segmenter.finish(state)
    assert bool(last.ended) and int(last.end) == len(xs) - 1
    segs = segmenter.segments(info.decision, last)
    assert segs[-1][1] == len(xs) - 1
    with pytest.raises(RuntimeError, match="starts"):
        segmenter.segments(info.decision)  # without the closing decision one end is missing


@pytest.mark.lenient_promotion  # simulates the episode (MJX) when the cache is cold
@pytest.mark.parametrize("which", [
    "two fluid actions",  # the default suite simulates it anyway (test_sim_cli)
    pytest.param("thirty actions", marks=pytest.mark.slow),  # 3 106 frames of MJX on a cold cache
])
def test_online_segments_match_the_cli_path_on_a_simulated_episode(which):
    """The package defaults on a noisy simulated episode: the same segments as ``selfimitate segment``
    (``commands.segment.segment_frames``). Two fluid actions (one joined boundary; with min gap 1, as
    the defaults' 2 bridge this clip's one-frame dip between them at 4.0 rad/s), or all 30 at 1.0 rad/s
    in the fixed group (fragments and joins)."""
    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, simulate

    if which == "two fluid actions":
        spec, least = EpisodeSpec(("RAR90", "RAL90"), 4.0, "fluid", noise=0.01), 2
    else:
        spec, least = EpisodeSpec(ACTION_LABELS, 1.0, "fixed", noise=0.01), 30
    raw = simulate(spec, progress=False).frames
    cfg, kp, bp = ksfa.default_config(), ksfa.default_params(), boundaries.default_params()
    if which == "two fluid actions":
        bp = boundaries.replace_params(bp, min_gap=1)
    xs = frames.preprocess(raw, cfg.frame_size)
    state, info = segmenter.run(cfg, kp, bp, jnp.asarray(xs), jnp.ones(len(xs), bool))
    cli = segment_frames(raw, bparams=bp, progress=False)
    np.testing.assert_allclose(np.asarray(info.ksfa.zeta), cli["zeta"], rtol=1e-5, atol=1e-7)
    got = segmenter.segments(info.decision, segmenter.finish(state))
    assert got == [tuple(s) for s in cli["segments"]]
    assert len(got) >= least and np.asarray(info.decision.joined).any()


@pytest.mark.lenient_promotion  # simulates a one-kick episode in MJX when it is not cached
def test_online_bridge_equals_the_whole_series_path_on_a_kick():
    """A simulated kick (RKE, 2.5 rad/s, sensor noise): with the bridge on, the online segmenter (motion
    energy frame by frame, ``energy_step``) gives the segments of ``selfimitate segment``'s path (ζ, then
    the rule with ``motion_energy`` of the same frames), and it bridges at least one of the kick's gaps
    (a resume) that the rule without the bridge leaves open; and so do the imitation runs' segments
    (``imitate_run.segment_episodes``, the sweep's ζ and boundary stages) with that rule."""
    from selfimitate_jax import imitate_run
    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.sim import EpisodeSpec, simulate

    ep = simulate(EpisodeSpec(("RKE",), 2.5, "fixed", noise=0.01, seed=0), progress=False)
    on = boundaries.replace_params(boundaries.default_params(), bridge=1.25, bridge_rest=3)
    offline = [tuple(s) for s in segment_frames(ep.frames, progress=False, bparams=on)["segments"]]
    without = segment_frames(ep.frames, progress=False)["segments"]
    cfg, kp = ksfa.default_config(), ksfa.default_params()
    xs = frames.preprocess(ep.frames, cfg.frame_size)
    state, info = segmenter.run(cfg, kp, on, jnp.asarray(xs), jnp.ones(len(xs), bool))
    assert segmenter.segments(info.decision, segmenter.finish(state)) == offline
    assert np.asarray(info.decision.resumed).sum() >= 1 and len(offline) < len(without)
    assert offline[0][0] <= ep.starts[0] + 3 and offline[-1][1] >= ep.ends[0] - 3  # the kick is covered
    rule = (("bridge", 1.25), ("bridge_rest", 3))
    assert imitate_run.segment_episodes([ep], rule=rule, show_progress=False) == [offline]
