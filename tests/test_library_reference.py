"""The JAX action library equals its sequential NumPy oracle (reference/library.py) on joint-like data."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from selfimitate_jax import library
from selfimitate_jax.reference import library as ref


def _segments(seed=0, num=6, dim=4):
    """Smooth trajectories of three kinds (repeated), like raise/lower actions of a few joints."""
    rng = np.random.default_rng(seed)
    kinds = [rng.normal(size=(2, dim)) for _ in range(3)]
    segs = []
    for i in range(num):
        a, b = kinds[i % 3]
        t = np.linspace(0, 1, int(rng.integers(14, 22)))[:, None]
        ease = 0.5 - 0.5 * np.cos(np.pi * t)
        segs.append((a + (b - a) * ease + 0.01 * rng.normal(size=(len(t), dim))).astype(np.float32))
    return segs


@pytest.mark.parametrize("rho, gamma, blend", [(0.6, 0.05, "seen"), (0.9, 0.02, "seen"), (0.9, 0.02, "prior")])
def test_jax_library_equals_numpy_reference(rho, gamma, blend):
    segs = _segments()
    dim = segs[0].shape[1]
    cfg = dataclasses.replace(library.default_config(dim=dim, num_models=4, capacity=24), blend=blend)
    params = library.make_params(rho=rho, gamma=gamma)
    padded, valid = library.segments_from_bounds(np.concatenate(segs), _bounds(segs), length=24)
    state, info = jax.jit(library.learn_segments, static_argnums=0)(cfg, params, jnp.asarray(padded),
                                                                     jnp.asarray(valid))
    summary = library.summary_row(library.summarize(cfg, params, state, info, jnp.asarray(padded),
                                                    jnp.asarray(valid)))
    winners = []
    models, assignment, overflow = ref.learn_segments(segs, rho=rho, gamma=gamma, num_models=4, capacity=24,
                                                      winners=winners, blend=blend)
    expected = ref.summarize(models, assignment, segs, winners)
    assert expected["num_models"] >= 2 and expected["num_nodes"] > 2 * expected["num_models"]  # non-trivial case

    np.testing.assert_array_equal(np.asarray(info.model), assignment)
    assert int(state.num_model_overflow) == overflow
    assert summary["num_nodes"] == expected["num_nodes"] and summary["num_models"] == expected["num_models"]
    for m, model in enumerate(models):
        k = len(model.tgarm.nodes)
        np.testing.assert_allclose(np.asarray(state.tgarm.means[m, :k]), model.tgarm.means(), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(np.exp(np.asarray(state.log_pi[m, :k])), model.pi, rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(np.exp(np.asarray(state.log_A[m, :k, :k])), model.a, rtol=1e-4, atol=1e-6)
        np.testing.assert_array_equal(np.asarray(state.visits[m, :k]), [model.visits.get(j, 0) for j in range(k)])
    assert int(np.asarray(state.visits).sum()) > int(np.asarray(state.num_seen).sum())  # nodes per segment
    assert summary["mse"] == pytest.approx(expected["mse"], rel=1e-4, abs=1e-7)
    assert summary["mse_nodes"] == pytest.approx(expected["mse_nodes"], rel=1e-4, abs=1e-7)
    for s, w in enumerate(winners):  # the node that learned each frame, as the reference's TGARM says
        np.testing.assert_array_equal(np.asarray(info.winners[s, :len(w)]), w)
        assert np.all(np.asarray(info.winners[s, len(w):]) == -1)
    assert expected["mse_nodes"] > 0.0


def _bounds(segs):
    out, start = [], 0
    for s in segs:
        out.append((start, start + len(s) - 1))
        start += len(s)
    return out
