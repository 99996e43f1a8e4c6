"""Online boundary decisions on ζ (selfimitate_jax.boundaries) on hand-made ζ series."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from selfimitate_jax import boundaries as bd
from selfimitate_jax.errors import InputError

NOISE = 0.01


def series(num, actions, level=5.0, noise=NOISE, seed=0, dips=()):
    """Still noise (log-normal around ``noise``) with blocks of ``level`` at the given [s, e] actions."""
    rng = np.random.default_rng(seed)
    z = noise * np.exp(rng.normal(0.0, 0.3, num))
    for s, e in actions:
        z[s:e + 1] = level * np.exp(rng.normal(0.0, 0.2, e - s + 1))
    for d in dips:
        z[d] = noise
    return z.astype(np.float32)


# The rule's behaviour is tested at fixed values (not the calibrated defaults, which may change); the
# reversal cue off unless a test names it (its tests give the cue).
RULE = dict(tau=0.2, hysteresis=0.5, noise_gate=4.0, onset_gate=1.5, min_duration=4, min_gap=2,
            smooth=1, join_gap=0, join_at_min=False, start_lead=0, reversal=-1.0)


def run(z, **kw):
    p = bd.make_params(**{**RULE, **kw})
    info = bd.detect(jnp.asarray(z), jnp.ones(len(z), bool), p)
    return bd.segments_from_info(info), info


def test_blocks_are_found_exactly():
    acts = [(50, 80), (120, 150), (200, 260)]
    (segs, decided), info = run(series(300, acts))
    assert segs == acts
    # each start is decided min_duration−1 frames after it, each end min_gap frames after it
    for (s, e), (ds, de) in zip(segs, decided):
        assert ds == s + 3 and de == e + 2
    assert bd.mask_to_segments(np.asarray(info.in_action)) == acts


def test_flicker_shorter_than_min_duration_is_ignored():
    (segs, _), _ = run(series(200, [(50, 51), (100, 140)]), min_duration=4)
    assert segs == [(100, 140)]


def test_short_dip_does_not_split_with_min_gap():
    z = series(200, [(50, 120)], dips=(80, 81))
    (segs, _), _ = run(z, min_gap=4)
    assert segs == [(50, 120)]
    (segs, _), _ = run(z, min_gap=2)
    assert segs == [(50, 79), (82, 120)]


def test_join_gap_makes_adjacent_actions_share_a_boundary():
    z = series(200, [(50, 120)], dips=(80, 81))
    (segs, decided), _ = run(z, min_gap=2, join_gap=4)
    assert segs == [(50, 81), (82, 120)]
    assert decided[0][1] >= 82  # the moved end was decided when the next start was


def test_join_at_min_puts_the_shared_boundary_at_the_least_zeta_in_the_gap():
    # two actions with a 5-frame gap (76..80) of ζ below the onset level, lowest at frame 78
    z = series(200, [(40, 75), (81, 130)])
    z[37:40] = z[131:134] = 0.003  # still frames well below the onset level next to both actions
    z[76:81] = [0.003, 0.002, 0.0002, 0.002, 0.003]
    (plain, _), _ = run(z, min_gap=2, join_gap=6)
    assert plain == [(40, 80), (81, 130)]  # the earlier action's end moved to the traced-back start
    (segs, decided), info = run(z, min_gap=2, join_gap=6, join_at_min=True)
    assert segs == [(40, 77), (78, 130)]
    assert decided[1][0] == 84 and decided[0][1] == 84  # both known when the start was confirmed
    assert np.asarray(info.is_start).sum() == 2 and np.asarray(info.is_end).sum() == 2
    # least ζ on the first frame of the gap: the earlier end stays, the later start moves back to it
    z2 = z.copy()
    z2[76:81] = [0.0002, 0.002, 0.003, 0.002, 0.003]
    (segs, _), _ = run(z2, min_gap=2, join_gap=6, join_at_min=True)
    assert segs == [(40, 75), (76, 130)]
    # a gap longer than join_gap: no join, nothing moves
    (segs, _), _ = run(z, min_gap=2, join_gap=3, join_at_min=True)
    assert segs == [(40, 75), (81, 130)]


def test_onset_traceback_and_tail():
    z = series(200, [(60, 100)])
    z[57:60] = 0.05  # a slow start: above the onset level, below τ
    z[101:103] = 0.05  # a slow stop
    (segs, _), _ = run(z, tau=0.2, onset_gate=3.0)
    assert segs == [(57, 102)]
    (segs, _), _ = run(z, tau=0.2, onset_gate=10.0)  # onset level above 0.05: no trace-back
    assert segs == [(60, 100)]


def test_start_lead_moves_starts_after_a_pause_not_shared_boundaries():
    """start_lead reports a start after a pause that many frames before the traced-back one, never
    closer than one still frame to the last end and never before frame 0; a joined boundary stays."""
    z = series(300, [(3, 30), (60, 100), (103, 140), (200, 240)])
    (plain, _), _ = run(z, min_gap=1, join_gap=0)
    assert plain == [(3, 30), (60, 100), (103, 140), (200, 240)]
    (segs, decided), _ = run(z, min_gap=1, join_gap=0, start_lead=2)
    # frame 3 → 1; 60 → 58; 103 → 102 (one still frame, 101, is kept after the end at 100); 200 → 198
    assert segs == [(1, 30), (58, 100), (102, 140), (198, 240)]
    (_, plain_decided), _ = run(z, min_gap=1, join_gap=0)
    assert decided == plain_decided  # decided at the same frames: only the reported start moves
    (segs, _), _ = run(z, min_gap=1, join_gap=0, start_lead=5)
    assert segs == [(0, 30), (55, 100), (102, 140), (195, 240)]
    # a start within the join gap shares its boundary with the earlier end, which the lead leaves alone
    (segs, _), _ = run(z, min_gap=1, join_gap=4, start_lead=2)
    assert segs == [(1, 30), (58, 102), (103, 140), (198, 240)]
    with pytest.raises(InputError, match="start_lead must be in"):
        bd.make_params(start_lead=-1)


NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize("field,value,says", [
    ("hysteresis", NAN, "hysteresis must be in (0, 1], got nan"),
    ("noise_gate", INF, "noise_gate must be a finite number ≥ 0, got inf"),
    ("noise_gate", NAN, "noise_gate must be a finite number ≥ 0, got nan"),
    ("noise_rate", NAN, "noise_rate must be in (0, 1], got nan"),
    ("noise_init", INF, "noise_init must be a finite number ≥ 0, got inf"),
    ("onset_gate", NAN, "onset_gate must be a finite number ≥ 0, got nan"),
    ("min_duration", 2.5, "min_duration must be ≥ 1 frame (a whole number), got 2.5"),
    ("min_duration", NAN, "min_duration must be ≥ 1 frame (a whole number), got nan"),
    ("join_gap", INF, "join_gap must be ≥ 0 frames (a whole number), got inf"),
    ("smooth", 1.5, "smooth must be in [1, 30] frames (a whole number), got 1.5"),
    ("bridge", NAN, "bridge must be a finite factor ≥ 0 (0: off), got nan"),
    ("bridge_rest", 2.5, "bridge_rest must be ≥ 1 frame (a whole number), got 2.5"),
    ("tau", [0.1, NAN], "tau must be a finite number ≥ 0, got [0.1, nan]"),
])
def test_make_params_names_a_non_finite_or_fractional_setting(field, value, says):
    """A NaN or inf setting, or a fractional frame count, is one InputError naming it: a NaN passed every
    check written as ``x < 0`` into the program, an inf went on as a gate or a count, and 2.5 frames was
    cut to 2 without a word."""
    import re

    with pytest.raises(InputError, match=re.escape(says)):
        bd.make_params(**{field: value})


def test_make_params_takes_whole_floats_and_traced_values():
    """6.0 frames is 6; inside ``jit`` / ``vmap`` (a grid built in the program) the values, which cannot
    be read there, are taken unchecked (reading them raised a tracer error before)."""
    assert int(bd.make_params(min_duration=6.0).min_duration) == 6
    taus = jax.jit(jax.vmap(lambda t: bd.make_params(tau=t).tau))(jnp.asarray([0.1, 0.3]))
    np.testing.assert_allclose(np.asarray(taus), [0.1, 0.3])


def test_noise_reference_suppresses_opening_stillness_of_order_one():
    """Before any action ζ ≈ 1 (δ and its mean are both noise): the noise gate keeps it still."""
    rng = np.random.default_rng(3)
    z = np.exp(rng.normal(0.0, 0.3, 300)).astype(np.float32)  # ζ ≈ 1 everywhere ...
    z[150:190] = 40.0  # ... and one real action
    (segs, _), info = run(z, tau=0.2, noise_gate=8.0, noise_init=1.0)
    assert segs == [(150, 189)]
    (segs, _), _ = run(z, tau=0.2, noise_gate=0.0)  # without the noise reference: all "action"
    assert len(segs) >= 1 and segs[0][0] < 10


def test_online_decisions_use_only_the_past():
    """Truncating the stream at T' leaves every segment decided before T' unchanged."""
    z = series(400, [(50, 80), (120, 150), (200, 260), (300, 330)], seed=5)
    (full, dec_full), _ = run(z, join_gap=4, smooth=2)
    for cut in (100, 170, 280, 350):
        (part, dec_part), _ = run(z[:cut], join_gap=4, smooth=2)
        done = [sd for sd, d in zip(full, dec_full) if d[1] < cut]
        assert part[:len(done)] == done


def test_padding_is_ignored():
    z = series(200, [(50, 80)])
    turn = np.ones(200, np.float32)
    p = bd.make_params(smooth=1, join_gap=0)
    padded = np.concatenate([z, np.full(50, 100.0, np.float32)])
    padded_turn = np.concatenate([turn, np.full(50, -1.0, np.float32)])  # reversals in the padding too
    valid = np.arange(250) < 200
    a = bd.detect(jnp.asarray(z), jnp.ones(200, bool), p, turn)
    b = bd.detect(jnp.asarray(padded), jnp.asarray(valid), p, padded_turn)
    assert bd.segments_from_info(a) == bd.segments_from_info(b)
    assert not np.asarray(b.in_action)[200:].any()


def test_vmap_over_tau_equals_loop():
    z = series(300, [(50, 80), (120, 150), (200, 260)], level=1.0)
    z[160:170] = 0.3
    taus = np.asarray([0.05, 0.2, 0.5, 2.0], np.float32)
    turn = np.where(np.arange(300) % 37 == 0, -0.9, 0.5).astype(np.float32)  # some reversals
    base = bd.make_params()
    params = bd.make_params(tau=taus)  # a grid: every field broadcast to (4,), so vmap maps them all
    assert all(np.shape(v) == (4,) for v in params)
    by_hand = jax.tree.map(lambda v: jnp.broadcast_to(v, (4,)), base)._replace(tau=jnp.asarray(taus))
    jax.tree.map(np.testing.assert_array_equal, params, by_hand)
    batched = jax.vmap(bd.detect, in_axes=(None, None, 0, None))(jnp.asarray(z), jnp.ones(300, bool), params, turn)
    for i, tau in enumerate(taus):
        one = bd.detect(jnp.asarray(z), jnp.ones(300, bool), base._replace(tau=jnp.asarray(tau)), turn)
        np.testing.assert_array_equal(np.asarray(batched.in_action[i]), np.asarray(one.in_action))
        np.testing.assert_array_equal(np.asarray(batched.end_decided[i]), np.asarray(one.end_decided))
    # traced params cannot be checked for the cue they need: without a cue, refused rather than run without it
    with pytest.raises(InputError, match="traced"):
        jax.vmap(bd.detect, in_axes=(None, None, 0))(jnp.asarray(z), jnp.ones(300, bool), params)


def test_mask_to_segments():
    m = np.zeros(20, bool)
    m[[0, 1, 5, 9, 10, 11, 19]] = True
    assert bd.mask_to_segments(m) == [(0, 1), (5, 5), (9, 11), (19, 19)]
    assert bd.mask_to_segments(np.zeros(5, bool)) == []


def test_validation():
    with pytest.raises(InputError, match="tau"):
        bd.make_params(tau=-0.1)
    with pytest.raises(InputError, match="min_duration"):
        bd.make_params(min_duration=0)
    with pytest.raises(InputError, match="hysteresis"):
        bd.make_params(hysteresis=1.5)
    with pytest.raises(InputError, match="smooth"):
        bd.make_params(smooth=100)


def test_sweep_segments_keep_a_shared_boundary():
    """Adjacent actions joined at one boundary stay two segments (the in_action mask would merge them)."""
    from selfimitate_jax.sweep import detect_segments

    z = series(200, [(50, 80), (83, 120)])
    still = np.ones(len(z), np.float32)  # a motion cue that never turns back
    p = bd.default_params()
    info = bd.detect(jnp.asarray(z), jnp.ones(len(z), bool), p, still)
    segs, _ = bd.segments_from_info(info)
    assert len(segs) == 2 and segs[0][1] + 1 == segs[1][0]  # joined: one shared boundary
    assert len(bd.mask_to_segments(np.asarray(info.in_action))) == 1  # the mask cannot tell them apart
    assert detect_segments([z], [still], [float(p.tau)]) == [[segs]]
    # a config's [segmentation] values replace the package's: the same as detect with make_params
    rule = (("join_gap", 0), ("min_gap", 2))
    info = bd.detect(jnp.asarray(z), jnp.ones(len(z), bool), bd.make_params(**dict(rule)), still)
    apart = bd.segments_from_info(info)[0]
    assert detect_segments([z], [still], [float(p.tau)], rule) == [[apart]] and apart != segs


def test_sweep_segments_use_each_episodes_motion_cue():
    """The sweep's boundary stage passes each episode's own motion cue to the reversal rule: a one-frame
    dip bridged under a steady cue ends the action where that episode's cue turns back, as detect does."""
    from selfimitate_jax.sweep import detect_segments

    z = series(200, [(50, 120)], dips=(80,))  # a one-frame dip, shorter than the min gap (2)
    still = np.ones(len(z), np.float32)
    turned = still.copy()
    turned[80] = -1.0
    p = bd.default_params()
    assert float(p.reversal) > -1 and int(p.min_gap) >= 2
    whole = bd.segment_series(z, p, still)[0]
    split = bd.segment_series(z, p, turned)[0]
    assert len(whole) == 1 and len(split) == 2
    assert detect_segments([z, z], [still, turned], [float(p.tau)]) == [[whole, split]]
    # a sweep's [segmentation] reversal = -1 turns the cue off: the dip is bridged whatever the cue
    assert detect_segments([z, z], [still, turned], [float(p.tau)], (("reversal", -1.0),)) == [[whole, whole]]
    with pytest.raises(ValueError, match="one motion cue per episode"):
        detect_segments([z], [still[:-1]], [float(p.tau)])


