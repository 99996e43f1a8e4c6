"""The action library (selfimitate_jax.library): assignment, growth, overflow, metrics and files."""

from __future__ import annotations

import functools
import zipfile

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from selfimitate_jax import hmm as H
from selfimitate_jax import library as L
from selfimitate_jax import tgarm
from selfimitate_jax.errors import InputError

DIM = 6
CFG = L.LibraryConfig(num_models=8, tgarm=tgarm.TGARMConfig(capacity=40, dim=DIM, cov_floor=1e-4))


def motion(joint, frames, seed, direction=1, noise=0.002):
    """A raise of one joint (0 → 1.5 rad, raised-cosine profile) in ``frames`` frames; the other joints
    still (sensor noise only). ``direction=-1`` is the lowering of the same joint."""
    rng = np.random.default_rng(seed)
    s = 0.5 - 0.5 * np.cos(np.pi * np.linspace(0.0, 1.0, frames))
    if direction < 0:
        s = s[::-1]
    x = np.zeros((frames, DIM))
    x[:, joint] = 1.5 * s
    return (x + rng.normal(0.0, noise, x.shape)).astype(np.float32)


def pack(seqs, length=None):
    return L.segments_from_bounds(np.concatenate(seqs), _bounds(seqs), length)


def _bounds(seqs):
    out, t = [], 0
    for s in seqs:
        out.append((t, t + len(s) - 1))
        t += len(s)
    return out


def dataset():
    """Four actions (raise/lower of joint 0, raise/lower of joint 2), each at three speeds.

    The speeds differ by at most 1.5×: a much faster repeat falls between the nodes of the slow one,
    scores below the (ρ, γ) threshold and founds a model of its own (seen at 3×)."""
    seqs, labels = [], []
    for rep, frames in enumerate((60, 48, 40)):
        for name, joint, direction in (("R0", 0, 1), ("L0", 0, -1), ("R2", 2, 1), ("L2", 2, -1)):
            seqs.append(motion(joint, frames, seed=100 * rep + joint + (direction > 0), direction=direction))
            labels.append(name)
    segs, valid = pack(seqs, length=64)
    return segs, valid, labels


@functools.lru_cache(maxsize=None)
def _learn(cfg):
    return jax.jit(functools.partial(L.learn_segments, cfg))


@pytest.fixture(scope="module")
def learned():
    segs, valid, labels = dataset()
    params = L.make_params(0.85, 0.01)
    state, info = _learn(CFG)(params, jnp.asarray(segs), jnp.asarray(valid))
    return segs, valid, labels, params, state, info



def test_static_sizes_must_be_whole_numbers():
    """A size given as a float (8.0 node slots, 2.5 models) or a bool is one InputError naming it; it was
    taken, and failed later inside ``jnp.zeros`` with a shape error (or built a one-slot map of True). A
    frame size given as a list is taken as its tuple (it made a config no jit could take: unhashable)."""
    import re

    from selfimitate_jax import ksfa

    for make, says in ((lambda: tgarm.TGARMConfig(8.0, 3), "TGARM capacity must be a whole number, got 8.0"),
                       (lambda: tgarm.TGARMConfig(True, 3), "TGARM capacity must be a whole number, got True"),
                       (lambda: L.LibraryConfig(num_models=2.5), "library num_models must be a whole number"),
                       (lambda: ksfa.KSFAConfig(capacity=256.0), "capacity must be a whole number, got 256.0"),
                       (lambda: ksfa.KSFAConfig(frame_size=(40.0, 30)), "frame_width must be a whole number"),
                       (lambda: ksfa.KSFAConfig(frame_size=40), "frame_size must be (width, height), got 40")):
        with pytest.raises(InputError, match=re.escape(says)):
            make()
    # a frame size as a list (as JSON gives it) is the tuple a static argument must be
    assert ksfa.KSFAConfig(frame_size=[40, 30]) == ksfa.KSFAConfig() and hash(ksfa.KSFAConfig(frame_size=[40, 30]))
    assert tgarm.TGARMConfig(np.int64(8), np.int32(3)).capacity == 8  # NumPy integers are whole numbers


