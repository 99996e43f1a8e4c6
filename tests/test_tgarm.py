"""TGARM (selfimitate_jax.tgarm) against the NumPy reference written from Algorithm 1."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from selfimitate_jax import tgarm
from selfimitate_jax.errors import InputError
from selfimitate_jax.reference.tgarm import ReferenceTGARM

DIM = 4
T = 120
CFG = tgarm.TGARMConfig(capacity=32, dim=DIM, cov_floor=1e-4)


@functools.lru_cache(maxsize=None)
def _run(cfg):
    return jax.jit(functools.partial(tgarm.run, cfg))


def random_walk(seed, t=T, dim=DIM, step=0.05):
    rng = np.random.default_rng(seed)
    # A walk with pauses (static stretches, as joints in stillness) and a few jumps.
    steps = rng.normal(0.0, step, (t, dim))
    steps[rng.random(t) < 0.2] = 0.0
    steps[rng.random(t) < 0.03] *= 20.0
    return np.cumsum(steps, axis=0).astype(np.float32)


def compare(state, info, ref, winners_ref, rtol=1e-4, atol=2e-5):
    n = len(ref.nodes)
    assert int(state.num_active) == n
    np.testing.assert_array_equal(np.asarray(info.winner), np.asarray(winners_ref))
    np.testing.assert_array_equal(np.asarray(state.active), np.arange(CFG.capacity) < n)
    np.testing.assert_array_equal(np.asarray(state.edges), ref.edge_matrix(CFG.capacity))
    np.testing.assert_allclose(np.asarray(state.counts[:n]), ref.counts(), rtol=0, atol=0)
    np.testing.assert_allclose(np.asarray(state.means[:n]), ref.means(), rtol=rtol, atol=atol)
    np.testing.assert_allclose(np.asarray(state.covs[:n]), ref.covs(), rtol=rtol, atol=atol)
    assert int(state.num_overflow) == ref.num_overflow


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("rho,gamma", [(0.85, 0.01), (0.6, 0.05)])
def test_matches_reference_on_random_sequences(seed, rho, gamma):
    xs = random_walk(seed)
    params = tgarm.make_params(rho, gamma)
    state, info = _run(CFG)(params, jnp.asarray(xs), jnp.ones(T, bool))
    ref = ReferenceTGARM(rho, gamma, DIM, CFG.cov_floor, CFG.capacity)
    winners = ref.learn_sequence(xs.astype(np.float64))
    assert 2 < len(ref.nodes)  # the case exercises matching and creation
    compare(state, info, ref, winners)


def test_incremental_sequences_and_padding_match_reference():
    """Two sequences into one map (prev_winner reset between them); the second padded."""
    a, b = random_walk(10, t=80), random_walk(11, t=60)
    params = tgarm.make_params(0.85, 0.02)
    pad = np.concatenate([b, np.full((40, DIM), 99.0, np.float32)])  # garbage in the padding
    valid = np.arange(100) < 60
    s1, _ = _run(CFG)(params, jnp.asarray(a), jnp.ones(80, bool))
    s2, info = _run(CFG)(params, jnp.asarray(pad), jnp.asarray(valid), s1)
    ref = ReferenceTGARM(0.85, 0.02, DIM, CFG.cov_floor, CFG.capacity)
    ref.learn_sequence(a.astype(np.float64))
    winners = ref.learn_sequence(b.astype(np.float64)) + [-1] * 40
    compare(s2, info, ref, winners)
    assert int(s2.num_samples) == 140


def test_non_finite_observations_are_skipped_and_flagged():
    """A NaN or inf observation is not learned (the map is the one the finite frames alone make, as the
    reference learns them) and is flagged in ``info.finite``; ``num_samples`` counts the finite ones.
    Before, the NaN became a node's mean and every later likelihood against that node was NaN."""
    xs = random_walk(4)
    bad = xs.copy()
    bad[[7, 50]] = np.nan
    bad[90, 1] = np.inf
    params = tgarm.make_params(0.85, 0.01)
    state, info = _run(CFG)(params, jnp.asarray(bad), jnp.ones(T, bool))
    keep = np.ones(T, bool)
    keep[[7, 50, 90]] = False
    np.testing.assert_array_equal(np.asarray(info.finite), keep)
    ref = ReferenceTGARM(0.85, 0.01, DIM, CFG.cov_floor, CFG.capacity)
    winners = np.full(T, -1)
    winners[keep] = ref.learn_sequence(xs[keep].astype(np.float64))
    compare(state, info, ref, winners)
    assert int(state.num_samples) == T - 3
    assert all(np.isfinite(np.asarray(a, np.float64)).all() for a in (state.means, state.covs, state.log_dets))
    for start in (state, tgarm.init(CFG)):  # the one-step API too, on a full map and on one with room
        one, step_info = tgarm.update(CFG, params, start, jnp.full((DIM,), jnp.nan))
        assert not bool(step_info.finite) and int(step_info.winner) == -1
        assert not (bool(step_info.created) or bool(step_info.matched) or bool(step_info.overflow))
        assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(start)))