def test_sweep_segments_bridge_with_each_episodes_motion_energy():
    """A sweep's [segmentation] bridge uses each episode's own motion energy, as detect does: the episode
    whose picture moves through the gap is one action, the one whose picture rests is two; without the
    energies the rule is refused, not run as if the bridge were off."""
    from selfimitate_jax.sweep import detect_segments

    z = series(240, [(50, 70), (131, 150)])
    still = np.ones(len(z), np.float32)
    moving = still.copy()
    moving[:bd.BRIDGE_LAG] = 0.0
    moving[50:151] = 5.0
    resting = moving.copy()
    resting[75:125] = 1.0
    rule = (("bridge", 2.0), ("bridge_rest", 3))
    p = bd.make_params(**dict(rule))
    want = [bd.segment_series(z, p, still, e)[0] for e in (moving, resting)]
    assert [len(w) for w in want] == [1, 2]
    assert detect_segments([z, z], [still, still], [float(p.tau)], rule, [moving, resting]) == [want]
    with pytest.raises(InputError, match="bridge 2 needs the frames' motion energy"):
        detect_segments([z], [still], [float(p.tau)], rule)


def test_noise_reference_ignores_undefined_zeta_and_starts_as_a_mean():
    """ζ ≡ 0 (no slow feature yet) leaves ν at noise_init; the first still frames with ζ > 0 set it."""
    z = series(300, [(200, 240)])
    z[:100] = 0.0
    (segs, _), info = run(z)
    nu = np.asarray(info.noise)
    assert nu[99] == pytest.approx(1.0)  # noise_init, untouched by the 100 zero frames
    assert NOISE * 0.7 < nu[199] < NOISE * 1.4  # the geometric mean of the still noise
    assert segs == [(200, 240)]


