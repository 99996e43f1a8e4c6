"""Inc-KSFA (selfimitate_jax.ksfa) against batch kernel SFA and the NumPy incremental reference."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from selfimitate_jax import ksfa
from selfimitate_jax.errors import InputError
from selfimitate_jax.reference import ksfa as ref

W_, H_ = 10, 8  # small frames keep the default suite fast
M_ = W_ * H_


def blob_stream(num=240, moves=((40, 80, 0.0, 5.0), (130, 170, 5.0, 0.0)), noise=0.01, seed=0,
                size=(W_, H_), width=1.5):
    """A Gaussian blob that rests, moves (cosine ease), rests: frames (num, h*w) in [0, 1]."""
    w, h = size
    rng = np.random.default_rng(seed)
    pos = np.zeros(num)
    cur = 0.0
    for t in range(num):
        for a, b, p0, p1 in moves:
            if a <= t < b:
                cur = p0 + (p1 - p0) * (0.5 - 0.5 * np.cos(np.pi * (t - a) / (b - a)))
            elif t == b:
                cur = p1
        pos[t] = cur
    yy, xx = np.mgrid[0:h, 0:w]
    frames = 0.3 + 0.6 * np.exp(-((xx[None] - 2 - pos[:, None, None]) ** 2
                                  + (yy[None] - h / 2) ** 2) / (2 * width**2))
    frames = frames + rng.normal(0.0, noise, frames.shape)
    return np.clip(frames, 0, 1).reshape(num, -1), pos


def sines(num=400, dim=6, seed=0):
    """A random linear mixture of sines of different speeds; the slowest source is known."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, num)
    freqs = np.array([1.0, 3.0, 7.0, 11.0, 17.0, 23.0])[:dim]
    src = np.sin(freqs[None, :] * t[:, None] + rng.uniform(0, 2 * np.pi, dim))
    mix = rng.normal(size=(dim, dim))
    return src @ mix.T, src


@functools.lru_cache(maxsize=None)
def _jit_run(cfg):
    return jax.jit(functools.partial(ksfa.run, cfg))


def _run64(cfg, params, xs, dictionary=None):
    """Run in float64; ``params`` is a dict of make_params keywords (built in float64 here)."""
    with jax.enable_x64(True):
        p = ksfa.make_params(**params, dtype=jnp.float64)
        st0 = ksfa.init(cfg, p, dictionary=dictionary)
        st, info = ksfa.run(cfg, p, jnp.asarray(xs, jnp.float64), jnp.ones(len(xs), bool), st0)
        return jax.tree.map(np.asarray, st), jax.tree.map(np.asarray, info)


# ----------------------------------------------------------------------------------- batch equivalence
def test_incremental_equals_batch_on_slow_subspace():
    """Same dictionary, no truncation, float64: the incremental W spans the batch slow subspace."""
    xs, _ = blob_stream(num=200, noise=0.02)
    rng = np.random.default_rng(1)
    dictionary = xs[rng.choice(len(xs), 12, replace=False)]
    cfg = ksfa.KSFAConfig(frame_size=(W_, H_), capacity=12, rank=12, num_slow=3, dtype="float64")
    params = dict(sigma=0.15, admit=0.0, noise_floor=0.0)  # admit 0: never admit
    st, info = _run64(cfg, params, xs, dictionary)
    assert int(st.num_admitted) == 0
    # The first frame only seeds the statistics; batch SFA of the same features, Eqs. (5)–(7).
    z = ref.kernel_features(xs[1:], dictionary, "rbf", 0.15)
    w_batch, h_batch, mean = ref.batch_sfa(z, 3)
    np.testing.assert_allclose(st.mean, mean, rtol=1e-10, atol=1e-12)
    # the whitening SVD equals the batch one
    sv = np.linalg.svd(z - mean, compute_uv=False)
    np.testing.assert_allclose(st.sing, sv[:12], rtol=1e-8, atol=1e-10)
    w_inc = st.proj
    # eigenvalues: h of the J slowest directions
    with jax.enable_x64(True):
        _, h_j, _ = ksfa.slow_features(cfg, ksfa.make_params(**params, dtype=jnp.float64),
                                       jax.tree.map(jnp.asarray, st))
    np.testing.assert_allclose(np.asarray(h_j), h_batch, rtol=1e-7, atol=1e-10)
    cov = np.cov(z.T, bias=True)
    dist = ref.subspace_distance(w_inc, w_batch, metric=cov + 1e-12 * np.eye(12))
    assert dist < 1e-6, dist
    # and the slow outputs themselves agree up to sign
    y_inc = ref.slow_outputs(z, w_inc, mean)
    y_bat = ref.slow_outputs(z, w_batch, mean)
    for j in range(3):
        c = np.corrcoef(y_inc[:, j], y_bat[:, j])[0, 1]
        assert abs(c) > 1 - 1e-8, (j, c)


