"""Topological Gaussian Adaptive Resonance Map (TGARM), seed §4.1, eqs (19)–(24), Algorithm 1.

Each node is a Gaussian (count ``n_j``, mean ``M_j``, full covariance ``Γ_j``) held in a fixed-capacity
buffer with an ``active`` mask; nodes are created in slot order, so the slot index *is* the order of
creation that TGAR-HMM's left-to-right structure uses. An observation ``O_t``:

1. Eq. (19)–(20): the likelihood ``p(O_t | j)`` of every active node; the winner is the most likely one.
2. Eq. (21): vigilance ``exp(-½ (O_t − M_j)ᵀ Γ_j⁻¹ (O_t − M_j)) ≥ ρ``. Algorithm 1 resets a winner that
   fails and searches the next best. With a fixed buffer this is the *most likely node among those
   that pass vigilance* (the reset-and-search loop visits the nodes in decreasing likelihood and stops
   at the first that passes, which is exactly that node); :mod:`selfimitate_jax.reference.tgarm` runs the
   literal loop and the tests show the two agree.
3. No node passes: a new node ``n = 1, M = O_t, Γ = γ·I`` (DESIGN.md; eq. (24) applied at ``n = 1`` would
   leave ``Γ = 0``). The buffer full: the observation is not learned and ``num_overflow`` counts it.
4. A node passes: eqs. (22)–(24) update it (eq. (24) uses the updated mean ``ξ_j``, as printed).
5. Every covariance written is floored at ``ε·I`` (eigenvalues clipped at ``cfg.cov_floor``), so joints
   that do not move in an action keep a non-singular Gaussian.
6. An edge joins the previous winner to the current one (directed ``prev → cur``; no self edges — the
   HMM adds self-loops itself). ``prev_winner`` is reset to −1 at the start of each sequence
   (:func:`run`).

Units: the observations are whatever the caller passes; in this project the 20 joint angles of the
demonstrator in radians (all 20 are learned; the static ones are held by the covariance floor), so ``γ``
and ``ε`` are in rad².
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from selfimitate_jax._batch import any_in_batch as _any_in_batch
from selfimitate_jax._batch import broadcast_together, check_params
from selfimitate_jax.errors import InputError, check_whole

__all__ = [
    "TGARMConfig", "TGARMParams", "TGARMState", "TGARMInfo",
    "init", "update", "run", "node_log_likelihoods", "floor_covariance", "refresh", "make_params",
]


@dataclasses.dataclass(frozen=True)
class TGARMConfig:
    """Static settings (hashable; a change recompiles).

    Attributes:
        capacity: the most nodes one map holds; observations past it are counted in ``num_overflow``.
        dim: the observation size ``N`` of eq. (19) (20 joint angles here).
        cov_floor: ``ε``: every covariance is kept ``⪰ ε·I`` (rad² for joint angles: 1e-4 is σ ≈ 0.6°).
    """

    capacity: int = 64
    dim: int = 20
    cov_floor: float = 1e-4

    def __post_init__(self):
        check_whole("TGARM ", capacity=self.capacity, dim=self.dim)
        if int(self.capacity) < 1:
            raise InputError(f"TGARM capacity must be >= 1, got {self.capacity}")
        if int(self.dim) < 1:
            raise InputError(f"TGARM dim must be >= 1, got {self.dim}")
        if not float(self.cov_floor) > 0.0:
            raise InputError(f"TGARM cov_floor must be > 0, got {self.cov_floor}")


class TGARMParams(NamedTuple):
    """Traced, sweepable parameters (give each a leading axis to vmap over a grid).

    Attributes:
        rho: baseline vigilance ``ρ̄ ∈ (0, 1)`` of eq. (21).
        gamma: the initial covariance ``Γ = γ·I`` of a new node (rad² for joint angles).
    """

    rho: Array    # () f32
    gamma: Array  # () f32


def vigilance_checks(rho, gamma) -> tuple:
    """:func:`selfimitate_jax._batch.check_params` rows of ρ (eq. 21's vigilance, in (0, 1)) and γ (the new
    node's covariance γ·I, > 0), shared by the library's parameters."""
    return (("rho", rho, lambda a: (a > 0) & (a < 1), "in (0, 1) (the vigilance of eq. 21)"),
            ("gamma", gamma, lambda a: a > 0, "a finite number > 0 (a new node's covariance γ·I)"))


def make_params(rho=0.85, gamma=0.01) -> TGARMParams:
    """``TGARMParams`` as float32 arrays broadcast to one common shape (a grid is a leading axis); a value
    out of range (a NaN, ρ outside (0, 1), γ ≤ 0) is an :class:`InputError` naming it."""
    check_params(vigilance_checks(rho, gamma))
    return TGARMParams(*broadcast_together([jnp.asarray(v, jnp.float32) for v in (rho, gamma)]))


class TGARMState(NamedTuple):
    """The map: nodes in slots ``0 .. num_active-1`` (creation order), directed edges between them."""

    means: Array        # (capacity, dim) f32: M_j (eq. 23's ξ_j)
    covs: Array         # (capacity, dim, dim) f32: Γ_j ⪰ ε·I; identity in inactive slots
    whiten: Array       # (capacity, dim, dim) f32: W_j = Γ_j^-½ (symmetric; from Γ_j's eigh)
    log_dets: Array     # (capacity,) f32: log |Γ_j|
    counts: Array       # (capacity,) f32: n_j (eq. 22); 0 in inactive slots
    active: Array       # (capacity,) bool
    num_active: Array   # () int32
    edges: Array        # (capacity, capacity) bool: edges[i, j] = winner i was followed by j
    prev_winner: Array  # () int32, −1 at the start of a sequence
    num_overflow: Array  # () int32: observations not learned, buffer full
    num_samples: Array  # () int32: observations presented (valid steps)


class TGARMInfo(NamedTuple):
    """Per-observation diagnostics (stacked over time by :func:`run`; never carried)."""

    winner: Array       # the node that learned O_t (new or matched); −1 if not learned
    created: Array     # a new node was made for O_t
    matched: Array     # an existing node passed vigilance
    overflow: Array    # no node passed and the buffer was full: O_t not learned
    vigilance: Array  # eq. (21) match value of the learning node (1 for a new node)
    finite: Array      # O_t was finite; a NaN or inf observation is not learned (nor counted as a sample)


def init(cfg: TGARMConfig, params: TGARMParams | None = None) -> TGARMState:
    """An empty map (``params`` unused: kept for the common ``init(cfg, params)`` shape)."""
    del params
    c, d = cfg.capacity, cfg.dim
    return TGARMState(
        means=jnp.zeros((c, d), jnp.float32),
        covs=jnp.broadcast_to(jnp.eye(d, dtype=jnp.float32), (c, d, d)),
        whiten=jnp.broadcast_to(jnp.eye(d, dtype=jnp.float32), (c, d, d)),
        log_dets=jnp.zeros((c,), jnp.float32),
        counts=jnp.zeros((c,), jnp.float32),
        active=jnp.zeros((c,), bool),
        num_active=jnp.zeros((), jnp.int32),
        edges=jnp.zeros((c, c), bool),
        prev_winner=jnp.full((), -1, jnp.int32),
        num_overflow=jnp.zeros((), jnp.int32),
        num_samples=jnp.zeros((), jnp.int32),
    )


def floor_covariance(cov: Array, eps: float) -> tuple[Array, Array, Array]:
    """``Γ`` symmetrised with its eigenvalues clipped at ``ε`` (the nearest ``Γ' ⪰ ε·I``), with the
    whitening ``W = Γ'^-½`` (``WᵀW = Γ'⁻¹``) and ``log |Γ'|`` from the same eigh."""
    sym = 0.5 * (cov + cov.T)
    w, v = jnp.linalg.eigh(sym)
    w = jnp.maximum(w, eps)
    # The symmetric root Γ'^-½ = V diag(w)^-½ Vᵀ: unique, unlike diag(w)^-½ Vᵀ (eigenvector signs).
    return (v * w[None, :]) @ v.T, (v * jax.lax.rsqrt(w)[None, :]) @ v.T, jnp.sum(jnp.log(w))


def refresh(state: TGARMState, cfg: TGARMConfig) -> TGARMState:
    """Recompute the floored covariances' derived fields (``whiten``, ``log_dets``) from ``covs``
    (for a state whose covariances were written directly)."""
    covs, whiten, log_dets = jax.vmap(lambda c: floor_covariance(c, cfg.cov_floor))(state.covs)
    return state._replace(covs=covs, whiten=whiten, log_dets=log_dets)


def node_log_likelihoods(state: TGARMState, x: Array) -> tuple[Array, Array]:
    """Eq. (19) in log form for every node: ``(log p(x | j), d²_j)`` with ``d²`` the squared
    Mahalanobis distance (the exponent of eqs. (19) and (21))."""
    z = jnp.einsum("kij,kj->ki", state.whiten, x[None, :] - state.means)
    d2 = jnp.sum(z * z, axis=-1)
    dim = state.means.shape[-1]
    return -0.5 * (d2 + state.log_dets + dim * math.log(2.0 * math.pi)), d2


def update(
    cfg: TGARMConfig, params: TGARMParams, state: TGARMState, x: Array
) -> tuple[TGARMState, TGARMInfo]:
    """Learn one observation (Algorithm 1, one pass of steps 1–17). A non-finite observation leaves the
    map as it was (``info.finite`` False): one NaN would poison the node it reached and every score
    against it."""
    return _update(cfg, params, state, x, jnp.ones((), bool))


def _update(cfg: TGARMConfig, params: TGARMParams, state: TGARMState, x: Array,
            ok: Array) -> tuple[TGARMState, TGARMInfo]:
    """:func:`update` of an observation that is presented (``ok``) or a padded step (``ok`` False: the
    state comes back unchanged, and the info says nothing was learned). A non-finite observation is
    treated as a padded one. Only the learning node's slot and one edge are written, so a step costs
    O(dim²), not a copy of every node's covariance."""
    x = x.astype(jnp.float32)
    finite = jnp.all(jnp.isfinite(x))
    x = jnp.where(finite, x, 0.0)
    ok = ok & finite
    loglik, d2 = node_log_likelihoods(state, x)
    vig = jnp.exp(-0.5 * d2)                                   # eq. (21)
    passes = state.active & (vig >= params.rho)
    # Eq. (20) over the nodes that survive the reset-and-search of Algorithm 1.
    score = jnp.where(passes, loglik, -jnp.inf)
    best = jnp.argmax(score).astype(jnp.int32)
    matched = jnp.any(passes)
    full = state.num_active >= cfg.capacity
    created = ~matched & ~full
    overflow = ~matched & full
    learned = matched | created
    slot = jnp.where(created, state.num_active, best)
    write = learned & ok

    # Eqs. (22)–(24) on a match; n = 1, M = O, Γ = γ·I on creation.
    n = jnp.where(created, 1.0, state.counts[slot] + 1.0)
    mean_old = state.means[slot]
    mean = jnp.where(created, x, (1.0 - 1.0 / n) * mean_old + (1.0 / n) * x)
    dev = x - mean
    cov_old = state.covs[slot]
    cov_match = (1.0 - 1.0 / n) * cov_old + (1.0 / n) * jnp.outer(dev, dev)
    cov_new = params.gamma * jnp.eye(cfg.dim, dtype=jnp.float32)
    cov, whiten, log_det = floor_covariance(jnp.where(created, cov_new, cov_match), cfg.cov_floor)

    prev = state.prev_winner
    add_edge = write & (prev >= 0) & (prev != slot)
    safe_prev = jnp.maximum(prev, 0)
    edges = state.edges.at[safe_prev, slot].set(state.edges[safe_prev, slot] | add_edge)

    def put(buf, val):   # overflow or padding: nothing learned, the slot keeps its value
        return buf.at[slot].set(jnp.where(write, val, buf[slot]))

    new = TGARMState(
        means=put(state.means, mean),
        covs=put(state.covs, cov),
        whiten=put(state.whiten, whiten),
        log_dets=put(state.log_dets, log_det),
        counts=put(state.counts, n),
        active=put(state.active, jnp.ones((), bool)),
        num_active=state.num_active + (created & ok).astype(jnp.int32),
        edges=edges,
        # Overflow: the previous winner stays the one to link from.
        prev_winner=jnp.where(write, slot, prev),
        num_overflow=state.num_overflow + (overflow & ok).astype(jnp.int32),
        num_samples=state.num_samples + ok.astype(jnp.int32),
    )
    info = TGARMInfo(
        winner=jnp.where(write, slot, -1).astype(jnp.int32),
        created=created & ok,
        matched=matched & ok,
        overflow=overflow & ok,
        vigilance=jnp.where(ok, jnp.where(created, 1.0, jnp.where(matched, vig[best], 0.0)), 0.0).astype(
            jnp.float32),
        finite=finite,
    )
    return new, info


def run(
    cfg: TGARMConfig,
    params: TGARMParams,
    xs: Array,
    valid: Array | None = None,
    state: TGARMState | None = None,
) -> tuple[TGARMState, TGARMInfo]:
    """Learn one sequence (a ``lax.scan`` of :func:`update`); padded steps (``valid`` False) are skipped,
    and so are non-finite observations (``info.finite`` False; ``state.num_samples`` does not count them).

    ``state`` continues an existing map (incremental learning); ``prev_winner`` is reset first, so the
    first observation of the sequence links to nothing.
    """
    if len(jnp.shape(xs)) != 2 or jnp.shape(xs)[-1] != cfg.dim:
        raise InputError(f"TGARM takes observations of shape (T, {cfg.dim}), got {tuple(jnp.shape(xs))}")
    if state is None:
        state = init(cfg, params)
    if valid is None:
        valid = jnp.ones(xs.shape[:1], bool)
    state = state._replace(prev_winner=jnp.full((), -1, jnp.int32))

    def step(carry, inp):
        # A step padded in every sequence of a batch (under vmap) is skipped outright.
        return jax.lax.cond(_any_in_batch(inp[1]), learn, skip, carry, inp)

    def skip(carry, inp):
        return carry, TGARMInfo(jnp.full((), -1, jnp.int32), jnp.zeros((), bool), jnp.zeros((), bool),
                                jnp.zeros((), bool), jnp.zeros((), jnp.float32), jnp.all(jnp.isfinite(inp[0])))

    def learn(carry, inp):
        return _update(cfg, params, carry, *inp)  # padded and non-finite steps learn nothing

    return jax.lax.scan(step, state, (xs.astype(jnp.float32), valid.astype(bool)))