def _bursty_zeta(rng, num=600):
    """A ζ-like series: heavy-tailed noise, bursts of motion of random lengths, gaps and strengths
    (pauses, brief dips, adjacent bursts) and some frames of exactly 0 (undefined ζ)."""
    z = np.exp(rng.normal(np.log(0.01), 0.8, num))
    t = 20
    while t < num - 10:
        length = int(rng.integers(3, 60))
        z[t:t + length] = np.exp(rng.normal(np.log(rng.choice([0.2, 1.0, 5.0])), 1.0, min(length, num - t)))
        t += length + int(rng.integers(0, 25))
    z[rng.random(num) < 0.02] = 0.0
    return z


def test_rule_matches_its_plain_python_reference():
    """The JAX rule (float64) against ``reference.boundaries.detect``, a frame-by-frame state machine
    written from this module's docstring with the whole ζ history in a list: the same segments and the
    same decision frames, over random series and random settings of every rule parameter."""
    from selfimitate_jax.reference import boundaries as ref

    rng = np.random.default_rng(1)
    settings = [{}] + [dict(
        tau=float(rng.choice([0.05, 0.1, 0.3, 1.0])), hysteresis=float(rng.choice([0.1, 0.3, 1.0])),
        noise_gate=float(rng.choice([0.0, 1.5, 4.0])), onset_gate=float(rng.choice([0.0, 1.0, 1.5])),
        noise_rate=float(rng.choice([0.05, 0.5])), noise_init=float(rng.choice([1.0, 0.01])),
        min_duration=int(rng.choice([1, 4, 6])), min_gap=int(rng.choice([1, 2, 4])),
        smooth=int(rng.choice([1, 2, 5])), join_gap=int(rng.choice([0, 12, 30])),
        join_at_min=bool(rng.choice([False, True])), start_lead=int(rng.choice([0, 0, 2, 5])),
        reversal=float(rng.choice([-1.0, -1.0, -0.5, 0.0])))
        for _ in range(15)]
    num_segments = num_flipped = 0
    with jax.enable_x64(True):
        for _ in range(8):
            z = _bursty_zeta(rng)
            turn = np.where(rng.random(len(z)) < 0.1, rng.uniform(-1, -0.3, len(z)), rng.uniform(-0.3, 1, len(z)))
            for kw in settings:
                info = bd.detect(jnp.asarray(z), jnp.ones(len(z), bool), bd.make_params(**kw, dtype=jnp.float64),
                                 jnp.asarray(turn))
                segs, decided = bd.segments_from_info(info)
                assert (segs, decided) == ref.detect(z, **kw, turn=turn), kw
                num_segments += len(segs)
                if kw.get("reversal", bd.REVERSAL_THRESHOLD) > -1:
                    num_flipped += len(segs) - len(ref.detect(z, **{**kw, "reversal": -1.0})[0])
    assert num_segments > 500  # the series exercise the rule, not an empty case
    assert num_flipped > 20  # ... and the reversal cue splits some of them