def test_mu_from_spectrum_is_the_mean_delta_under_current_features():
    """Eq. (17) equals the mean over all past derivatives of ‖Wᵀ ż‖² (exact, fixed dictionary)."""
    xs, _ = blob_stream(num=150)
    dictionary = xs[::15]
    cfg = ksfa.KSFAConfig(frame_size=(W_, H_), capacity=len(dictionary), rank=len(dictionary),
                          num_slow=4, dtype="float64")
    params = dict(sigma=0.15, admit=0.0, noise_floor=0.0)
    st, info = _run64(cfg, params, xs, dictionary)
    z = ref.kernel_features(xs[1:], dictionary, "rbf", 0.15)
    direct = np.mean(np.sum((np.diff(z, axis=0) @ st.proj) ** 2, axis=1))
    np.testing.assert_allclose(st.mu, direct, rtol=1e-9)


def test_mu_agrees_with_running_mean_of_delta():
    """Eq. (17) (spectrum) tracks the running mean of the online δ on a stream of repeated motions.

    Both are discounted with the same λ: with equal weights (λ = 1) the running mean keeps the huge δ
    of the first frames, seen through features that had not settled yet, while Eq. (17) re-evaluates
    all of the past under the current features; once that transient is forgotten the two agree.
    """
    moves = tuple((a, a + 40, 0.0 if i % 2 == 0 else 5.0, 5.0 if i % 2 == 0 else 0.0)
                  for i, a in enumerate(range(30, 3000, 100)))
    xs, _ = blob_stream(num=3000, moves=moves)
    cfg = ksfa.KSFAConfig(frame_size=(W_, H_), capacity=16, rank=8, num_slow=3, dtype="float64")
    st, info = _run64(cfg, dict(sigma=0.15, admit=0.7, forget=0.995), xs)
    ratio = info.mu[-500:] / info.mu_running[-500:]
    assert abs(np.median(ratio) - 1.0) < 0.1, np.median(ratio)
    assert np.all(np.abs(ratio - 1.0) < 0.3), (ratio.min(), ratio.max())


# ----------------------------------------------------------------------------------- NumPy reference
@pytest.mark.parametrize("policy,lag", [("replace_lru", 1), ("freeze", 1), ("replace_lru", 3)])
def test_jax_matches_numpy_incremental_reference(policy, lag):
    """Full loop with novelty admissions and a dictionary that fills (float64)."""
    xs, _ = blob_stream(num=220, moves=((30, 70, 0.0, 6.0), (100, 130, 6.0, 1.0),
                                        (150, 190, 1.0, 5.0)))
    cap = 4
    cfg = ksfa.KSFAConfig(frame_size=(W_, H_), capacity=cap, rank=4, num_slow=2, dtype="float64",
                          full_policy=policy, lag=lag)
    params = dict(sigma=0.1, admit=0.8, noise_floor=1e-9)
    st, info = _run64(cfg, params, xs)
    r = ref.IncrementalKSFA(M_, capacity=cap, rank=4, num_slow=2, sigma=0.1, admit=0.8,
                            noise_floor=1e-9, full_policy=policy, lag=lag)
    out = [r.update(x) for x in xs]
    d_ref = np.array([o["delta"] for o in out])
    z_ref = np.array([o["zeta"] for o in out])
    adm = np.array([o["admitted"] for o in out])
    np.testing.assert_array_equal(info.admitted, adm)
    assert int(st.num_active) == int(r.active.sum()) == cap  # the dictionary did fill
    if policy == "replace_lru":
        assert int(st.num_replaced) == r.num_replaced > 0
    else:
        assert int(st.num_refused) == r.num_refused > 0
    np.testing.assert_allclose(info.delta, d_ref, rtol=1e-6, atol=1e-9 * d_ref.max())
    np.testing.assert_allclose(info.zeta, z_ref, rtol=1e-6, atol=1e-9 * z_ref.max())
    np.testing.assert_allclose(st.atoms, r.atoms)


def test_clear_row_downdate_is_exact():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(9, 30))
    u, d, _ = np.linalg.svd(x, full_matrices=False)
    with jax.enable_x64(True):
        b, s = ksfa._svd_clear_row(jnp.asarray(u[:, :6]), jnp.asarray(d[:6]), 4)
        b, s = np.asarray(b), np.asarray(s)
    y = (u[:, :6] * d[:6])
    y[4] = 0.0
    np.testing.assert_allclose(s, np.linalg.svd(y, compute_uv=False), rtol=1e-10)
    np.testing.assert_allclose((b * s) @ (b * s).T, y @ y.T, atol=1e-10)


