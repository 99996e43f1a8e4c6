"""TGAR-HMM (seed §4.2–4.3, eqs. (25)–(28)): an HMM whose states are the nodes of a TGARM.

- Structure (DESIGN.md): one state per active node; a state is added with ``π_i = π0`` and
  ``a_ii = a0``, an edge ``i → j`` with ``a_ij = a0``; the model is left-to-right in order of creation
  (slot order), so ``i → j`` is allowed only for ``j = i`` (self-loop) or an edge ``i → j`` with
  ``j > i``; rows are normalised. :func:`from_tgarm` builds a fresh model, :func:`grow` adds the new
  states and edges of a map to an existing (re-estimated) model.
- Emissions are the node Gaussians ``N(O_t | M_i, Γ_i)`` (Table 1: ``m_i = M_i``, ``C_i = Γ_i``).
- Inference: forward–backward (Table 2) with per-step log normalisation (the filtered and smoothed
  vectors are kept as logs, the transition is a matrix product in shifted probability space, so nothing
  underflows to 0 and the log-likelihood is exact to float precision), Viterbi in log space.
  Everything takes a ``valid`` mask: a padded step is skipped (the chain does not advance through it),
  inactive states carry ``log π = log a = log b = −∞``.
- Learning: one Baum–Welch step for ``π`` and ``A`` with the emissions fixed (eqs. (25)–(26)) and the
  incremental blend of eqs. (27)–(28) over the ``N_p`` sequences seen.
- :func:`generate` turns a model back into a motion (Fig. 11).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array
from jax.scipy.special import logsumexp

from selfimitate_jax._batch import any_in_batch as _any_in_batch
from selfimitate_jax._batch import any_each_in_batch as _any_each_in_batch
from selfimitate_jax._batch import max_in_batch as _max_in_batch

__all__ = [
    "HMM", "HMMPosterior", "structure_mask", "from_tgarm", "grow", "emission_log_probs",
    "forward_backward", "smoother_from_log_probs", "log_likelihood", "log_likelihood_per_model", "viterbi",
    "viterbi_from_log_probs", "baum_welch_step", "blend", "blend_seen", "viterbi_mse", "generate", "sample_states",
]


class HMM(NamedTuple):
    """A Gaussian HMM with a fixed number ``K`` of state slots, some inactive."""

    log_pi: Array   # (K,) f32: log π_i; −inf on inactive states
    log_A: Array    # (K, K) f32: log a_ij; −inf where no transition
    means: Array    # (K, D) f32: m_i = M_i
    covs: Array     # (K, D, D) f32: C_i = Γ_i (SPD; any SPD value on inactive states)
    active: Array   # (K,) bool
    # Optional, derived from covs (a TGARM keeps them): W_i with W_iᵀW_i = C_i⁻¹, and log |C_i|.
    # When given, emissions use them instead of factorising every covariance again.
    whiten: Array | None = None    # (K, D, D) f32
    log_dets: Array | None = None  # (K,) f32


class HMMPosterior(NamedTuple):
    log_likelihood: Array    # () f32: log P(O | λ) over the valid steps
    filtered_probs: Array    # (T, K) f32: P(s_t | O_1..t); 0 on padded steps
    smoothed_probs: Array    # (T, K) f32: P(s_t | O_1..T); 0 on padded steps
    trans_counts: Array      # (K, K) f32: Σ_t P(s_t = i, s_t' = j | O) over consecutive valid steps


def _normalise_rows(m: Array) -> Array:
    s = jnp.sum(m, axis=-1, keepdims=True)
    return jnp.where(s > 0, m / jnp.where(s > 0, s, 1.0), 0.0)


def _safe_log(p: Array) -> Array:
    return jnp.where(p > 0, jnp.log(jnp.where(p > 0, p, 1.0)), -jnp.inf)


def structure_mask(active: Array, edges: Array) -> Array:
    """``(K, K)`` bool: the transitions TGAR-HMM allows: self-loops of active states and edges
    ``i → j`` with ``j > i`` (left-to-right in order of creation)."""
    k = active.shape[0]
    idx = jnp.arange(k)
    forward = idx[None, :] > idx[:, None]
    both = active[:, None] & active[None, :]
    return both & ((edges & forward) | jnp.eye(k, dtype=bool))


def from_tgarm(state, pi0=1.0, a0=1.0) -> HMM:
    """A fresh TGAR-HMM from a TGARM state: ``π_i = π0``, ``a_ij = a0`` on every allowed entry, rows
    normalised (so with one ``π0`` and one ``a0`` the start is uniform over states and each row uniform
    over its allowed moves)."""
    allowed = structure_mask(state.active, state.edges)
    pi = jnp.where(state.active, jnp.asarray(pi0, jnp.float32), 0.0)
    a = jnp.where(allowed, jnp.asarray(a0, jnp.float32), 0.0)
    pi = pi / jnp.maximum(jnp.sum(pi), jnp.finfo(jnp.float32).tiny)
    return HMM(_safe_log(pi), _safe_log(_normalise_rows(a)), state.means, state.covs, state.active,
               state.whiten, state.log_dets)


def grow(old: HMM, old_allowed: Array, state, pi0=1.0, a0=1.0) -> HMM:
    """Add the states and edges that a TGARM ``state`` has beyond ``old`` (§4.3).

    Entries that existed keep their (re-estimated) values, new states get ``π_i = π0``, new allowed
    transitions ``a_ij = a0``; ``π`` and the rows of ``A`` are then normalised again. The emissions are
    the map's current Gaussians.
    """
    allowed = structure_mask(state.active, state.edges)
    new_state = state.active & ~old.active
    pi = jnp.where(new_state, jnp.asarray(pi0, jnp.float32), jnp.where(state.active, jnp.exp(old.log_pi), 0.0))
    a = jnp.where(allowed & ~old_allowed, jnp.asarray(a0, jnp.float32),
                  jnp.where(allowed, jnp.exp(old.log_A), 0.0))
    pi = pi / jnp.maximum(jnp.sum(pi), jnp.finfo(jnp.float32).tiny)
    return HMM(_safe_log(pi), _safe_log(_normalise_rows(a)), state.means, state.covs, state.active,
               state.whiten, state.log_dets)


def emission_log_probs(hmm: HMM, xs: Array) -> Array:
    """``(T, K)``: ``log N(O_t | m_i, C_i)`` (eq. (19) form); −inf on inactive states."""
    k, dim = hmm.means.shape
    if hmm.whiten is None:
        chol = jnp.linalg.cholesky(hmm.covs)                               # (K, D, D)
        eye = jnp.broadcast_to(jnp.eye(dim, dtype=jnp.float32), chol.shape)
        w = jax.scipy.linalg.solve_triangular(chol, eye, lower=True)       # L⁻¹: d² = |L⁻¹(x − m)|²
        logdet = 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol, axis1=-2, axis2=-1)), axis=-1)
    else:
        w, logdet = hmm.whiten, hmm.log_dets
    # One matrix product for all states (Wx − Wm): the whitened values are O(|x|/σ), so float32
    # keeps ~1e−5 absolute accuracy in them — far below the O(1) scale of a match.
    zx = (xs.astype(jnp.float32) @ w.reshape(k * dim, dim).T).reshape(-1, k, dim)
    z = zx - jnp.einsum("ked,kd->ke", w, hmm.means)[None]
    d2 = jnp.sum(z * z, axis=-1)
    lp = -0.5 * (d2 + logdet[None, :] + dim * math.log(2.0 * math.pi))
    return jnp.where(hmm.active[None, :], lp, -jnp.inf)


def _emission_log_probs_used(hmm: HMM, xs: Array, valid: Array, state_block: int = 16,
                             step_block: int = 32) -> Array:
    """:func:`emission_log_probs` where it is used: the states up to the last active one and the steps up
    to the last valid one, in blocks (``state_block`` states × ``step_block`` steps); −inf elsewhere
    (inactive states are −inf anyway; a padded step's value is never read)."""
    t, k = xs.shape[0], hmm.means.shape[0]
    kb = state_block if k % state_block == 0 else k
    tb = step_block if t % step_block == 0 else t
    n_k = jnp.max(jnp.where(hmm.active, jnp.arange(1, k + 1, dtype=jnp.int32), 0))
    n_t = jnp.max(jnp.where(valid, jnp.arange(1, t + 1, dtype=jnp.int32), 0))
    fields = {f: getattr(hmm, f) for f in ("means", "covs", "active", "whiten", "log_dets")}

    def states(carry):
        i, out = carry
        sub = hmm._replace(**{f: None if v is None else jax.lax.dynamic_slice_in_dim(v, i * kb, kb)
                              for f, v in fields.items()})

        def steps(c):
            j, o = c
            lp = emission_log_probs(sub, jax.lax.dynamic_slice_in_dim(xs, j * tb, tb))
            return j + 1, jax.lax.dynamic_update_slice(o, lp, (j * tb, i * kb))

        _, out = jax.lax.while_loop(lambda c: c[0] * tb < n_t, steps, (jnp.zeros((), jnp.int32), out))
        return i + 1, out

    init = (jnp.zeros((), jnp.int32), jnp.full((t, k), -jnp.inf, jnp.float32))
    return jax.lax.while_loop(lambda c: c[0] * kb < n_k, states, init)[1]


# A transition is a matrix product in shifted probability space. A result that falls more than
# this many nats below the shift may have lost its dominant terms to float32 underflow (exp(−87) is the
# smallest normal float32); above it, the terms dropped are below K·e⁻⁸⁷ of a sum of at least e⁻⁶⁰, a
# relative error under 1e−10. Below it (mass e⁻⁶⁰ under the step's largest entry, which only matters
# when later data overturns that), the max-plus value max_i(v_i + log a_ij) is used: never −inf where a
# path exists, and below the true value by at most log K nats.
_EXACT_BELOW = 60.0
# The max-plus fallback over few predecessors per state is a gather over a list of them (TGAR-HMM's
# left-to-right models have one or two); the list is as long as the first of these sizes that holds
# every state's predecessors, and a model with more takes the dense (K, K) form. All give the same value.
_SPARSE_PREDECESSORS = (2, 4, 8)
# Cheaper still: when all transitions lie on at most this many diagonals (offsets o − i; a band), the
# max-plus is a maximum over shifted copies of the vector (0: not tried).
_DIAGONALS = 4


def _pack_bits(mask: Array) -> Array:
    """``(..., K)`` bool → ``(..., ⌈K/32⌉)`` uint32 bit sets."""
    k = mask.shape[-1]
    words = -(-k // 32)
    if words * 32 != k:
        mask = jnp.concatenate([mask, jnp.zeros(mask.shape[:-1] + (words * 32 - k,), bool)], axis=-1)
    bits = mask.reshape(mask.shape[:-1] + (words, 32)).astype(jnp.uint32)
    shifts = jnp.arange(32, dtype=jnp.uint32).reshape((1,) * (bits.ndim - 1) + (32,))
    return jnp.sum(bits << shifts, axis=-1, dtype=jnp.uint32)


class _Transition(NamedTuple):
    """One direction of a transition, prepared once per pass: ``out_o = log Σ_i exp(v_i) m_oi`` with
    ``m`` = ``a`` (backward: ``out_i`` over ``j``) or ``aᵀ`` (forward). Shared (K, K) or per row (B, K, K)."""

    a: Array          # the (K, K) / (B, K, K) matrix as given (a_ij)
    log_a: Array      # log a_ij
    transpose: bool   # forward (out_j = Σ_i v_i a_ij) when True
    reach: Array      # (…, K, W) uint32: bit i of row o set where m_oi > 0
    pred_idx: Array | None   # (…, K, R) int32: the predecessors i of each output o (largest log m_oi first)
    pred_log: Array | None   # (…, K, R) f32: their log m_oi (−inf past the in-degree)
    branch: Array | None  # () int32: the fallback to take: sparse with size _sparse_sizes(K)[branch],
                          # or dense (branch = len(sizes)); over the whole batch under vmap
    diag_off: Array | None = None   # (_DIAGONALS,) int32: the diagonals o − i holding every transition
    diag_log: Array | None = None   # (…, _DIAGONALS, K) f32: log m[o, o − d] on them (−inf off the matrix)
    diag_ok: Array | None = None    # () bool: the diagonals hold every transition (of the whole batch)


def _sparse_sizes(k: int) -> tuple[int, ...]:
    return tuple(r for r in _SPARSE_PREDECESSORS if r < k)


def _transition(a: Array, log_a: Array, transpose: bool) -> _Transition:
    m = jnp.swapaxes(a, -1, -2) if transpose else a
    lm = jnp.swapaxes(log_a, -1, -2) if transpose else log_a
    reach = _pack_bits(m > 0)
    sizes = _sparse_sizes(a.shape[-1])
    if not sizes:
        return _Transition(a, log_a, transpose, reach, None, None, None)
    pred_log, pred_idx = jax.lax.top_k(lm, sizes[-1])
    deg = _max_in_batch(jnp.sum(jnp.isfinite(lm).astype(jnp.int32), axis=-1))   # the largest in-degree
    branch = sum((deg > r).astype(jnp.int32) for r in sizes)
    if not _DIAGONALS or a.ndim != 2:   # per-row matrices (a bank of models) rarely share few diagonals
        return _Transition(a, log_a, transpose, reach, pred_idx.astype(jnp.int32), pred_log, branch)
    # The diagonals in use: offset d = o − i in [−(K−1), K−1], index d + K − 1.
    k = a.shape[-1]
    o = jnp.arange(k, dtype=jnp.int32)
    fin = jnp.isfinite(lm).reshape((-1, k, k))
    present = jnp.zeros((2 * k - 1,), bool).at[(o[:, None] - o[None, :] + k - 1)].max(jnp.any(fin, axis=0))
    present = _any_each_in_batch(present)
    (idx,) = jnp.nonzero(present, size=_DIAGONALS, fill_value=2 * k - 1)
    diag_off = (idx - (k - 1)).astype(jnp.int32)                          # fill: offset k (off the matrix)
    src = o[None, :] - diag_off[:, None]                                  # (R, K): input i = o − d
    inside = (src >= 0) & (src < k)
    rows = jnp.take_along_axis(lm, jnp.broadcast_to(jnp.clip(src, 0, k - 1).T, lm.shape[:-1] + (_DIAGONALS,)),
                               axis=-1)                                   # (…, K, R): lm[o, o − d_r]
    rows = jnp.swapaxes(rows, -1, -2)
    diag_log = jnp.where(jnp.broadcast_to(inside, rows.shape), rows, -jnp.inf)
    diag_ok = jnp.sum(present.astype(jnp.int32)) <= _DIAGONALS
    return _Transition(a, log_a, transpose, reach, pred_idx.astype(jnp.int32), pred_log, branch,
                       diag_off, diag_log, diag_ok)


def _reachable(tr: _Transition, log_v: Array) -> Array:
    """(B, K) bool: output o has a predecessor i with finite ``log_v[i]`` and ``m_oi > 0``."""
    vb = _pack_bits(jnp.isfinite(log_v))[:, None, :]                         # (B, 1, W)
    rb = tr.reach[None] if tr.reach.ndim == 2 else tr.reach                    # (1|B, K, W)
    return jnp.any((vb & rb) != 0, axis=-1)


def _max_plus_dense(tr: _Transition, log_v: Array) -> Array:
    la = tr.log_a[None] if tr.log_a.ndim == 2 else tr.log_a
    if tr.transpose:   # out_j = max_i (v_i + log a_ij)
        return jnp.max(log_v[:, :, None] + la, axis=1)
    return jnp.max(la + log_v[:, None, :], axis=2)   # out_i = max_j (log a_ij + v_j)


def _max_plus_sparse(tr: _Transition, log_v: Array, size: int) -> Array:
    """The same maximum over the first ``size`` listed predecessors only (the same value when no output
    has more)."""
    out = None
    for r in range(size):
        if tr.pred_idx.ndim == 2:
            term = log_v[:, tr.pred_idx[:, r]] + tr.pred_log[None, :, r]
        else:
            term = jnp.take_along_axis(log_v, tr.pred_idx[:, :, r], axis=1) + tr.pred_log[:, :, r]
        out = term if out is None else jnp.maximum(out, term)
    return out


def _max_plus_diagonal(tr: _Transition, log_v: Array) -> Array:
    """The same maximum over the diagonals ``diag_off`` only (the same value when ``diag_ok``)."""
    b, k = log_v.shape
    pad = jnp.full((b, k), -jnp.inf, log_v.dtype)
    wide = jnp.concatenate([pad, log_v, pad], axis=1)                    # wide[:, k + i] = v_i
    out = None
    for r in range(_DIAGONALS):
        shifted = jax.lax.dynamic_slice_in_dim(wide, k - tr.diag_off[r], k, axis=1)   # v[o − d_r]
        dl = tr.diag_log[None, r] if tr.diag_log.ndim == 2 else tr.diag_log[:, r]
        term = shifted + dl
        out = term if out is None else jnp.maximum(out, term)
    return out


def _log_matvec(tr: _Transition, log_v: Array, shifted: Array, shift: Array) -> Array:
    """Row by row of ``log_v`` (B, K): ``log(exp(log_v) @ a)`` (forward) or ``log(exp(log_v) @ aᵀ)``,
    given ``shifted = exp(log_v − shift)`` (B, K) and the per-row ``shift`` (B, 1) (the step that made
    ``log_v`` already has them)."""
    if tr.a.ndim == 2:
        spec = "bi,ij->bj" if tr.transpose else "bj,ij->bi"
    else:
        spec = "bi,bij->bj" if tr.transpose else "bj,bij->bi"
    s = jnp.einsum(spec, shifted, tr.a)
    fast = _safe_log(s) + shift
    small = s < math.exp(-_EXACT_BELOW)

    def dense():
        need = small & _reachable(tr, log_v)
        return jax.lax.cond(_any_in_batch(need),
                            lambda: jnp.where(need, jnp.maximum(_max_plus_dense(tr, log_v), fast), fast),
                            lambda: fast)

    def fallback():
        if tr.branch is None:
            return dense()
        need = small & _reachable(tr, log_v)

        def sparse(size):
            return lambda: jnp.where(need, jnp.maximum(_max_plus_sparse(tr, log_v, size), fast), fast)

        def diagonal():
            return jnp.where(need, jnp.maximum(_max_plus_diagonal(tr, log_v), fast), fast)

        branches = [sparse(r) for r in _sparse_sizes(tr.a.shape[-1])] + [dense]
        if tr.diag_ok is None:
            return jax.lax.switch(tr.branch, branches)
        return jax.lax.switch(jnp.where(tr.diag_ok, 0, tr.branch + 1), [diagonal] + branches)

    # Branches only where some output is small (the test of reachability alone costs as much as the
    # product); the sparse max-plus is cheap enough to run without a further test.
    return jax.lax.cond(_any_in_batch(small), fallback, lambda: fast)


def _normalise_log(u: Array) -> tuple[Array, Array, Array, Array]:
    """``logsumexp`` of each row of ``u`` (B, K) as :func:`jax.scipy.special.logsumexp` computes it,
    with the by-products the next step needs: returns (c (B,), u − c, exp(u − max u), max u − c)."""
    mu = jnp.max(u, axis=-1, keepdims=True)
    mu = jax.lax.stop_gradient(jnp.where(jnp.isfinite(mu), mu, 0.0))
    e = jnp.exp(u - mu)
    c = jnp.log(jnp.sum(e, axis=-1, keepdims=True)) + mu
    return c[:, 0], u - c, e, mu - c


def _forward(log_pi, log_A, log_b, valid):
    """Batched forward pass: log_b (B, T, K), valid (B, T); one model (log_pi (K,), log_A (K, K)) or
    one per sequence ((B, K), (B, K, K)). Returns (ll (B,), log α (T, B, K))."""
    tr = _transition(jnp.exp(log_A), log_A, transpose=True)
    b, _, k = log_b.shape
    lp = log_pi if log_pi.ndim == 2 else jnp.broadcast_to(log_pi[None, :], (b, k))

    def fwd(carry, inp):
        # A step padded in every sequence (the tail of a padded batch) leaves the carry as it is.
        return jax.lax.cond(_any_in_batch(inp[1]), fwd_step, lambda c, _: (c, c[0]), carry, inp)

    def fwd_step(carry, inp):
        log_alpha, shifted, shift, started, ll = carry
        lb, ok = inp
        log_pred = jnp.where(started[:, None], _log_matvec(tr, log_alpha, shifted, shift), lp)
        c, new_alpha, new_shifted, new_shift = _normalise_log(log_pred + lb)
        keep = ok[:, None]
        carry = (jnp.where(keep, new_alpha, log_alpha), jnp.where(keep, new_shifted, shifted),
                 jnp.where(keep, new_shift, shift), started | ok, jnp.where(ok, ll + c, ll))
        return carry, new_alpha

    init = (jnp.full((b, k), -jnp.inf, jnp.float32), jnp.zeros((b, k), jnp.float32),
            jnp.zeros((b, 1), jnp.float32), jnp.zeros((b,), bool), jnp.zeros((b,), jnp.float32))
    (_, _, _, _, ll), log_alpha = jax.lax.scan(fwd, init, (jnp.swapaxes(log_b, 0, 1), valid.T))
    return ll, log_alpha


def _smoother(log_pi, log_A, log_b, valid, trans_counts: bool):
    """Batched forward–backward; returns an :class:`HMMPosterior` with a leading batch axis."""
    valid = valid.astype(bool)
    b, _, k = log_b.shape
    ll, log_alpha = _forward(log_pi, log_A, log_b, valid)        # (T, B, K)
    tr = _transition(jnp.exp(log_A), log_A, transpose=False)
    lb_t = jnp.swapaxes(log_b, 0, 1)

    def bwd(carry, inp):
        return jax.lax.cond(_any_in_batch(inp[1]), bwd_step, lambda c, _: (c, (c[0], c[0], c[3])), carry, inp)

    def bwd_step(carry, inp):
        log_msg, shifted, shift, has_next = carry   # log(b_t' β_t') of the next valid step t', normalised
        lb, ok = inp
        log_beta = jnp.where(has_next[:, None], _log_matvec(tr, log_msg, shifted, shift), 0.0)
        _, new_msg, new_shifted, new_shift = _normalise_log(lb + log_beta)
        keep = ok[:, None]
        carry = (jnp.where(keep, new_msg, log_msg), jnp.where(keep, new_shifted, shifted),
                 jnp.where(keep, new_shift, shift), has_next | ok)
        return carry, (log_beta, log_msg, has_next)

    init_b = (jnp.zeros((b, k), jnp.float32), jnp.ones((b, k), jnp.float32), jnp.zeros((b, 1), jnp.float32),
              jnp.zeros((b,), bool))
    _, (log_beta, log_next, has_next) = jax.lax.scan(bwd, init_b, (lb_t, valid.T), reverse=True)

    ok = valid.T[:, :, None]
    filtered = jnp.where(ok, jnp.exp(log_alpha), 0.0)
    lg = log_alpha + log_beta
    smoothed = jnp.where(ok, jnp.exp(lg - logsumexp(lg, axis=-1, keepdims=True)), 0.0)

    if trans_counts:
        # ξ_t(i, j) ∝ α_t(i) a_ij b_t'(j) β_t'(j) (the numerator of eq. (25)), normalised per step.
        lx = log_alpha[..., :, None] + log_A[None, None] + log_next[..., None, :]          # (T, B, K, K)
        z = logsumexp(lx, axis=(-2, -1), keepdims=True)
        use = (valid.T & has_next)[..., None, None] & jnp.isfinite(z)
        xi = jnp.where(use, jnp.exp(lx - jnp.where(jnp.isfinite(z), z, 0.0)), 0.0)
        counts = jnp.sum(xi, axis=0)
    else:
        counts = jnp.zeros((b, k, k), jnp.float32)
    return HMMPosterior(ll, jnp.swapaxes(filtered, 0, 1), jnp.swapaxes(smoothed, 0, 1), counts)


def smoother_from_log_probs(log_pi: Array, log_A: Array, log_b: Array, valid: Array,
                            trans_counts: bool = True) -> HMMPosterior:
    """Forward–backward (Table 2) on emission log-probabilities ``log_b``: one sequence (T, K) with
    ``valid`` (T,), or a batch (B, T, K) with (B, T) under one model (the batch shares each step's
    exact-fallback branch, which is cheaper than ``vmap``)."""
    if log_b.ndim == 2:
        post = _smoother(log_pi, log_A, log_b[None], valid[None], trans_counts)
        return jax.tree.map(lambda x: x[0], post)
    return _smoother(log_pi, log_A, log_b, valid, trans_counts)


def forward_backward(hmm: HMM, xs: Array, valid: Array | None = None,
                     trans_counts: bool = True) -> HMMPosterior:
    """Posterior of one sequence ``xs`` (T, D) under ``hmm``; padded steps (``valid`` False) skipped."""
    if valid is None:
        valid = jnp.ones(xs.shape[:1], bool)
    return smoother_from_log_probs(hmm.log_pi, hmm.log_A, emission_log_probs(hmm, xs), valid,
                                   trans_counts)


def log_likelihood(hmm: HMM, xs: Array, valid: Array | None = None) -> Array:
    """``log P(O | λ)`` of one sequence by the forward pass alone."""
    if valid is None:
        valid = jnp.ones(xs.shape[:1], bool)
    ll, _ = _forward(hmm.log_pi, hmm.log_A, emission_log_probs(hmm, xs)[None], valid[None].astype(bool))
    return ll[0]


def log_likelihood_per_model(hmms: HMM, xs: Array, valid: Array | None = None,
                             num_models: Array | None = None) -> Array:
    """``(M,)``: ``log P(O | λ_m)`` of one sequence under each of a stack of models (every field of
    ``hmms`` with a leading (M,) axis), as one batched forward pass.

    ``num_models``: only the models in slots ``0 .. num_models − 1`` are scored (−inf for the others),
    in chunks of up to 8, so empty slots of a bank cost nothing, and the emissions are computed only up to
    each model's last active state and the last valid step; each model's value is the one the whole stack
    would give.
    """
    if valid is None:
        valid = jnp.ones(xs.shape[:1], bool)
    valid = valid.astype(bool)

    def score(sub: HMM, emissions=emission_log_probs) -> Array:
        # A loop over models keeps each model's (T, K, D) whitened values in cache (2-4x faster than
        # one vmapped product on a CPU).
        log_b = jax.lax.map(lambda h: emissions(h, xs), sub)                      # (M, T, K)
        m = log_b.shape[0]
        ll, _ = _forward(sub.log_pi, sub.log_A, log_b, jnp.broadcast_to(valid[None, :], (m, valid.shape[0])))
        return ll

    if num_models is None:
        return score(hmms)
    total = hmms.log_pi.shape[0]
    chunk = max(c for c in range(1, min(8, total) + 1) if total % c == 0)

    def body(carry):
        i, out = carry
        sub = jax.tree.map(lambda a: jax.lax.dynamic_slice_in_dim(a, i * chunk, chunk), hmms)
        ll = score(sub, lambda h, x: _emission_log_probs_used(h, x, valid))
        return i + 1, jax.lax.dynamic_update_slice_in_dim(out, ll, i * chunk, axis=0)

    init = (jnp.zeros((), jnp.int32), jnp.full((total,), -jnp.inf, jnp.float32))
    _, out = jax.lax.while_loop(lambda c: c[0] * chunk < num_models, body, init)
    return jnp.where(jnp.arange(total) < num_models, out, -jnp.inf)


def viterbi_from_log_probs(log_pi: Array, log_A: Array, log_b: Array, valid: Array) -> Array:
    """Most likely state path (T,) int32; −1 on padded steps."""
    valid = valid.astype(bool)
    k = log_pi.shape[0]
    ident = jnp.arange(k, dtype=jnp.int32)

    def fwd(carry, inp):
        delta, started = carry
        lb, ok = inp
        cand = delta[:, None] + log_A                      # (from, to)
        ptr = jnp.argmax(cand, axis=0).astype(jnp.int32)
        best = jnp.max(cand, axis=0)
        new = jnp.where(started, best, log_pi) + lb
        ptr = jnp.where(started & ok, ptr, ident)          # padded / first steps pass the state through
        return (jnp.where(ok, new, delta), started | ok), ptr

    init = (jnp.full((k,), -jnp.inf, jnp.float32), jnp.zeros((), bool))
    (delta, _), ptrs = jax.lax.scan(fwd, init, (log_b, valid))
    last = jnp.argmax(delta).astype(jnp.int32)

    def back(state, ptr):
        return ptr[state], state

    _, path = jax.lax.scan(back, last, ptrs, reverse=True)
    return jnp.where(valid, path, -1).astype(jnp.int32)


def viterbi(hmm: HMM, xs: Array, valid: Array | None = None) -> Array:
    if valid is None:
        valid = jnp.ones(xs.shape[:1], bool)
    return viterbi_from_log_probs(hmm.log_pi, hmm.log_A, emission_log_probs(hmm, xs), valid)


def baum_welch_step(hmm: HMM, xs: Array, valid: Array | None = None) -> HMM:
    """One EM step for ``π`` and ``A`` with the emissions fixed (eqs. (25)–(26)).

    Eq. (26): ``π̄_i = γ_1(i)``; eq. (25): ``ā_ij = Σ_t ξ_t(i, j) / Σ_t γ_t(i)`` over consecutive valid
    steps. Zero entries stay zero (the structure is kept). A state that gets no posterior mass on any
    step with a successor keeps its old row (eq. (25) is 0/0 there).
    """
    if valid is None:
        valid = jnp.ones(xs.shape[:1], bool)
    post = forward_backward(hmm, xs, valid)
    first = jnp.argmax(valid)
    pi = jnp.where(hmm.active, post.smoothed_probs[first], 0.0)
    pi = pi / jnp.maximum(jnp.sum(pi), jnp.finfo(jnp.float32).tiny)
    row = jnp.sum(post.trans_counts, axis=-1, keepdims=True)
    a = jnp.where(row > 0, post.trans_counts / jnp.where(row > 0, row, 1.0), jnp.exp(hmm.log_A))
    return hmm._replace(log_pi=_safe_log(pi), log_A=_safe_log(a))


def blend(old: HMM, new: HMM, num_seen) -> HMM:
    """Eqs. (27)–(28): ``ā ← (ā + (N_p − 1)·a) / N_p`` and the same for ``π``, in probability space.

    ``old`` holds ``a``, ``π`` before the new sequence, ``new`` the Baum–Welch estimate from it and
    ``num_seen`` is ``N_p``, the sequences seen *including* the new one (``N_p = 1`` returns ``new``).
    """
    n = jnp.asarray(num_seen, jnp.float32)
    w = 1.0 / n
    pi = w * jnp.exp(new.log_pi) + (1.0 - w) * jnp.exp(old.log_pi)
    a = w * jnp.exp(new.log_A) + (1.0 - w) * jnp.exp(old.log_A)
    return new._replace(log_pi=_safe_log(pi), log_A=_safe_log(a))


def blend_seen(old: HMM, old_allowed: Array, new: HMM, num_seen) -> HMM:
    """Eqs. (27)–(28) as a running average over the sequences that had each entry.

    ``old`` is the model *before* the new sequence grew it (its states ``old.active``, its transitions
    ``old_allowed``), ``new`` the Baum–Welch estimate from the grown model (whose new states and edges
    started at ``π0`` / ``a0``, §4.3) and ``num_seen`` ``N_p``, including the new sequence. An entry the
    earlier ``N_p − 1`` sequences did not have — the ``π`` of a new state, a new edge out of an old
    state — is one they never used, so it counts ``0`` for them: ``(π̄_i + (N_p − 1)·0) / N_p``. A new
    state's row has been seen by this sequence alone and is its estimate. Everything else is
    :func:`blend`. ``π`` and every row still sum to one.

    Why not :func:`blend` on the grown model: there the ``(N_p − 1) / N_p`` share of the earlier
    sequences goes to the ``a0`` that initialised a new edge. A later demonstration that leaves the
    chain for one frame (a new node it never leaves by a forward edge: a dead end) then gets
    ``a ≈ (N_p − 1) / (2 N_p)`` on its entry edge from wherever it branched (``a0 = 1`` beside a row
    that summed to one) — 0.38 out of the first node at ``N_p = 4``, against 0.16 for the chain's own
    next step (measured on ``reproduce
    imitation_mixed_speeds``' true segments), so the chain a model plays left its first node for the
    dead end and played 4 frames for a 50-frame action.
    """
    had = old._replace(log_pi=jnp.where(old.active, old.log_pi, -jnp.inf),
                       log_A=jnp.where(old_allowed, old.log_A, -jnp.inf))
    mixed = blend(had, new, num_seen)
    return mixed._replace(log_A=jnp.where(old.active[:, None], mixed.log_A, _safe_log(jnp.exp(new.log_A))))


def viterbi_mse(hmm: HMM, xs: Array, valid: Array | None = None) -> Array:
    """DESIGN.md MSE: mean over valid steps and dimensions of ``(O_t − M_{s_t})²`` on the Viterbi path."""
    if valid is None:
        valid = jnp.ones(xs.shape[:1], bool)
    path = viterbi(hmm, xs, valid)
    recon = hmm.means[jnp.maximum(path, 0)]
    err = jnp.where(valid[:, None], (xs.astype(jnp.float32) - recon) ** 2, 0.0)
    n = jnp.maximum(jnp.sum(valid.astype(jnp.float32)), 1.0) * xs.shape[-1]
    return jnp.sum(err) / n


def _greedy_chain(hmm: HMM) -> tuple[Array, Array]:
    """The state chain a model most expects: start at the left-most state with ``π_i > 0``, stay the
    expected ``1 / (1 − a_ii)`` steps (one step in an absorbing state), move to the most likely other
    state; stop at a state with no way out or one already visited. Returns (states (K,) int32 with −1
    past the end, durations (K,) f32)."""
    k = hmm.log_pi.shape[0]
    a = jnp.exp(hmm.log_A)
    stay = jnp.diagonal(a)
    off = jnp.where(jnp.eye(k, dtype=bool), -jnp.inf, hmm.log_A)
    # An absorbing state (a_ii = 1: the end of a left-to-right chain) is where the motion arrives:
    # it is given one step, not an unbounded stay.
    dur = jnp.where(stay >= 1.0 - 1e-6, 1.0, 1.0 / jnp.maximum(1.0 - stay, 1e-3))

    def step(carry, _):
        cur, alive, seen = carry
        nxt = jnp.argmax(off[cur]).astype(jnp.int32)
        can = alive & jnp.isfinite(off[cur, nxt]) & ~seen[nxt]
        out = (jnp.where(alive, cur, -1), jnp.where(alive, dur[cur], 0.0))
        seen = seen.at[nxt].set(seen[nxt] | can)
        return (jnp.where(can, nxt, cur), can, seen), out

    # The left-most state that can start: a left-to-right model is read from its left end (argmax π
    # can be a late state that a faster repeat entered first, with no way onward).
    start = jnp.argmax(jnp.isfinite(hmm.log_pi)).astype(jnp.int32)
    seen0 = jnp.zeros((k,), bool).at[start].set(True)
    _, (states, durs) = jax.lax.scan(step, (start, jnp.ones((), bool), seen0), None, length=k)
    return states, durs


def sample_states(hmm: HMM, num_steps: int, key: Array) -> Array:
    """A state path ``(num_steps,)`` int32 drawn from ``π`` and ``A`` (:func:`generate` with a key emits
    each state's mean)."""
    a = hmm.log_A

    def step(s, k):
        nxt = jax.random.categorical(k, a[s]).astype(jnp.int32)
        return nxt, s

    k0, k1 = jax.random.split(key)
    s0 = jax.random.categorical(k0, hmm.log_pi).astype(jnp.int32)
    _, path = jax.lax.scan(step, s0, jax.random.split(k1, num_steps))
    return path


def generate(hmm: HMM, num_steps: int, key: Array | None = None) -> Array:
    """A motion (num_steps, D) from a model alone (no node counts: Fig. 11 draws
    :func:`selfimitate_jax.imitate.generate_targets` with each node's occupancy, and this one's error
    beside it, ``mse_generated_geometric``).

    Without ``key``: the deterministic expected motion — the greedy chain of :func:`_greedy_chain`,
    each state held for its expected duration ``1 / (1 − a_ii)``, the whole chain stretched to
    ``num_steps`` and the means joined piecewise-linearly (a state's mean is reached at the middle of
    its stay). With ``key``: a sampled state path (``π``, ``A``) emitting each state's mean.
    """
    if key is not None:
        return hmm.means[sample_states(hmm, num_steps, key)]
    states, durs = _greedy_chain(hmm)
    ok = states >= 0
    ends = jnp.cumsum(durs)
    mids = ends - 0.5 * durs
    total = ends[-1]
    t = (jnp.arange(num_steps, dtype=jnp.float32) + 0.5) * (total / num_steps)
    # Knot positions of the visited states; unvisited knots pushed past the end.
    knots = jnp.where(ok, mids, total + 1.0 + jnp.arange(states.shape[0], dtype=jnp.float32))
    pts = hmm.means[jnp.maximum(states, 0)]
    n_ok = jnp.sum(ok.astype(jnp.int32))
    hi = jnp.clip(jnp.searchsorted(knots, t), 1, jnp.maximum(n_ok - 1, 1))
    lo = hi - 1
    span = jnp.maximum(knots[hi] - knots[lo], 1e-6)
    w = jnp.clip((t - knots[lo]) / span, 0.0, 1.0)
    w = jnp.where(n_ok > 1, w, 0.0)
    return (1.0 - w)[:, None] * pts[lo] + w[:, None] * pts[hi]