def test_reversal_ends_an_action_at_a_dip_the_motion_turns_back_across():
    """A one-frame dip inside a block: bridged by min gap 2, unless the motion cue turns back (cosine
    below ``reversal``) at the dip or at the frame rising out of it; then the end is the falling
    crossing and the rising frame begins the next action (a pending start, confirmed after the minimum
    duration). Off (reversal −1) or with the cue missing the dip is bridged as before."""
    z = series(200, [(50, 120)], dips=(80,))
    turn = np.ones(len(z), np.float32)
    turn[81] = -0.9  # the picture's change at 81 points back against the one before it
    (segs, decided), _ = run(z, min_gap=2)
    assert segs == [(50, 120)]
    off_turn = turn.copy()
    off_turn[81] = -1.0  # a straight reversal: still bridged with the cue off (−1: never)
    p = bd.make_params(**{**RULE, "reversal": -1.0})
    assert bd.segment_series(z, p, off_turn)[0] == [(50, 120)]
    for rev in (-1.0, -0.95):  # off, or a cue that does not go that low
        p = bd.make_params(**{**RULE, "reversal": rev})
        got = bd.segment_series(z, p, turn)[0]
        assert got == [(50, 120)]
    p = bd.make_params(**{**RULE, "reversal": -0.5})
    (segs, decided) = bd.segment_series(z, p, turn)
    assert segs == [(50, 79), (81, 120)]
    assert decided[0][1] == 81 and decided[1][0] == 81 + RULE["min_duration"] - 1
    # with a join gap the two share the boundary (at the least ζ of the gap: the dip frame)
    p = bd.make_params(**{**RULE, "reversal": -0.5, "join_gap": 12, "join_at_min": True})
    assert bd.segment_series(z, p, turn)[0] == [(50, 79), (80, 120)]
    # a turning cue outside any dip changes nothing
    turn2 = np.ones(len(z), np.float32)
    turn2[100] = -1.0
    assert bd.segment_series(z, p, turn2)[0] == [(50, 120)]
    with pytest.raises(InputError, match="reversal -0.5 needs the motion cue"):
        bd.detect(jnp.asarray(z), jnp.ones(len(z), bool), p)
    for bad in (-1.5, 1.01, float("nan")):
        with pytest.raises(InputError, match="reversal must be a cosine in"):
            bd.make_params(reversal=bad)