# ----------------------------------------------------------------------------------- linear SFA
def test_linear_kernel_agrees_with_sksfa():
    sksfa = pytest.importorskip("sksfa")
    xs, src = sines(num=600, dim=6)
    cfg = ksfa.KSFAConfig(frame_size=(6, 1), capacity=6, rank=6, num_slow=2, kernel="linear",
                          dtype="float64")
    params = dict(admit=0.0, noise_floor=0.0)
    scaled = xs / 4.0 + 0.5
    st, info = _run64(cfg, params, scaled, np.eye(6))
    z = scaled[1:] / 6.0  # the linear kernel map over the identity dictionary: a·e_k / m
    y_inc = (z - st.mean) @ st.proj[:, 0]
    y_sk = sksfa.SFA(n_components=1).fit_transform(xs[1:])[:, 0]
    c = np.corrcoef(y_inc, y_sk)[0, 1]
    assert abs(c) > 0.99, c
    assert abs(np.corrcoef(y_inc, src[1:, 0])[0, 1]) > 0.99  # and it is the slowest source


# ----------------------------------------------------------------------------------- JAX properties
CFG = ksfa.KSFAConfig(frame_size=(W_, H_), capacity=16, rank=8, num_slow=3)
PARAMS = ksfa.make_params(sigma=0.15, admit=0.7)


def test_jit_equals_eager():
    xs, _ = blob_stream(num=40, moves=((10, 30, 0.0, 5.0),))
    st_j, info_j = _jit_run(CFG)(PARAMS, jnp.asarray(xs, jnp.float32), jnp.ones(40, bool))
    with jax.disable_jit():
        st = ksfa.init(CFG, PARAMS)
        zs = []
        for x in xs:
            st, inf = ksfa.update(CFG, PARAMS, st, jnp.asarray(x, jnp.float32))
            zs.append(float(inf.zeta))
    np.testing.assert_allclose(np.asarray(info_j.zeta), zs, rtol=2e-3, atol=1e-4)
    np.testing.assert_allclose(np.asarray(st_j.mean), np.asarray(st.mean), rtol=1e-4, atol=1e-6)


def test_vmap_over_episodes_and_sigma_equals_loop():
    eps = [blob_stream(num=60, moves=((10 + 5 * i, 40, 0.0, 4.0 + i),), seed=i)[0]
           for i in range(3)]
    lengths = [60, 60, 45]
    xs = np.stack(eps).astype(np.float32)
    valid = np.stack([np.arange(60) < n for n in lengths])
    sigmas = np.asarray([0.1, 0.15, 0.25], np.float32)
    params = ksfa.make_params(sigma=sigmas, admit=np.full(3, 0.7), noise_floor=np.full(3, 1e-7),
                              forget=np.ones(3))
    # the same grid from one point: scalars broadcast along the σ axis
    jax.tree.map(np.testing.assert_array_equal, ksfa.replace_params(PARAMS, sigma=sigmas), params)
    jax.tree.map(np.testing.assert_array_equal, ksfa.make_params(sigma=sigmas, admit=0.7), params)
    with pytest.raises(InputError, match="unknown KSFA parameter 'sgima'"):
        ksfa.replace_params(PARAMS, sgima=0.1)
    with pytest.raises(InputError, match="sigma must be > 0"):
        ksfa.replace_params(PARAMS, sigma=np.array([0.1, 0.0]))
    batched = jax.vmap(functools.partial(ksfa.run, CFG))
    st_b, info_b = batched(params, jnp.asarray(xs), jnp.asarray(valid))
    for i in range(3):
        p_i = ksfa.make_params(sigma=float(sigmas[i]), admit=0.7)
        st_i, info_i = _jit_run(CFG)(p_i, jnp.asarray(xs[i, :lengths[i]]),
                                     jnp.ones(lengths[i], bool))
        np.testing.assert_allclose(np.asarray(info_b.zeta[i, :lengths[i]]),
                                   np.asarray(info_i.zeta), rtol=2e-3, atol=1e-4)
        assert not np.asarray(info_b.valid[i, lengths[i]:]).any()
        assert int(st_b.step[i]) == int(st_i.step) == lengths[i]
        np.testing.assert_allclose(np.asarray(st_b.sing[i]), np.asarray(st_i.sing), rtol=1e-3,
                                   atol=1e-5)