@pytest.mark.parametrize("make,kw,says", [
    ("tgarm", {"rho": 1.0}, "rho must be in (0, 1) (the vigilance of eq. 21), got 1.0"),
    ("tgarm", {"rho": float("nan")}, "rho must be in (0, 1)"),
    ("tgarm", {"gamma": 0.0}, "gamma must be a finite number > 0 (a new node's covariance γ·I), got 0.0"),
    ("library", {"rho": [0.5, 1.5]}, "rho must be in (0, 1) (the vigilance of eq. 21), got [0.5, 1.5]"),
    ("library", {"gamma": float("inf")}, "gamma must be a finite number > 0"),
    ("library", {"pi0": -1.0}, "pi0 must be a finite number > 0"),
    ("library", {"a0": float("nan")}, "a0 must be a finite number > 0"),
    ("library", {"loglik_margin": float("-inf")}, "loglik_margin must be a finite number of nats per frame"),
])
def test_parameters_out_of_range_are_named(make, kw, says):
    """``tgarm.make_params`` and ``library.make_params`` took any value: ρ = 1.5 or a NaN γ learned a map
    of nonsense (or NaN scores) without a word; now one InputError names the value."""
    import re

    with pytest.raises(InputError, match=re.escape(says)):
        (tgarm if make == "tgarm" else L).make_params(**kw)
    ok = (tgarm if make == "tgarm" else L).make_params(rho=jnp.asarray([0.5, 0.9]), gamma=0.01)
    assert ok.rho.shape == ok.gamma.shape == (2,)


def test_each_action_gets_its_own_model_across_speeds(learned):
    segs, valid, labels, params, state, info = learned
    models = np.asarray(info.model)
    assert int(state.num_models) == 4
    assert L.purity(models, labels) == 1.0 and L.adjusted_rand_index(models, labels) == 1.0
    # Raise and lower of one joint go through the same poses: only the left-to-right transitions tell
    # them apart, and they do.
    assert models[0] != models[1]
    founded = np.asarray(info.founded)
    assert founded[:4].all() and not founded[4:].any()
    thr = float(L.threshold(CFG, params))
    assert np.all(np.asarray(info.best_score)[4:] >= thr)
    np.testing.assert_array_equal(np.asarray(state.num_seen)[:4], [3, 3, 3, 3])
    assert int(np.asarray(state.num_samples).sum()) == int(valid.sum())


def test_models_are_stochastic_and_left_to_right(learned):
    *_, state, _ = learned
    for m in range(int(state.num_models)):
        h = L.model_hmm(state, m)
        act = np.asarray(h.active)
        a = np.exp(np.asarray(h.log_A))
        np.testing.assert_allclose(a[act].sum(axis=1), 1.0, atol=1e-5)
        np.testing.assert_allclose(np.exp(np.asarray(h.log_pi)).sum(), 1.0, atol=1e-5)
        assert not np.tril(a, -1).any()                 # nothing goes back to an older state
        allowed = np.asarray(H.structure_mask(h.active, state.tgarm.edges[m]))
        assert not a[~allowed].any()                    # transitions only along edges (and self-loops)


def test_summary_and_compression(learned):
    segs, valid, labels, params, state, info = learned
    summary = jax.jit(functools.partial(L.summarize, CFG))(params, state, info, jnp.asarray(segs),
                                                           jnp.asarray(valid))
    row = L.summary_row(summary, labels)
    nodes = int(np.asarray(state.tgarm.num_active)[:4].sum())
    assert row["num_nodes"] == nodes and row["num_models"] == 4 and row["overflow"] == 0
    np.testing.assert_allclose(float(L.compression_ratio(state)), valid.sum() / nodes, rtol=1e-6)
    # MSE along the Viterbi path: of the order of the noise and the node spacing, far below the motion.
    assert 0.0 < row["mse"] < 0.01 and row["purity"] == 1.0