def test_reversal_has_no_dip_to_act_on_with_min_gap_1():
    """With min gap 1 every dip already ends an action, so the reversal threshold changes nothing: the
    noisy-camera rule (reversal −1, min gap 1) decides as it does with the package's threshold and any cue."""
    rng = np.random.default_rng(3)
    p = bd.noisy_camera_params()
    assert int(p.min_gap) == 1 and float(p.reversal) == -1.0
    with_cue = bd.replace_params(p, reversal=bd.REVERSAL_THRESHOLD)
    for _ in range(10):
        z = _bursty_zeta(rng)
        turn = rng.uniform(-1, 1, len(z)).astype(np.float32)
        a = bd.segment_series(jnp.asarray(z, jnp.float32), p)
        b = bd.segment_series(jnp.asarray(z, jnp.float32), with_cue, turn)
        assert a == b and len(a[0]) > 5


def test_motion_turn_matches_its_reference_online_and_sees_a_reversal():
    """motion_turn (the reversal rule's cue) against the float64 frame-by-frame reference, turn_step
    online against motion_turn, and on a bar that moves right then back left: −1 where it turns,
    positive while it keeps its direction."""
    from selfimitate_jax.reference import boundaries as ref

    rng = np.random.default_rng(3)
    xs = rng.normal(size=(60, 12)).astype(np.float32)
    xs[20] = xs[18]  # a zero difference: no direction, cue 1
    xs[40, 3] = np.nan  # a non-finite frame: cue 1 where it takes part
    for lag in (1, 2, 3):
        got = np.asarray(bd.motion_turn(jnp.asarray(xs), lag))
        np.testing.assert_allclose(got, ref.motion_turn(xs, lag), atol=1e-5)
        st = bd.init_turn(lag, xs.shape[1])
        online = []
        for x in xs:
            st, c = bd.turn_step(st, jnp.asarray(x), lag)
            online.append(float(c))
        np.testing.assert_allclose(online, got, atol=1e-6)
        assert got[:2 * lag].tolist() == [1.0] * (2 * lag) and got[40] == 1.0
        assert ((got >= -1) & (got <= 1)).all()  # clipped: rounding never takes it past −1
    assert float(bd.motion_turn(jnp.asarray(xs), 2)[22]) == 1.0  # x_22 − x_20 against x_20 − x_18 = 0
    pos = np.concatenate([np.linspace(2, 14, 25), np.linspace(14, 2, 25)[1:]])  # right, then back
    grid = np.arange(16)
    bars = np.exp(-(grid[None] - pos[:, None]) ** 2 / 2).astype(np.float32)
    cue = np.asarray(bd.motion_turn(jnp.asarray(bars), 2))
    assert cue[24:27].min() < -0.9  # around the turn (frame 24)
    assert (np.delete(cue[4:], np.arange(24 - 4, 27 - 4)) > 0).all()
    with pytest.raises(InputError, match="motion_turn needs frames"):
        bd.motion_turn(jnp.zeros(10), 2)