def test_vmapped_branches_leave_members_independent():
    """The dictionary replacement and the re-orthonormalisation stay branches under vmap
    (``ksfa._where_branch``, run when any member needs them): a member's output must not depend on its
    companions, which take the branches at other frames (their streams fill the dictionary and replace
    at other frames; their first frames are padding, so their step count, and with it the
    re-orthonormalisation, lags the scan's). Its speed: benchmarks/ksfa.py."""
    cfg = ksfa.KSFAConfig(frame_size=(W_, H_), capacity=6, rank=4, num_slow=2)
    num = 150  # > 2 × the re-orthonormalisation period
    eps = [blob_stream(num=num, moves=((10 + 7 * i, 60, 0.0, 5.0), (80, 140, 5.0, 0.0)), seed=i)[0]
           for i in range(3)]
    xs = np.stack(eps).astype(np.float32)
    valid = np.stack([np.arange(num) >= lead for lead in (0, 5, 11)])
    p = ksfa.make_params(sigma=np.full(2, 0.1, np.float32), admit=np.full(2, 0.9),
                         noise_floor=np.full(2, 1e-7), forget=np.ones(2))
    batched = jax.jit(jax.vmap(functools.partial(ksfa.run, cfg)))
    runs = [batched(p, xs[[0, k]], valid[[0, k]]) for k in (1, 2)]
    for st, _ in runs:
        assert (np.asarray(st.num_replaced) > 0).all()  # every member replaces atoms
    for leaf_a, leaf_b in zip(*(jax.tree.leaves(r) for r in runs)):
        np.testing.assert_array_equal(np.asarray(leaf_a[0]), np.asarray(leaf_b[0]))  # member 0 alone
    # and it still matches its own unbatched run
    st_0, info_0 = jax.jit(functools.partial(ksfa.run, cfg))(
        ksfa.make_params(sigma=0.1, admit=0.9, noise_floor=1e-7), xs[0], valid[0])
    np.testing.assert_allclose(np.asarray(runs[0][1].zeta[0]), np.asarray(info_0.zeta), rtol=2e-3,
                               atol=1e-4)
    assert int(runs[0][0].num_replaced[0]) == int(st_0.num_replaced)


def test_no_retrace_for_same_shapes():
    traces = []

    def counted(params, xs, valid):
        traces.append(1)
        return ksfa.run(CFG, params, xs, valid)

    f = jax.jit(counted)
    xs, _ = blob_stream(num=40, moves=((10, 30, 0.0, 3.0),))
    for sigma, seed in [(0.1, 0), (0.2, 1), (0.3, 2)]:
        xs_i = np.asarray(xs + 0.001 * seed, np.float32)
        jax.block_until_ready(f(ksfa.make_params(sigma=sigma, admit=0.7), xs_i, np.ones(40, bool)))
    assert len(traces) == 1


def test_nonfinite_frames_are_skipped_and_counted():
    xs, _ = blob_stream(num=60, moves=((20, 40, 0.0, 4.0),))
    xs = xs.astype(np.float32)
    bad = xs.copy()
    bad[10, 3] = np.nan
    bad[33] = np.inf
    st, info = _jit_run(CFG)(PARAMS, jnp.asarray(bad), jnp.ones(60, bool))
    assert int(st.num_nonfinite) == 2
    assert int(st.step) == 58
    assert np.isfinite(np.asarray(info.zeta)).all()
    assert not bool(info.finite[10]) and not bool(info.finite[33])
    with pytest.raises(InputError, match="NaN"):
        ksfa.check_frames(CFG, bad)


def test_config_and_params_validation():
    with pytest.raises(InputError, match="kernel"):
        ksfa.KSFAConfig(kernel="poly")
    with pytest.raises(InputError, match="rank"):
        ksfa.KSFAConfig(capacity=8, rank=9)
    with pytest.raises(InputError, match="sigma"):
        ksfa.make_params(sigma=0.0)
    with pytest.raises(InputError, match="forget"):
        ksfa.make_params(forget=1.5)


