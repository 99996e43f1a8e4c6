"""TGAR-HMM inference and learning (selfimitate_jax.hmm) against hmmlearn and the NumPy reference."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hmmlearn.hmm import GaussianHMM
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from selfimitate_jax import hmm as H
from selfimitate_jax import tgarm
from selfimitate_jax.reference import hmm as R

K, D = 6, 3


def random_model(seed, k=K, d=D, sparse=False):
    rng = np.random.default_rng(seed)
    pi = rng.dirichlet(np.ones(k))
    a = rng.dirichlet(np.ones(k), size=k)
    if sparse:  # a left-to-right band, as TGAR-HMM's
        a = np.triu(a) * (np.triu(np.ones((k, k)), 0) - np.triu(np.ones((k, k)), 3))
        a /= a.sum(axis=1, keepdims=True)
    means = rng.normal(0.0, 1.0, (k, d))
    l = rng.normal(0.0, 0.4, (k, d, d))
    covs = l @ np.swapaxes(l, 1, 2) + 0.2 * np.eye(d)
    return pi, a, means, covs


def sample(seed, pi, a, means, covs, t):
    rng = np.random.default_rng(seed + 1000)
    s = rng.choice(len(pi), p=pi)
    xs = []
    for _ in range(t):
        xs.append(rng.multivariate_normal(means[s], covs[s]))
        s = rng.choice(len(pi), p=a[s])
    return np.array(xs)


def hmmlearn_model(pi, a, means, covs):
    m = GaussianHMM(len(pi), covariance_type="full", init_params="", params="st", n_iter=1)
    m.startprob_, m.transmat_, m.means_, m.covars_ = pi, a, means, covs
    return m


def embed(pi, a, means, covs, slots, k_total):
    """Our HMM with the given states placed at ``slots`` of ``k_total``; the others inactive."""
    lp = np.full(k_total, -np.inf)
    la = np.full((k_total, k_total), -np.inf)
    mu = np.zeros((k_total, means.shape[1]))
    cv = np.broadcast_to(np.eye(means.shape[1]), (k_total,) + covs.shape[1:]).copy()
    act = np.zeros(k_total, bool)
    with np.errstate(divide="ignore"):
        lp[slots] = np.log(pi)
        la[np.ix_(slots, slots)] = np.log(a)
    mu[slots], cv[slots], act[slots] = means, covs, True
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return H.HMM(f(lp), f(la), f(mu), f(cv), jnp.asarray(act))


@functools.lru_cache(maxsize=None)
def _batched():
    fb = jax.jit(jax.vmap(H.forward_backward, in_axes=(None, 0, 0)))
    vit = jax.jit(jax.vmap(H.viterbi, in_axes=(None, 0, 0)))
    return fb, vit


@pytest.mark.parametrize("seed,sparse", [(0, False), (1, False), (2, True), (3, True)])
def test_inference_matches_hmmlearn_with_padding_and_inactive_states(seed, sparse):
    pi, a, means, covs = random_model(seed, sparse=sparse)
    lengths = [37, 50, 12]
    seqs = [sample(seed * 10 + i, pi, a, means, covs, t) for i, t in enumerate(lengths)]
    slots = np.array([0, 2, 3, 5, 6, 8])                    # 10 slots, 4 of them inactive
    model = embed(pi, a, means, covs, slots, 10)
    t_max = 56
    xs = np.full((len(seqs), t_max, D), 7.0)                  # padding holds junk on purpose
    valid = np.zeros((len(seqs), t_max), bool)
    for i, s in enumerate(seqs):
        xs[i, : len(s)], valid[i, : len(s)] = s, True
    fb, vit = _batched()
    post = fb(model, jnp.asarray(xs, jnp.float32), jnp.asarray(valid))
    paths = vit(model, jnp.asarray(xs, jnp.float32), jnp.asarray(valid))
    ref = hmmlearn_model(pi, a, means, covs)
    for i, s in enumerate(seqs):
        n = len(s)
        np.testing.assert_allclose(float(post.log_likelihood[i]), ref.score(s), rtol=2e-6, atol=1e-3)
        got = np.asarray(post.smoothed_probs[i])
        np.testing.assert_allclose(got[:n][:, slots], ref.predict_proba(s), atol=2e-5)
        assert np.all(got[n:] == 0) and np.all(np.delete(got, slots, axis=1) == 0)
        _, path = ref.decode(s, algorithm="viterbi")
        np.testing.assert_array_equal(np.asarray(paths[i])[:n], slots[path])
        assert np.all(np.asarray(paths[i])[n:] == -1)
        # The NumPy reference (Table 2) agrees too.
        ll_ref, g_ref = R.posteriors(pi, a, R.emission_log_probs(s, means, covs))
        np.testing.assert_allclose(ll_ref, ref.score(s), rtol=1e-10)
        np.testing.assert_allclose(g_ref, ref.predict_proba(s), atol=1e-9)


def test_padding_in_the_middle_is_skipped():
    pi, a, means, covs = random_model(4)
    s = sample(4, pi, a, means, covs, 30)
    model = embed(pi, a, means, covs, np.arange(K), K)
    holes = np.concatenate([s[:10], np.zeros((5, D)), s[10:], np.zeros((3, D))])
    valid = np.concatenate([np.ones(10, bool), np.zeros(5, bool), np.ones(20, bool), np.zeros(3, bool)])
    post = jax.jit(H.forward_backward)(model, jnp.asarray(holes, jnp.float32), jnp.asarray(valid))
    ref = hmmlearn_model(pi, a, means, covs)
    np.testing.assert_allclose(float(post.log_likelihood), ref.score(s), rtol=2e-6)
    np.testing.assert_allclose(np.asarray(post.smoothed_probs)[valid], ref.predict_proba(s), atol=2e-5)
    np.testing.assert_allclose(float(jax.jit(H.log_likelihood)(model, jnp.asarray(holes, jnp.float32),
                                                      jnp.asarray(valid))), ref.score(s), rtol=2e-6)


@pytest.mark.parametrize("seed,sparse", [(5, False), (6, True)])
def test_baum_welch_step_matches_hmmlearn_st(seed, sparse):
    pi, a, means, covs = random_model(seed, sparse=sparse)
    s = sample(seed, pi, a, means, covs, 80)
    slots = np.array([1, 2, 4, 5, 6, 7])
    model = embed(pi, a, means, covs, slots, 9)
    pad = np.concatenate([s, np.zeros((16, D))])
    valid = np.arange(96) < 80
    new = jax.jit(H.baum_welch_step)(model, jnp.asarray(pad, jnp.float32), jnp.asarray(valid))
    ref = hmmlearn_model(pi, a, means, covs).fit(s)
    np.testing.assert_allclose(np.exp(np.asarray(new.log_pi))[slots], ref.startprob_, atol=2e-5)
    np.testing.assert_allclose(np.exp(np.asarray(new.log_A))[np.ix_(slots, slots)], ref.transmat_, atol=2e-5)
    np.testing.assert_array_equal(np.asarray(new.means), np.asarray(model.means))  # emissions fixed
    # Eqs. (25)–(26) written out in the reference agree.
    rpi, ra = R.baum_welch_step(pi, a, R.emission_log_probs(s, means, covs))
    np.testing.assert_allclose(rpi, ref.startprob_, atol=1e-9)
    np.testing.assert_allclose(ra, ref.transmat_, atol=1e-9)
    inactive = np.setdiff1d(np.arange(9), slots)
    assert np.all(np.isneginf(np.asarray(new.log_pi)[inactive]))


def test_blend_eqs_27_28_hand_computed():
    old = H.HMM(jnp.log(jnp.asarray([1.0, 0.0])), jnp.log(jnp.asarray([[0.5, 0.5], [0.0, 1.0]])),
                jnp.zeros((2, 1)), jnp.ones((2, 1, 1)), jnp.ones(2, bool))
    new = old._replace(log_pi=jnp.log(jnp.asarray([0.4, 0.6])),
                       log_A=jnp.log(jnp.asarray([[0.9, 0.1], [0.0, 1.0]])))
    out = H.blend(old, new, 3)
    # ā = (ā_new + (N_p − 1) a) / N_p with N_p = 3:  (0.9 + 2·0.5)/3, (0.1 + 2·0.5)/3;  π the same way.
    np.testing.assert_allclose(np.exp(np.asarray(out.log_A)), [[1.9 / 3, 1.1 / 3], [0.0, 1.0]], rtol=1e-6)
    np.testing.assert_allclose(np.exp(np.asarray(out.log_pi)), [2.4 / 3, 0.6 / 3], rtol=1e-6)
    np.testing.assert_allclose(R.blend(np.array([0.5, 0.5]), np.array([0.9, 0.1]), 3), [1.9 / 3, 1.1 / 3])
    # N_p = 1: the first sequence's estimate is taken as is.
    np.testing.assert_allclose(np.asarray(H.blend(old, new, 1).log_A), np.asarray(new.log_A))


def test_blend_seen_counts_new_entries_zero_for_earlier_sequences():
    # Before: states 0, 1 (of 3 slots) with 0 → 1; the sequence added state 2 and the edge 0 → 2.
    old = H.HMM(jnp.log(jnp.asarray([1.0, 0.0, 0.0])),
                jnp.log(jnp.asarray([[0.5, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])),
                jnp.zeros((3, 1)), jnp.ones((3, 1, 1)), jnp.asarray([True, True, False]))
    old_allowed = jnp.asarray([[True, True, False], [False, True, False], [False, False, False]])
    new = old._replace(log_pi=jnp.log(jnp.asarray([0.4, 0.0, 0.6])),
                       log_A=jnp.log(jnp.asarray([[0.6, 0.1, 0.3], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])),
                       active=jnp.ones(3, bool))
    out = H.blend_seen(old, old_allowed, new, 3)
    pi, a = np.exp(np.asarray(out.log_pi)), np.exp(np.asarray(out.log_A))
    # Old entries as eq. (27): (0.6 + 2·0.5)/3, (0.1 + 2·0.5)/3; the new edge 0 → 2: (0.3 + 2·0)/3.
    np.testing.assert_allclose(a[0], [1.6 / 3, 1.1 / 3, 0.3 / 3], rtol=1e-6)
    np.testing.assert_allclose(a[2], [0.0, 0.0, 1.0])        # the new state's row: its estimate
    np.testing.assert_allclose(pi, [2.4 / 3, 0.0, 0.6 / 3], rtol=1e-6)
    np.testing.assert_allclose(a.sum(axis=1), 1.0, rtol=1e-6)
    # blend() on the grown model would give the new edge the a0 share: not what this one does.
    grown_a = jnp.log(jnp.asarray([[1 / 3, 1 / 3, 1 / 3], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]))
    prior = np.exp(np.asarray(H.blend(old._replace(log_A=grown_a), new, 3).log_A))
    assert prior[0, 2] == pytest.approx((0.3 + 2 / 3) / 3)
    # The NumPy reference, written from the same rule on unpadded arrays.
    rpi, ra = R.blend_seen(np.array([1.0, 0.0]), np.array([[0.5, 0.5], [0.0, 1.0]]),
                           np.array([0.4, 0.0, 0.6]), np.array([[0.6, 0.1, 0.3], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), 3)
    np.testing.assert_allclose(ra, a, rtol=1e-6)
    np.testing.assert_allclose(rpi, pi, rtol=1e-6)
    # N_p = 1: the first sequence's estimate is taken as is.
    np.testing.assert_allclose(np.asarray(H.blend_seen(old, old_allowed, new, 1).log_A), np.asarray(new.log_A))


def _hand_map():
    """A TGARM state of 4 nodes (slots 0..3 of 6) with edges 0→1, 1→2, 2→1 (backward), 1→3."""
    cfg = tgarm.TGARMConfig(capacity=6, dim=2)
    s = tgarm.init(cfg)
    edges = np.zeros((6, 6), bool)
    for i, j in [(0, 1), (1, 2), (2, 1), (1, 3)]:
        edges[i, j] = True
    return s._replace(active=jnp.arange(6) < 4, num_active=jnp.asarray(4, jnp.int32),
                      edges=jnp.asarray(edges), means=jnp.asarray(np.arange(12.0).reshape(6, 2), jnp.float32))


def test_from_tgarm_structure():
    hm = H.from_tgarm(_hand_map(), pi0=0.3, a0=0.2)
    a = np.exp(np.asarray(hm.log_A))
    expect = np.zeros((6, 6))
    expect[0, [0, 1]] = 0.5
    expect[1, [1, 2, 3]] = 1 / 3
    expect[2, 2] = 1.0            # 2→1 goes right-to-left: not a transition
    expect[3, 3] = 1.0
    np.testing.assert_allclose(a, expect, rtol=1e-6)
    np.testing.assert_allclose(np.exp(np.asarray(hm.log_pi)), [0.25] * 4 + [0, 0], rtol=1e-6)
    rpi, ra = R.structure(4, [(0, 1), (1, 2), (2, 1), (1, 3)], 0.3, 0.2)
    np.testing.assert_allclose(a[:4, :4], ra, rtol=1e-6)
    np.testing.assert_allclose(np.exp(np.asarray(hm.log_pi))[:4], rpi, rtol=1e-6)


def test_grow_keeps_learned_entries_and_adds_a0():
    base = _hand_map()
    old_state = base._replace(active=jnp.arange(6) < 3, num_active=jnp.asarray(3, jnp.int32),
                              edges=base.edges.at[1, 3].set(False))
    old = H.from_tgarm(old_state)
    learned = np.exp(np.asarray(old.log_A))
    learned[0] = [0.8, 0.2, 0, 0, 0, 0]
    learned[1] = [0, 0.6, 0.4, 0, 0, 0]
    old = old._replace(log_A=jnp.log(jnp.asarray(learned, jnp.float32)),
                       log_pi=jnp.log(jnp.asarray([0.9, 0.1, 0.0, 0, 0, 0], jnp.float32)))
    old_allowed = H.structure_mask(old_state.active, old_state.edges)
    grown = H.grow(old, old_allowed, base, pi0=0.5, a0=0.25)
    a = np.exp(np.asarray(grown.log_A))
    np.testing.assert_allclose(a[0, :2], [0.8, 0.2], rtol=1e-6)                 # untouched row
    np.testing.assert_allclose(a[1, 1:4], np.array([0.6, 0.4, 0.25]) / 1.25, rtol=1e-6)  # new edge 1→3
    np.testing.assert_allclose(a[3, 3], 1.0)                                    # new state's self-loop
    np.testing.assert_allclose(np.exp(np.asarray(grown.log_pi))[:4], np.array([0.9, 0.1, 0.0, 0.5]) / 1.5,
                               rtol=1e-6)


def test_viterbi_mse_and_generate_on_a_chain():
    means = np.array([[0.0], [1.0], [2.0], [3.0]])
    a = np.array([[0.75, 0.25, 0, 0], [0, 0.75, 0.25, 0], [0, 0, 0.75, 0.25], [0, 0, 0, 1.0]])
    pi = np.array([1.0, 0, 0, 0])
    with np.errstate(divide="ignore"):
        model = H.HMM(jnp.asarray(np.log(pi), jnp.float32), jnp.asarray(np.log(a), jnp.float32),
                      jnp.asarray(means, jnp.float32), jnp.full((4, 1, 1), 0.01, jnp.float32),
                      jnp.ones(4, bool))
    xs = np.repeat(means, 4, axis=0) + 0.05
    mse = float(jax.jit(H.viterbi_mse)(model, jnp.asarray(xs, jnp.float32), jnp.ones(16, bool)))
    np.testing.assert_allclose(mse, 0.05**2, rtol=1e-4)
    motion = np.asarray(jax.jit(H.generate, static_argnums=1)(model, 32))[:, 0]
    assert motion.shape == (32,)
    assert np.all(np.diff(motion) >= -1e-6) and motion[0] == 0.0 and motion[-1] == 3.0
    # The last state has no way out (a_ii = 1): its expected stay is capped, the chain still ends there.
    sampled = np.asarray(jax.jit(H.generate, static_argnums=1)(model, 50, jax.random.PRNGKey(0)))[:, 0]
    assert set(np.unique(sampled)) <= {0.0, 1.0, 2.0, 3.0} and np.all(np.diff(sampled) >= 0)


@functools.lru_cache(maxsize=None)
def _long_fns():
    return jax.jit(H.forward_backward), jax.jit(H.baum_welch_step), jax.jit(H.viterbi)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), far=st.booleans())
def test_property_long_sequences_finite_and_stochastic(seed, far):
    """10,000 steps: the log-likelihood is finite even for data the model explains very badly
    (``far``: 10⁶ standard deviations away), and a Baum–Welch step leaves π and every active row of
    A summing to 1."""
    pi, a, means, covs = random_model(seed % 1000, sparse=True)
    rng = np.random.default_rng(seed)
    t = 10_000
    xs = rng.normal(0.0, 1.0, (t, D)) + (1e3 if far else 0.0)
    valid = rng.random(t) < 0.95
    model = embed(pi, a, means, covs, np.array([0, 1, 2, 4, 5, 7]), 8)
    fb, bw, vit = _long_fns()
    post = fb(model, jnp.asarray(xs, jnp.float32), jnp.asarray(valid))
    assert np.isfinite(float(post.log_likelihood))
    g = np.asarray(post.smoothed_probs)[valid]
    np.testing.assert_allclose(g.sum(axis=1), 1.0, atol=1e-4)
    new = bw(model, jnp.asarray(xs, jnp.float32), jnp.asarray(valid))
    act = np.asarray(model.active)
    np.testing.assert_allclose(np.exp(np.asarray(new.log_pi)).sum(), 1.0, atol=1e-5)
    np.testing.assert_allclose(np.exp(np.asarray(new.log_A))[act].sum(axis=1), 1.0, atol=1e-5)
    path = np.asarray(vit(model, jnp.asarray(xs, jnp.float32), jnp.asarray(valid)))
    assert np.all(act[path[valid]]) and np.all(path[~valid] == -1)


def test_emissions_from_tgarm_whitening_equal_cholesky_path():
    rng = np.random.default_rng(3)
    cfg = tgarm.TGARMConfig(capacity=12, dim=D, cov_floor=1e-4)
    xs = np.cumsum(rng.normal(0, 0.05, (60, D)), axis=0).astype(np.float32)
    state, _ = jax.jit(tgarm.run, static_argnums=0)(cfg, tgarm.make_params(0.85, 0.01), jnp.asarray(xs))
    model = H.from_tgarm(state)
    via_w = np.asarray(jax.jit(H.emission_log_probs)(model, jnp.asarray(xs)))
    via_c = np.asarray(jax.jit(H.emission_log_probs)(model._replace(whiten=None, log_dets=None), jnp.asarray(xs)))
    act = np.asarray(state.active)
    np.testing.assert_allclose(via_w[:, act], via_c[:, act], rtol=1e-5, atol=1e-3)
    assert np.all(np.isneginf(via_w[:, ~act]))


def _left_to_right_band(k):
    """A (k, k) left-to-right transition matrix: stay 0.8, one ahead 0.15, two ahead 0.05 (rows renormalised
    where the band is cut off at the last states)."""
    a = np.zeros((k, k))
    for i in range(k):
        for j, w in zip(range(i, min(i + 3, k)), (0.8, 0.15, 0.05)):
            a[i, j] = w
    return a / a.sum(axis=1, keepdims=True)


def test_underflowing_left_to_right_case_matches_hmmlearn():
    """A left-to-right band with peaked emissions (TGAR-HMM-like): filtered mass spans far more than
    float32's exp range, the fallback rows are taken, and the result still equals hmmlearn's."""
    k, t = 16, 120
    a = _left_to_right_band(k)
    pi = np.full(k, 1.0 / k)
    rng = np.random.default_rng(0)
    pos = np.cumsum(rng.gamma(1.0, k / t, t))
    log_b = -0.5 * ((pos[:, None] - np.arange(k)[None, :]) / 0.3) ** 2
    assert np.ptp(log_b, axis=1).max() > 200          # far beyond exp's float32 range
    from hmmlearn import _hmmc

    ll_ref, fwd = _hmmc.forward_log(pi, a, log_b)
    bwd = _hmmc.backward_log(pi, a, log_b)
    g = fwd + bwd
    g = np.exp(g - g.max(axis=1, keepdims=True))
    g /= g.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore"):
        post = jax.jit(H.smoother_from_log_probs)(jnp.asarray(np.log(pi), jnp.float32),
                                                  jnp.asarray(np.log(a), jnp.float32),
                                                  jnp.asarray(log_b, jnp.float32), jnp.ones(t, bool))
    np.testing.assert_allclose(float(post.log_likelihood), ll_ref, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(post.smoothed_probs), g, atol=1e-4)


# ----------------------------------------------------------------------------- fast paths


def _random_log_a(rng, k, degree, shape=()):
    """log A with at most ``degree`` finite entries per column (forward predecessors)."""
    la = np.full(shape + (k, k), -np.inf)
    for idx in np.ndindex(*shape):
        for j in range(k):
            for i in rng.choice(k, size=int(rng.integers(0, degree + 1)), replace=False):
                la[idx + (i, j)] = rng.normal(-1.0, 1.0)
    return la


def _band_log_a(rng, k, offsets, shape=()):
    la = np.full(shape + (k, k), -np.inf)
    for i in range(k):
        for d in offsets:
            if 0 <= i + d < k and rng.random() < 0.8:
                la[..., i, i + d] = rng.normal(-1.0, 1.0)
    return la


@pytest.mark.parametrize("k,degree,per_row", [(40, 2, False), (40, 4, True), (70, 8, False), (40, 40, True),
                                              (40, "band", False), (33, "wide band", False)])
def test_fallback_pieces_equal_their_dense_forms(k, degree, per_row):
    """The bit-set reachability equals the (K, K) product test, and the gathered max-plus over the
    predecessor lists equals the dense max-plus exactly, for both directions (K across several 32-bit
    words, not a multiple of 32)."""
    rng = np.random.default_rng(k + len(str(degree)))
    b = 5
    if degree == "band":              # a left-to-right band: 3 diagonals
        la = _band_log_a(rng, k, (0, 1, 3))
    elif degree == "wide band":       # more diagonals than the diagonal form takes
        la = _band_log_a(rng, k, (0, 1, 2, 5, -1))
    else:
        la = _random_log_a(rng, k, degree, (b,) if per_row else ())
    with np.errstate(over="ignore"):
        a = np.exp(la)
    v = rng.normal(0.0, 30.0, (b, k))
    v[rng.random((b, k)) < 0.3] = -np.inf
    lv = jnp.asarray(v, jnp.float32)
    for transpose in (True, False):
        tr = H._transition(jnp.asarray(a, jnp.float32), jnp.asarray(la, jnp.float32), transpose)
        m = np.swapaxes(a, -1, -2) if transpose else a
        m = np.broadcast_to(m, (b, k, k))
        reach = np.einsum("bi,boi->bo", np.isfinite(v).astype(np.float64), m) > 0
        np.testing.assert_array_equal(np.asarray(H._reachable(tr, lv)), reach)
        dense = np.asarray(H._max_plus_dense(tr, lv))
        sizes = H._sparse_sizes(k)
        most = int(np.isfinite(la).sum(axis=-2 if transpose else -1).max())   # predecessors of an output
        assert int(tr.branch) == sum(most > r for r in sizes)
        for size in sizes:
            if size >= most:
                np.testing.assert_array_equal(np.asarray(H._max_plus_sparse(tr, lv, size)), dense)
        if tr.diag_ok is not None:     # shared matrices: the diagonal form when few diagonals are used
            rows, cols = np.nonzero(np.isfinite(np.swapaxes(la, -1, -2) if transpose else la))
            assert bool(tr.diag_ok) == (len(set((rows - cols).tolist())) <= H._DIAGONALS)
            if bool(tr.diag_ok):
                np.testing.assert_array_equal(np.asarray(H._max_plus_diagonal(tr, lv)), dense)


def _peaked_case(seed, k, t, dense):
    """A model whose emissions are hundreds of nats apart (the fallback is taken): a left-to-right band
    (the diagonal fallback), the band with a few long jumps (the gathered one), or a dense matrix (more
    predecessors than any gathered list: the dense fallback)."""
    rng = np.random.default_rng(seed)
    if dense == "jumps":
        a = np.zeros((k, k))
        for i in range(k):
            a[i, i] = 0.8
            if i + 1 < k:
                a[i, i + 1] = 0.15
            j = int(rng.integers(i, k))
            a[i, j] += 0.05
        a /= a.sum(axis=1, keepdims=True)
    elif dense:
        a = rng.dirichlet(np.ones(k), size=k)
    else:
        a = _left_to_right_band(k)
    pi = np.full(k, 1.0 / k)
    pos = np.cumsum(rng.gamma(1.0, k / t, t))
    log_b = -0.5 * ((pos[:, None] - np.arange(k)[None, :]) / 0.3) ** 2 + rng.normal(0.0, 0.5, (t, k))
    return pi, a, log_b


@pytest.mark.parametrize("dense", [False, "jumps", True])
def test_peaked_emissions_match_hmmlearn_on_every_fallback(dense):
    from hmmlearn import _hmmc

    pi, a, log_b = _peaked_case(1, 24, 90, dense)
    ll_ref, fwd = _hmmc.forward_log(pi, a, log_b)
    g = fwd + _hmmc.backward_log(pi, a, log_b)
    g = np.exp(g - g.max(axis=1, keepdims=True))
    g /= g.sum(axis=1, keepdims=True)
    tr = H._transition(jnp.asarray(a, jnp.float32), jnp.log(jnp.asarray(a, jnp.float32)), True)  # -inf where 0
    assert bool(tr.diag_ok) == (dense is False)
    n = len(H._sparse_sizes(24))
    assert (int(tr.branch) == n) == (dense is True)          # a gathered list, or dense
    with np.errstate(divide="ignore"):
        lp, la = jnp.asarray(np.log(pi), jnp.float32), jnp.asarray(np.log(a), jnp.float32)
    post = jax.jit(H.smoother_from_log_probs)(lp, la, jnp.asarray(log_b, jnp.float32), jnp.ones(90, bool))
    np.testing.assert_allclose(float(post.log_likelihood), ll_ref, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(post.smoothed_probs), g, atol=1e-4)


def test_vmapped_smoother_equals_each_sequence_alone():
    """Under vmap the fallback and padded-step branches are decided over the whole batch; each
    sequence's posterior is still its own (sequences of different lengths, one needing the fallback)."""
    pi, a, lb_peak = _peaked_case(2, 16, 60, False)
    rng = np.random.default_rng(3)
    log_b = np.stack([lb_peak, rng.normal(0.0, 1.0, (60, 16)), lb_peak[::-1]])
    valid = np.arange(60)[None, :] < np.array([60, 23, 41])[:, None]
    with np.errstate(divide="ignore"):
        lp, la = jnp.asarray(np.log(pi), jnp.float32), jnp.asarray(np.log(a), jnp.float32)
    one = jax.jit(H.smoother_from_log_probs)
    batched = jax.jit(jax.vmap(H.smoother_from_log_probs, in_axes=(None, None, 0, 0)))(
        lp, la, jnp.asarray(log_b, jnp.float32), jnp.asarray(valid))
    for i in range(3):
        alone = one(lp, la, jnp.asarray(log_b[i], jnp.float32), jnp.asarray(valid[i]))
        for got, want in zip(jax.tree.map(lambda x: x[i], batched), alone):
            np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-6, atol=1e-6)
        assert np.isfinite(float(alone.log_likelihood))