def test_replace_params_checks_like_make_params():
    """replace_params keeps every other value of the point it is given and checks the new ones."""
    p = bd.make_params(tau=0.3, join_gap=4)
    assert bd.to_python(bd.replace_params(p, smooth=2)) == bd.to_python(bd.make_params(tau=0.3, join_gap=4, smooth=2))
    with pytest.raises(InputError, match="smooth must be in"):
        bd.replace_params(p, smooth=0)


def _moving_energy(rng, num=600):
    """A motion-energy-like series: still frames near 1 (the sensor noise's change), blocks where the
    picture moves (3–6× that), the first lag frames 0, and a few non-finite values."""
    e = np.exp(rng.normal(0.0, 0.1, num))
    t = int(rng.integers(0, 40))
    while t < num:
        length = int(rng.integers(10, 80))
        e[t:t + length] *= rng.choice([1.0, 3.0, 6.0])
        t += length + int(rng.integers(5, 60))
    e[:bd.BRIDGE_LAG] = 0.0
    e[rng.random(num) < 0.01] = np.nan
    return e


def test_bridge_matches_the_plain_python_reference():
    """The rule with the bridge (float64) against ``reference.boundaries.detect``: the same segments and
    decision frames over random ζ, motion cues and motion energies and random settings, and the online
    replay (``segmenter.segments`` of the decisions :func:`decide` gives frame by frame) the same again."""
    from selfimitate_jax import segmenter
    from selfimitate_jax.reference import boundaries as ref

    rng = np.random.default_rng(7)
    settings = [dict(
        tau=float(rng.choice([0.1, 0.3])), hysteresis=float(rng.choice([0.3, 0.7])),
        noise_gate=float(rng.choice([0.0, 1.5])), onset_gate=float(rng.choice([1.0, 3.0])),
        noise_rate=float(rng.choice([0.05, 0.5])), min_duration=int(rng.choice([1, 4, 6])),
        min_gap=int(rng.choice([1, 2, 4])), smooth=int(rng.choice([1, 2])),
        join_gap=int(rng.choice([0, 4, 12])), join_at_min=bool(rng.choice([False, True])),
        start_lead=int(rng.choice([0, 3])), reversal=float(rng.choice([-1.0, -0.5])),
        bridge=float(rng.choice([0.0, 1.5, 2.0, 4.0])), bridge_rest=int(rng.choice([1, 3, 5])))
        for _ in range(12)]
    num_bridged = 0

    @jax.jit
    def replay(p, z, turn, energy):  # frame by frame, as the online segmenter decides
        return jax.lax.scan(lambda c, inp: bd.decide(p, c, *inp), bd.init_decision(p, jnp.float64),
                            (z, jnp.ones(z.shape, bool), turn, energy))

    with jax.enable_x64(True):
        for _ in range(6):
            z = _bursty_zeta(rng)
            turn = rng.uniform(-1, 1, len(z))
            energy = _moving_energy(rng, len(z))
            for kw in settings:
                p = bd.make_params(**kw, dtype=jnp.float64)
                info = bd.detect(jnp.asarray(z), jnp.ones(len(z), bool), p, jnp.asarray(turn), jnp.asarray(energy))
                got = bd.segments_from_info(info)
                assert got == ref.detect(z, **kw, turn=turn, energy=energy), kw
                if kw["bridge"] > 0:
                    num_bridged += len(ref.detect(z, **{**kw, "bridge": 0.0}, turn=turn)[0]) - len(got[0])
                state, decs = replay(p, jnp.asarray(z), jnp.asarray(turn), jnp.asarray(energy))
                assert segmenter.segments(decs, bd.close(state)) == got[0], kw
    assert num_bridged > 20  # the bridge acts in these series (gaps longer than the join gap only)