def test_model_overflow_is_reported():
    segs, valid, labels = dataset()
    cfg = L.LibraryConfig(num_models=2, tgarm=CFG.tgarm)
    state, info = _learn(cfg)(L.make_params(0.85, 0.01), jnp.asarray(segs), jnp.asarray(valid))
    assert int(state.num_models) == 2
    over = np.asarray(info.overflow)
    assert over.sum() == int(state.num_model_overflow) > 0
    assert np.all(np.asarray(info.model)[over] == -1)
    row = L.summary_row(L.summarize(cfg, None, state, info, jnp.asarray(segs), jnp.asarray(valid)), labels)
    assert row["model_overflow"] == int(over.sum()) and row["overflow"] == int(valid[over].sum())


def test_non_finite_frames_are_left_out_and_counted(learned):
    """A segment with NaN / inf frames is scored and learned on its finite frames (the same library as
    the segments with those frames marked padding) and the frames are counted in ``info.nonfinite``.
    Before, one NaN frame made the segment's scores NaN and poisoned the model it reached."""
    segs, valid, labels, params, state, info = learned
    bad, holes = segs.copy(), valid.copy()
    for s, t in ((1, 5), (1, 30), (6, 0)):
        bad[s, t, 2] = np.nan if t else np.inf
        holes[s, t] = False
    got_state, got = _learn(CFG)(params, jnp.asarray(bad), jnp.asarray(valid))
    want_state, want = _learn(CFG)(params, jnp.asarray(segs), jnp.asarray(holes))
    expected = np.zeros(len(segs), int)
    expected[1], expected[6] = 2, 1
    np.testing.assert_array_equal(np.asarray(got.nonfinite), expected)
    np.testing.assert_array_equal(np.asarray(want.nonfinite), 0)
    for a, b in zip(jax.tree.leaves(got_state), jax.tree.leaves(want_state)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(np.asarray(got.model), np.asarray(want.model))
    np.testing.assert_array_equal(np.asarray(L.score_segments(state, jnp.asarray(bad), jnp.asarray(valid))),
                                  np.asarray(L.score_segments(state, jnp.asarray(segs), jnp.asarray(holes))))


def test_padding_segments_are_skipped_and_state_continues(learned):
    segs, valid, labels, params, state, info = learned
    mask = np.ones(len(segs), bool)
    mask[5] = False
    s2, i2 = _learn(CFG)(params, jnp.asarray(segs), jnp.asarray(valid), jnp.asarray(mask))
    assert int(np.asarray(i2.model)[5]) == -1
    assert int(np.asarray(s2.num_samples).sum()) == int(valid.sum() - valid[5].sum())
    # Continuing the learned library with the same segments adds them to the same models.
    s3, i3 = _learn(CFG)(params, jnp.asarray(segs), jnp.asarray(valid), None, state)
    np.testing.assert_array_equal(np.asarray(i3.model), np.asarray(info.model))
    assert not np.asarray(i3.founded).any()


def test_no_forgetting_on_representation(learned):
    """Presenting every segment again: each model's per-frame log-likelihood on its own segments does
    not go down."""
    segs, valid, labels, params, state, info = learned
    score = jax.jit(L.score_segments)
    before = np.asarray(score(state, jnp.asarray(segs), jnp.asarray(valid)))
    s2, _ = _learn(CFG)(params, jnp.asarray(segs), jnp.asarray(valid), None, state)
    after = np.asarray(score(s2, jnp.asarray(segs), jnp.asarray(valid)))
    own = np.asarray(info.model)
    idx = np.arange(len(own))
    assert np.all(after[idx, own] >= before[idx, own] - 1e-3)


def test_vmap_over_params_equals_loop():
    segs, valid, _ = dataset()
    grid = L.make_params(jnp.asarray([0.85, 0.6, 0.95]), jnp.asarray([0.01, 0.05, 0.005]))
    f = jax.jit(jax.vmap(lambda p: L.learn_segments(CFG, p, jnp.asarray(segs), jnp.asarray(valid))))
    bstate, binfo = f(grid)
    for i in range(3):
        one, oinfo = _learn(CFG)(jax.tree.map(lambda a: a[i], grid), jnp.asarray(segs), jnp.asarray(valid))
        np.testing.assert_array_equal(np.asarray(binfo.model[i]), np.asarray(oinfo.model))
        np.testing.assert_array_equal(np.asarray(bstate.tgarm.num_active[i]), np.asarray(one.tgarm.num_active))
        np.testing.assert_array_equal(np.asarray(bstate.tgarm.edges[i]), np.asarray(one.tgarm.edges))
        # Batched and single eigh round differently and ~450 sequential node updates accumulate it:
        # the decisions above are exact; the continuous state agrees to ~1e-5 of its scale.
        scale = np.abs(np.asarray(one.tgarm.whiten)).max()
        np.testing.assert_allclose(np.asarray(bstate.tgarm.means[i]), np.asarray(one.tgarm.means), atol=1e-5)
        np.testing.assert_allclose(np.asarray(bstate.tgarm.whiten[i]), np.asarray(one.tgarm.whiten),
                                   rtol=1e-5, atol=1e-5 * scale)
        pa, pb = np.exp(np.asarray(bstate.log_A[i])), np.exp(np.asarray(one.log_A))
        np.testing.assert_allclose(pa, pb, atol=1e-5)
    assert len(set(np.asarray(bstate.tgarm.num_active).sum(axis=1).tolist())) == 3


def test_purity_and_ari_match_sklearn():
    from sklearn.metrics import adjusted_rand_score

    rng = np.random.default_rng(0)
    for _ in range(20):
        true = rng.integers(0, 5, 40)
        pred = np.where(rng.random(40) < 0.7, true, rng.integers(0, 7, 40))
        np.testing.assert_allclose(L.adjusted_rand_index(pred, true), adjusted_rand_score(true, pred), atol=1e-12)
        table = np.zeros((7, 5))
        np.add.at(table, (pred, true), 1)
        assert L.purity(pred, true) == table.max(axis=1).sum() / 40
    assert L.purity([0, 0, 1, 1], ["a", "b", "c", "c"]) == 0.75


def test_save_load_roundtrip_and_bad_files(learned, tmp_path):
    *_, params, state, info = learned
    path = L.save_library(tmp_path / "lib.npz", state, CFG, params)
    s2, cfg2, p2 = L.load_library(path)
    assert cfg2 == CFG
    for a, b in zip(jax.tree.leaves((state, params)), jax.tree.leaves((s2, p2))):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # A file without the npz suffix is written as is (no silent ".npz" appended).
    other = L.save_library(tmp_path / "library.bin", state, CFG, params)
    assert other.exists() and not (tmp_path / "library.bin.npz").exists()

    (tmp_path / "junk.npz").write_bytes(b"not a zip at all")
    with pytest.raises(InputError, match="cannot read .* as an action library file: not a zip"):
        L.load_library(tmp_path / "junk.npz")
    np.savez(tmp_path / "foreign.npz", weights=np.zeros(3))
    with pytest.raises(InputError, match="not a selfimitate-jax action library"):
        L.load_library(tmp_path / "foreign.npz")
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    np.savez(tmp_path / "future.npz", **{**data, "format_version": np.array(99)})
    with pytest.raises(InputError, match="version 99"):
        L.load_library(tmp_path / "future.npz")
    # a file from before visits were kept: each active node counted as visited by every learned segment
    old = {k: v for k, v in data.items() if k not in ("state_visits", "cfg_blend")}
    np.savez(tmp_path / "old.npz", **old)
    s3, _, _ = L.load_library(tmp_path / "old.npz")
    expect = np.where(np.asarray(state.tgarm.counts) > 0, np.asarray(state.num_seen)[:, None], 0)
    np.testing.assert_array_equal(np.asarray(s3.visits), expect)
    assert (np.asarray(state.visits) <= expect).all() and (np.asarray(state.visits) < expect).any()
    # the blend is kept; a file from before it was (learned with the "prior" blend) goes on with that
    assert cfg2.blend == "seen"
    assert L.load_library(tmp_path / "old.npz")[1].blend == "prior"
    np.savez(tmp_path / "odd_blend.npz", **{**data, "cfg_blend": np.array("median")})
    with pytest.raises(InputError, match="unknown library blend 'median'"):
        L.load_library(tmp_path / "odd_blend.npz")
    with pytest.raises(InputError, match="unknown library blend 'mean'"):
        L.LibraryConfig(blend="mean")
    del data["tgarm_means"]
    np.savez(tmp_path / "damaged.npz", **data)
    with pytest.raises(InputError, match="tgarm_means"):
        L.load_library(tmp_path / "damaged.npz")
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
    with zipfile.ZipFile(tmp_path / "truncated.npz", "w") as zf:
        zf.writestr(names[0], b"\x93NUMPY garbage")
    with pytest.raises(InputError):
        L.load_library(tmp_path / "truncated.npz")
    with pytest.raises(InputError, match="does not exist"):
        L.load_library(tmp_path / "missing.npz")


def test_segments_from_bounds_checks():
    joints = np.zeros((10, DIM), np.float32)
    segs, valid = L.segments_from_bounds(joints, [(0, 3), (5, 9)])
    assert segs.shape == (2, 5, DIM) and valid.sum() == 9
    with pytest.raises(InputError, match="outside"):
        L.segments_from_bounds(joints, [(4, 12)])
    with pytest.raises(InputError, match="shorter"):
        L.segments_from_bounds(joints, [(0, 9)], length=4)


def test_map_mse_falls_as_vigilance_rises():
    """Fig. 10's trend on the map: a higher ρ makes more nodes and each learned frame's node closer to
    it. (The Viterbi-path MSE has no such guarantee: see README "Reading Fig. 10".)"""
    segs, valid, _ = dataset()
    rhos = jnp.asarray([0.5, 0.7, 0.85, 0.95])  # 0.99 overflows the 40-node maps of CFG
    grid = L.make_params(rhos, jnp.full(rhos.shape, 0.05))

    def one(p):
        state, info = L.learn_segments(CFG, p, jnp.asarray(segs), jnp.asarray(valid))
        return L.summarize(CFG, p, state, info, jnp.asarray(segs), jnp.asarray(valid))

    s = jax.jit(jax.vmap(one))(grid)
    nodes, err = np.asarray(s.num_nodes), np.asarray(s.mse_nodes)
    assert np.all(np.asarray(s.frames_not_learned) == 0)
    assert np.all(np.diff(nodes) > 0), nodes
    assert np.all(np.diff(err) < 0) and err[-1] < 0.2 * err[0], err
    # The learning node of every learned frame is an active node of the segment's model.
    state, info = _learn(CFG)(jax.tree.map(lambda a: a[2], grid), jnp.asarray(segs), jnp.asarray(valid))
    w, m = np.asarray(info.winners), np.asarray(info.model)
    assert np.all((w >= 0) == np.asarray(valid))
    assert np.all(np.asarray(state.tgarm.active)[m[:, None].repeat(w.shape[1], 1)[w >= 0], w[w >= 0]])


def test_score_segments_equals_scoring_every_slot(learned):
    """score_segments scores the filled model slots only; each score is the one of the whole stack."""
    segs, valid, _, _, state, _ = learned
    n = int(state.num_models)
    assert 1 < n < CFG.num_models
    got = np.asarray(jax.jit(L.score_segments)(state, jnp.asarray(segs[:4]), jnp.asarray(valid[:4])))
    every = jax.jit(H.log_likelihood_per_model)
    for s in range(4):
        ll = np.asarray(every(L._all_hmms(state), jnp.asarray(segs[s]), jnp.asarray(valid[s])))
        np.testing.assert_allclose(got[s, :n], ll[:n] / valid[s].sum(), rtol=1e-6)
        assert np.all(np.isneginf(got[s, n:]))


def test_long_padding_is_cut_without_changing_results():
    """Segments padded far beyond their frames (one long segment in a table pads all the others) run
    their scans over a shorter static length (library._length_buckets); nothing changes, one point or a
    vmapped grid (whose members then share the cut)."""
    segs, valid, _ = dataset()
    long_segs = np.zeros((segs.shape[0], 300, DIM), np.float32)
    long_valid = np.zeros((segs.shape[0], 300), bool)
    long_segs[:, :64], long_valid[:, :64] = segs, valid
    long_valid[5, 64:200] = True  # one long segment: its frames past 64 hold the last pose
    long_segs[5, 64:200] = segs[5, valid[5]][-1]
    short = np.zeros((segs.shape[0], 208, DIM), np.float32)
    short_valid = np.zeros((segs.shape[0], 208), bool)
    short[:, :], short_valid[:, :] = long_segs[:, :208], long_valid[:, :208]
    assert L._length_buckets(300) == (80, 300) and L._length_buckets(208) == (64, 208)
    grid = L.make_params(jnp.asarray([0.85, 0.6]), jnp.asarray([0.01, 0.05]))

    def one(p, x, v):
        state, info = L.learn_segments(CFG, p, x, v)
        return state, info, L.summarize(CFG, p, state, info, x, v)

    def no_cut(p, x, v):  # the same, with the cut switched off
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(L, "_length_buckets", lambda n: (n,))
            return jax.jit(jax.vmap(one, in_axes=(0, None, None)))(p, x, v)

    got = jax.jit(jax.vmap(one, in_axes=(0, None, None)))(grid, jnp.asarray(long_segs), jnp.asarray(long_valid))
    ref = no_cut(grid, jnp.asarray(long_segs), jnp.asarray(long_valid))
    for a, b in ((got[1].model, ref[1].model), (got[0].tgarm.num_active, ref[0].tgarm.num_active),
                 (got[0].tgarm.edges, ref[0].tgarm.edges), (got[1].winners, ref[1].winners),
                 (got[2].num_nodes, ref[2].num_nodes)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_allclose(np.asarray(got[0].tgarm.means), np.asarray(ref[0].tgarm.means), atol=1e-6)
    np.testing.assert_allclose(np.asarray(got[2].mse), np.asarray(ref[2].mse), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(got[2].mse_nodes), np.asarray(ref[2].mse_nodes), rtol=1e-5)
    # and a table padded to another length learns the same
    other = jax.jit(jax.vmap(one, in_axes=(0, None, None)))(grid, jnp.asarray(short), jnp.asarray(short_valid))
    np.testing.assert_array_equal(np.asarray(other[1].model), np.asarray(got[1].model))
    np.testing.assert_array_equal(np.asarray(other[2].num_nodes), np.asarray(got[2].num_nodes))


def test_a_grown_library_goes_on_as_one_of_that_size_from_the_start():
    """``grow``: the first half learned in a bank of 4 models × 32 nodes, grown, then the second half,
    against both halves learned at the bigger size. More model slots: bit for bit. More nodes a model: the
    same assignments and maps, the transitions to float32 rounding (Baum–Welch sums over the longer
    capacity axis in another order). A smaller size is refused."""
    segs, valid, _ = dataset()
    params = L.make_params(0.85, 0.01)
    half = len(segs) // 2
    small = L.LibraryConfig(num_models=4, tgarm=tgarm.TGARMConfig(capacity=32, dim=DIM, cov_floor=1e-4))
    first, info1 = _learn(small)(params, jnp.asarray(segs[:half]), jnp.asarray(valid[:half]))
    assert int(first.num_model_overflow) == 0 and int(info1.node_overflow.sum()) == 0
    for num_models, capacity in ((8, 32), (8, 40)):
        cfg, grown = L.grow(small, first, num_models, capacity)
        assert (cfg.num_models, cfg.tgarm.capacity) == (num_models, capacity)
        assert jax.tree.map(jnp.shape, grown) == jax.tree.map(jnp.shape, L.init(cfg))
        both, info = _learn(cfg)(params, jnp.asarray(segs), jnp.asarray(valid))
        went_on, info2 = _learn(cfg)(params, jnp.asarray(segs[half:]), jnp.asarray(valid[half:]), state=grown)
        np.testing.assert_array_equal(np.asarray(info.model), np.concatenate([info1.model, info2.model]))
        for name, a, b in zip(L._flat_names(), jax.tree.leaves(both), jax.tree.leaves(went_on)):
            if capacity == 32 or name != "state_log_A":
                np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=name)
            else:
                np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6, err_msg=name)
    with pytest.raises(InputError, match="cannot shrink to 2 × 32"):
        L.grow(small, first, 2, 32)