def test_log_likelihood_per_model_over_the_filled_slots_equals_all_slots():
    """``num_models`` scores slots 0..n−1 only (−inf after), each as the whole stack would; models with
    inactive states anywhere, a padded sequence, and a batch of banks with different ``n`` under vmap."""
    k, t, m = 20, 50, 6
    models = []
    for s in range(m):
        pi, a, means, covs = random_model(20 + s, k=5, sparse=s % 2 == 0)
        models.append(embed(pi, a, means, covs, np.array([0, 3, 4, 9, 17]) + s % 3, k))
    stack = jax.tree.map(lambda *x: jnp.stack(x), *models)
    xs = jnp.asarray(sample(5, *random_model(20, k=5)[:4], t), jnp.float32)
    valid = jnp.asarray(np.arange(t) < 37)
    full = np.asarray(jax.jit(H.log_likelihood_per_model)(stack, xs, valid))
    assert np.all(np.isfinite(full))
    fn = jax.jit(H.log_likelihood_per_model)
    for n in (0, 1, 4, 6):
        got = np.asarray(fn(stack, xs, valid, jnp.asarray(n, jnp.int32)))
        np.testing.assert_allclose(got[:n], full[:n], rtol=1e-6)
        assert np.all(np.isneginf(got[n:]))
    ns = jnp.asarray([2, 6, 3], jnp.int32)
    banks = jax.tree.map(lambda x: jnp.stack([x] * 3), stack)
    got = np.asarray(jax.jit(jax.vmap(H.log_likelihood_per_model, in_axes=(0, None, None, 0)))(banks, xs, valid, ns))
    for i, n in enumerate(np.asarray(ns)):
        np.testing.assert_allclose(got[i, :n], full[:n], rtol=1e-6)
        assert np.all(np.isneginf(got[i, n:]))