def test_bridge_continues_an_action_across_a_gap_the_picture_moves_through():
    """Two bursts of ζ with a 60-frame quiet gap (longer than the join gap): with the bridge on and the
    motion energy high all through the gap, one action from the first start to the second end (the
    first end withdrawn: ``Decision.resumed``); a rest of ``bridge_rest`` still-picture frames in the gap,
    the bridge off, or a gap within the join gap keep the rule as before. Asking for the bridge without
    the energy is refused."""
    from selfimitate_jax import segmenter

    z = series(240, [(50, 70), (131, 150)])
    energy = np.ones(len(z), np.float32)
    energy[:bd.BRIDGE_LAG] = 0.0
    energy[50:151] = 5.0  # the picture changes from the first start to the second end
    p = bd.make_params(**{**RULE, "join_gap": 12, "bridge": 2.0, "bridge_rest": 3})
    off = bd.make_params(**{**RULE, "join_gap": 12})
    both = [(50, 70), (131, 150)]
    assert bd.segment_series(z, off, None, energy)[0] == both
    segs, decided = bd.segment_series(z, p, None, energy)
    assert segs == [(50, 150)]
    assert decided[0][1] > 150  # its end is decided after the second burst
    state, decs = jax.lax.scan(lambda c, inp: bd.decide(p, c, *inp), bd.init_decision(p),
                               (jnp.asarray(z), jnp.ones(len(z), bool), jnp.ones(len(z)), jnp.asarray(energy)))
    resumed = np.flatnonzero(np.asarray(decs.resumed))
    assert len(resumed) == 1 and 131 <= resumed[0] <= 131 + RULE["min_duration"]
    assert int(decs.moved_end[resumed[0]]) == 70 and not np.asarray(decs.started)[resumed[0]]
    assert segmenter.segments(decs, bd.close(state)) == [(50, 150)]
    rested = energy.copy()
    rested[100:103] = 1.0  # three still frames in a row: a rest
    assert bd.segment_series(z, p, None, rested)[0] == both
    rested[100:102] = 1.0
    rested[102] = 5.0  # two: not a rest at bridge_rest 3
    assert bd.segment_series(z, p, None, rested)[0] == [(50, 150)]
    still = energy.copy()
    still[71:131] = 1.0  # the picture rests in the gap (the demonstrator pauses)
    assert bd.segment_series(z, p, None, still)[0] == both
    with pytest.raises(InputError, match="bridge 2.0 needs the motion energy"):
        bd.detect(jnp.asarray(z), jnp.ones(len(z), bool), p)
    for bad, field in ((-0.5, "bridge"), (float("nan"), "bridge"), (0, "bridge_rest")):
        with pytest.raises(InputError, match=f"{field} must be"):
            bd.make_params(**{field: bad})