def test_reset_and_search_equals_best_passing_node():
    """The most likely node fails vigilance, a broader one passes: both versions choose the broad one,
    and the reference got there through Algorithm 1's reset (its first winner was the narrow node)."""
    dim = 2
    cfg = tgarm.TGARMConfig(capacity=4, dim=dim, cov_floor=1e-6)
    narrow_mean, broad_mean = np.array([0.02, 0.0]), np.array([0.1, 0.0])
    narrow_cov, broad_cov = 1e-4 * np.eye(dim), np.eye(dim)
    x = np.zeros(dim)
    state = tgarm.init(cfg)
    state = state._replace(
        means=state.means.at[0].set(jnp.asarray(narrow_mean, jnp.float32))
        .at[1].set(jnp.asarray(broad_mean, jnp.float32)),
        covs=state.covs.at[0].set(jnp.asarray(narrow_cov, jnp.float32))
        .at[1].set(jnp.asarray(broad_cov, jnp.float32)),
        counts=state.counts.at[:2].set(5.0),
        active=state.active.at[:2].set(True),
        num_active=jnp.asarray(2, jnp.int32),
    )
    state = jax.jit(tgarm.refresh, static_argnums=1)(state, cfg)
    params = tgarm.make_params(0.85, 0.01)
    new, info = jax.jit(tgarm.update, static_argnums=0)(cfg, params, state, jnp.asarray(x, jnp.float32))

    ref = ReferenceTGARM(0.85, 0.01, dim, 1e-6, 4)
    from selfimitate_jax.reference.tgarm import Node

    ref.nodes = [Node(5.0, narrow_mean.copy(), narrow_cov.copy()), Node(5.0, broad_mean.copy(), broad_cov.copy())]
    l_narrow, d_narrow = ref.likelihood(ref.nodes[0], x)
    l_broad, d_broad = ref.likelihood(ref.nodes[1], x)
    assert l_narrow > l_broad and math.exp(-0.5 * d_narrow) < 0.85 <= math.exp(-0.5 * d_broad)
    assert ref.learn(x) == 1
    assert int(info.winner) == 1 and bool(info.matched) and not bool(info.created)
    np.testing.assert_allclose(np.asarray(new.means[1]), ref.nodes[1].mean, atol=1e-6)
    np.testing.assert_allclose(np.asarray(new.covs[1]), ref.nodes[1].cov, atol=1e-6)


def test_new_node_starts_at_gamma_identity():
    params = tgarm.make_params(0.85, 0.03)
    x = jnp.asarray([0.1, -0.2, 0.3, 0.0], jnp.float32)
    state, info = jax.jit(tgarm.update, static_argnums=0)(CFG, params, tgarm.init(CFG), x)
    assert bool(info.created) and int(state.num_active) == 1 and float(state.counts[0]) == 1.0
    np.testing.assert_allclose(np.asarray(state.means[0]), np.asarray(x))
    np.testing.assert_allclose(np.asarray(state.covs[0]), 0.03 * np.eye(DIM), rtol=1e-6, atol=1e-8)


def test_overflow_is_counted_and_matches_reference():
    cfg = tgarm.TGARMConfig(capacity=3, dim=DIM, cov_floor=1e-4)
    xs = random_walk(5)
    params = tgarm.make_params(0.85, 0.01)
    state, info = _run(cfg)(params, jnp.asarray(xs), jnp.ones(T, bool))
    ref = ReferenceTGARM(0.85, 0.01, DIM, 1e-4, 3)
    winners = ref.learn_sequence(xs.astype(np.float64))
    assert int(state.num_active) == 3
    assert int(state.num_overflow) == ref.num_overflow > 0
    assert int(np.asarray(info.overflow).sum()) == int(state.num_overflow)
    np.testing.assert_array_equal(np.asarray(info.winner), winners)