def _long_stream(num, seed=0, size=(W_, H_)):
    """Static, noisy, black, saturated and moving stretches, cycled."""
    rng = np.random.default_rng(seed)
    w, h = size
    out = np.empty((num, w * h), np.float32)
    base = rng.uniform(0.2, 0.8, w * h).astype(np.float32)
    for t in range(num):
        kind = (t // 500) % 5
        if kind == 0:
            out[t] = base
        elif kind == 1:
            out[t] = np.clip(base + rng.normal(0, 0.05, w * h), 0, 1)
        elif kind == 2:
            out[t] = 0.0
        elif kind == 3:
            out[t] = 1.0
        else:
            out[t] = np.roll(base, t % 17)
    return out


def _check_long(num):
    cfg = ksfa.KSFAConfig(frame_size=(W_, H_), capacity=16, rank=8, num_slow=3)
    params = ksfa.make_params(sigma=0.15, admit=0.7)
    st0 = ksfa.init(cfg, params)
    sizes0 = [(a.shape, a.dtype) for a in jax.tree.leaves(st0)]
    f = _jit_run(cfg)
    chunk = 5000
    st = st0
    xs = _long_stream(num)
    for i in range(0, num, chunk):
        st, info = f(params, jnp.asarray(xs[i:i + chunk]), jnp.ones(min(chunk, num - i), bool), st)
        for leaf in jax.tree.leaves(st):
            if jnp.issubdtype(leaf.dtype, jnp.floating):
                assert np.isfinite(np.asarray(leaf)).all()
        assert np.isfinite(np.asarray(info.zeta)).all()
    assert [(a.shape, a.dtype) for a in jax.tree.leaves(st)] == sizes0
    assert int(st.step) == num
    u = np.asarray(st.basis)
    s = np.asarray(st.sing)
    g = u[:, s > 0].T @ u[:, s > 0]
    np.testing.assert_allclose(g, np.eye(g.shape[0]), atol=1e-3)  # U stays orthonormal
    return st


def test_long_stream_short():
    st = _check_long(5000)
    assert int(st.num_replaced) > 0  # the dictionary filled and kept turning over


@pytest.mark.slow
def test_long_stream_100k():
    _check_long(100_000)


def test_small_svd_uses_qr_on_cpu_only():
    """CPU lowers Ψ's SVD to LAPACK's QR-based gesvd (the default divide and conquer stalls on busy
    cores: benchmarks/svd_load.py); a GPU lowering keeps JAX's default solver."""
    x = jnp.eye(49, dtype=jnp.float32)
    svd = jax.jit(ksfa._small_svd)
    text = {p: svd.trace(x).lower(lowering_platforms=(p,)).as_text() for p in ("cpu", "cuda")}
    assert "lapack_sgesvd" in text["cpu"] and "gesdd" not in text["cpu"]
    assert "lapack" not in text["cuda"] and "cusolver" in text["cuda"]
    u, s, vt = (np.asarray(a) for a in svd(x * 2.0))
    np.testing.assert_allclose((u * s[None, :]) @ vt, 2.0 * np.eye(49), atol=1e-5)


def test_frames_of_another_shape_or_type_are_named_not_an_xla_error():
    """Shapes and dtypes are static under jit and vmap: the library's entry points say what they take."""
    from selfimitate_jax import boundaries, library, segmenter, tgarm

    cfg, kp = ksfa.default_config(), ksfa.default_params()
    run = jax.jit(ksfa.run, static_argnums=0)
    for xs, says in ((np.zeros((10, 160 * 120), np.float32), r"shape \(T, m\) with m = 1200 .* got \(10, 19200\)"),
                     (np.zeros((10, 30, 40), np.float32), r"got \(10, 30, 40\)"),
                     (np.zeros((10, 1200), np.uint8), "intensities in \\[0, 1\\] \\(floats\\), got uint8")):
        with pytest.raises(InputError, match=says):
            run(cfg, kp, jnp.asarray(xs), jnp.ones(10, bool))
    with pytest.raises(InputError, match=r"valid must have shape \(10,\)"):
        run(cfg, kp, jnp.zeros((10, 1200)), jnp.ones(9, bool))
    with pytest.raises(InputError, match=r"a frame of shape \(m,\)"):  # live, an image not preprocessed
        segmenter.update(cfg, kp, boundaries.default_params(), segmenter.init(cfg, kp, boundaries.default_params()),
                         jnp.zeros((30, 40)))
    lcfg = library.default_config()
    with pytest.raises(InputError, match=r"shape \(S, L, 20\) .* got \(2, 10, 12\)"):
        library.learn_segments(lcfg, library.default_params(), jnp.zeros((2, 10, 12)), jnp.ones((2, 10), bool))
    with pytest.raises(InputError, match=r"seg_valid must have shape \(2, 10\)"):
        library.learn_segments(lcfg, library.default_params(), jnp.zeros((2, 10, 20)), jnp.ones((2, 9), bool))
    with pytest.raises(InputError, match=r"TGARM takes observations of shape \(T, 3\), got \(5, 4\)"):
        tgarm.run(tgarm.TGARMConfig(8, 3, 1e-4), tgarm.make_params(), jnp.zeros((5, 4)))