def test_motion_energy_matches_its_reference_online():
    """motion_energy (the bridge's cue) against the float64 frame-by-frame reference, energy_step online
    against motion_energy; 0 for the first lag frames and where a frame is not finite; a slow motion
    adds up over the lag while independent noise does not; a change of the whole picture's brightness
    (a gain on every pixel, a flickering light) is no motion, and a black frame is compared as it is."""
    from selfimitate_jax.reference import boundaries as ref

    rng = np.random.default_rng(5)
    xs = (0.5 + 0.1 * rng.normal(size=(50, 12))).astype(np.float32)
    xs[30, 2] = np.nan
    xs[40] = 0.0  # black: the frames lag after it take no brightness ratio against it
    for lag in (1, 4, 8):
        got = np.asarray(bd.motion_energy(jnp.asarray(xs), lag))
        np.testing.assert_allclose(got, ref.motion_energy(xs, lag), rtol=1e-5, atol=1e-6)
        st = bd.init_energy(lag, xs.shape[1])
        online = []
        for i, x in enumerate(xs):  # the lag is the state's; naming it is optional
            st, e = bd.energy_step(st, jnp.asarray(x), lag if i % 2 else None)
            online.append(float(e))
        np.testing.assert_allclose(online, got, rtol=1e-5, atol=1e-6)
        with pytest.raises(InputError, match=f"energy_step's lag {lag + 1} is not its state's"):
            bd.energy_step(st, jnp.asarray(xs[0]), lag + 1)
        assert (got[:lag] == 0).all() and got[30] == 0 and got[30 + lag] == 0
        plain = np.sqrt(np.mean((xs[40 + lag].astype(np.float64) - 0.0) ** 2))
        assert got[40 + lag] == pytest.approx(plain, rel=1e-5)
    # half the pixels brighten by v a frame and half darken (the mean stays), under independent noise σ:
    # over k frames the RMS change is √((k·v)² + 2σ²)
    v, sigma = 0.0005, 0.01
    sign = np.where(np.arange(256) % 2 == 0, 1.0, -1.0)
    drift = 0.5 + v * np.arange(400)[:, None] * sign + sigma * rng.normal(size=(400, 256))
    for k in (1, 8):
        e = np.median(np.asarray(bd.motion_energy(jnp.asarray(drift, jnp.float32), k))[10:])
        assert e == pytest.approx(np.sqrt((k * v) ** 2 + 2 * sigma ** 2), rel=0.03), k
    # a 10 Hz beat of 3 % on every pixel at 30 fps on a still picture under noise σ/2: the plain RMS change
    # over 8 frames is several times the noise's; with the brightness ratio only the noise's √2·σ/2 is left
    still = rng.uniform(0.2, 0.8, size=256)
    gain = 1.0 + 0.03 * np.sin(2 * np.pi * 10 * np.arange(300) / 30 + 0.3)
    lit = gain[:, None] * still + sigma / 2 * rng.normal(size=(300, 256))
    e = np.median(np.asarray(bd.motion_energy(jnp.asarray(lit, jnp.float32), 8))[10:])
    plain = np.median(np.sqrt(np.mean((lit[8:] - lit[:-8]) ** 2, axis=1)))
    assert plain > 2.5 * np.sqrt(2) * sigma / 2  # the beat dominates the plain change
    assert e == pytest.approx(np.sqrt(2) * sigma / 2, rel=0.05)
    with pytest.raises(InputError, match="motion_energy needs frames"):
        bd.motion_energy(jnp.zeros(10), 8)


def test_detect_whole_pads_without_changing_a_flag():
    """detect_whole (segment_series' and the streams' way in) pads ζ, the cue and the energy to a
    multiple of frames with invalid frames: every flag equals detect's on the series as it is, an action
    open at the last frame included, and series of lengths within one multiple share one program."""
    rng = np.random.default_rng(3)
    params = bd.make_params(bridge=1.25)
    for n in (40, 255, 256, 257, 300):
        zeta = (np.abs(rng.standard_normal(n)) * rng.choice([0.01, 1.0], n)).astype(np.float32)
        zeta[-20:] = 5.0  # an action still open at the end
        turn = np.cos(np.arange(n) / 4.0).astype(np.float32)
        energy = np.abs(rng.standard_normal(n)).astype(np.float32)
        compiled = bd._detect._cache_size()
        padded = bd.detect_whole(zeta, params, turn, energy)
        if n in (256, 300):  # 256 reuses 255's padded program, 300 257's (both 512 frames)
            assert bd._detect._cache_size() == compiled
        whole = bd.detect(jnp.asarray(zeta), jnp.ones(n, bool), params, jnp.asarray(turn), jnp.asarray(energy))
        for a, b in zip(whole, padded):
            np.testing.assert_array_equal(np.asarray(a), b)
        assert bool(padded.is_end[-1])