def test_vmap_over_rho_gamma_equals_loop():
    xs = jnp.asarray(random_walk(7))
    valid = jnp.ones(T, bool)
    grid = tgarm.make_params(jnp.asarray([0.5, 0.85, 0.95, 0.85]), jnp.asarray([0.01, 0.01, 0.05, 0.2]))
    batched, binfo = jax.jit(jax.vmap(lambda p: tgarm.run(CFG, p, xs, valid)))(grid)
    for i in range(4):
        one, info = _run(CFG)(jax.tree.map(lambda a: a[i], grid), xs, valid)
        for got, want in zip(jax.tree.leaves((batched, binfo)), jax.tree.leaves((one, info))):
            got, want = np.asarray(got[i]), np.asarray(want)
            if want.dtype.kind in "biu":     # decisions: nodes, winners, edges, counters
                np.testing.assert_array_equal(got, want)
            else:
                # Batched and single eigh round differently: compare to float32 resolution of each
                # array's scale (Γ^-½ has entries up to ε^-½ = 100).
                np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6 * max(1.0, np.abs(want).max()))
    # The grid does change the result (the loop comparison is not vacuous).
    assert len(set(np.asarray(batched.num_active).tolist())) > 1


def test_vmap_over_sequences_of_different_lengths_equals_loop():
    """Under vmap a step padded in every member is skipped outright and one padded in some members
    leaves those unchanged: each member's map is the one it learns alone (padding in the middle too)."""
    xs = jnp.asarray(np.stack([random_walk(s) for s in (11, 12, 13)]))
    valid = np.arange(T)[None, :] < np.array([T, 37, 80])[:, None]
    valid[2, 10:20] = False
    params = tgarm.make_params(0.85, 0.01)
    batched, binfo = jax.jit(jax.vmap(lambda x, v: tgarm.run(CFG, params, x, v)))(xs, jnp.asarray(valid))
    for i in range(3):
        one, info = _run(CFG)(params, xs[i], jnp.asarray(valid[i]))
        for got, want in zip(jax.tree.leaves((batched, binfo)), jax.tree.leaves((one, info))):
            got, want = np.asarray(got[i]), np.asarray(want)
            if want.dtype.kind in "biu":
                np.testing.assert_array_equal(got, want)
            else:
                np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6 * max(1.0, np.abs(want).max()))
        assert int(one.num_samples) == int(valid[i].sum())
    assert np.all(np.asarray(binfo.winner)[~valid] == -1)


def test_no_retrace_for_new_param_values():
    traces = []

    def f(p, xs, v):
        traces.append(1)
        return tgarm.run(CFG, p, xs, v)

    g = jax.jit(f)
    xs, v = jnp.asarray(random_walk(1)), jnp.ones(T, bool)
    for rho in (0.5, 0.7, 0.9):
        g(tgarm.make_params(rho, 0.01), xs, v)
    assert len(traces) == 1


def test_bad_config_is_input_error():
    with pytest.raises(InputError, match="capacity"):
        tgarm.TGARMConfig(capacity=0)
    with pytest.raises(InputError, match="cov_floor"):
        tgarm.TGARMConfig(cov_floor=0.0)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), rho=st.floats(0.05, 0.99), gamma=st.floats(1e-4, 1.0),
       scale=st.sampled_from([0.0, 1e-3, 0.05, 1.0]))
def test_property_buffer_invariants_and_spd(seed, rho, gamma, scale):
    xs = random_walk(seed, step=scale) if scale > 0 else np.zeros((T, DIM), np.float32)
    rng = np.random.default_rng(seed)
    valid = rng.random(T) < 0.9
    state, info = _run(CFG)(tgarm.make_params(rho, gamma), jnp.asarray(xs), jnp.asarray(valid))
    active = np.asarray(state.active)
    n = int(state.num_active)
    assert n == active.sum() and np.all(active[:n]) and not np.any(active[n:])
    covs = np.asarray(state.covs[:n], np.float64)
    np.testing.assert_allclose(covs, np.swapaxes(covs, 1, 2), atol=1e-7)
    assert np.all(np.linalg.eigvalsh(covs) >= CFG.cov_floor * (1 - 1e-3))
    # The derived whitening and log-determinant agree with the covariances.
    w = np.asarray(state.whiten[:n], np.float64)
    prec = np.swapaxes(w, 1, 2) @ w
    np.testing.assert_allclose(prec @ covs, np.broadcast_to(np.eye(DIM), covs.shape), atol=2e-3)
    np.testing.assert_allclose(np.asarray(state.log_dets[:n]), np.linalg.slogdet(covs)[1], rtol=1e-4, atol=1e-3)
    edges = np.asarray(state.edges)
    assert not edges[~active].any() and not edges[:, ~active].any() and not np.diag(edges).any()
    assert np.asarray(state.counts[:n]).sum() + int(state.num_overflow) == valid.sum()
    assert np.all(np.asarray(info.winner)[~valid] == -1)
