"""Incremental Kernel Slow Feature Analysis (Inc-KSFA) and its significance ratio ζ (seed §3.2–3.3).

One frame at a time, in fixed memory, without any kinematic model:

1. **Kernel features** (Eq. (8)): the empirical kernel map ``z_t = [κ(d_1, x_t), …, κ(d_M, x_t)]`` over a
   fixed-capacity dictionary of frames ``d_k`` (RBF ``κ(a,b) = exp(-‖a-b‖² / (2 σ² m))`` with ``m`` the
   number of pixels, so σ is an RMS pixel difference; or linear ``κ(a,b) = a·b / m``).
   *Novelty rule*: a frame is admitted when its largest normalised kernel value to the dictionary (its
   coherence) is below ``params.admit``. *Full policy*: once all ``capacity`` slots are used, either the
   least-recently-used atom is replaced (``"replace_lru"``, default: the stream is unbounded and the
   poses it shows drift) or no frame is admitted any more (``"freeze"``). A coordinate whose atom is new
   or replaced has no past: its past is taken as constant at the previous frame's value κ(d_k, x_{t−1})
   (the mean entry is set to it; its row of the whitening basis — an exact "downdate" of the truncated
   SVD when an atom is replaced — and of the derivative covariance are cleared), so the data and the
   derivative statistics stay consistent and the derivative sees no artificial jump. Admissions, replacements and
   frames refused while frozen are counted in the state.
2. **Incremental whitening**: the mean (Eq. (11)) and a rank-``r`` truncated SVD ``U D`` of the centred
   feature matrix, updated with the mean-correction column ``sqrt(n/(n+1)) (z_t − μ)`` through the small
   ``(r+1)×(r+1)`` matrix Ψ (Eqs. (12)–(14)); ``S = U D⁻¹ √n`` whitens (unit variance, Eq. (6)).
   Directions whose variance is below ``params.noise_floor`` are not whitened (they are numerically
   singular: "we only keep the non-singular dimensions").
3. **Slow features**: the derivative ``ż_t = z_t − z_{t−1}`` (forward difference, ``P_n``) updates the
   centred derivative covariance by Eq. (15); the eigen-decomposition ``Sᵀ Ċ S = R H Rᵀ`` gives the slow
   directions ``W = S R_J`` (the ``J = num_slow`` smallest eigenvalues).
4. **Significance ratio**: ``δ_t = ż_tᵀ W_{t−1} W_{t−1}ᵀ ż_t`` (Eq. (16), with the features of the
   previous step as in Eq. (18)'s ``δ_{i−1}(z_t)``); ``μ_{t−1} = Σ_J h_j + μ̇ᵀ W Wᵀ μ̇`` from the
   eigen-spectrum (Eq. (17)) — the mean of δ over all past derivatives under the current features, which
   a test checks against a direct sum; and ``ζ_t = δ_t / μ_{t−1}`` (Eq. (18), read as in DESIGN.md: the
   seed's extra factor ``(t−1)`` would turn the mean back into a sum and make ζ grow with the stream).

The start/end decision on ζ (threshold τ with hysteresis, noise reference, minimum duration and gap) is
:mod:`selfimitate_jax.boundaries`, kept apart so that a τ sweep reuses one ζ series;
:mod:`selfimitate_jax.segmenter` runs the two together one frame at a time (its ``update`` returns δ_t,
ζ_t and the decision made at frame t, from one fixed-size state).

Optional forgetting (``params.forget`` = λ < 1) discounts old statistics geometrically (effective memory
``1/(1−λ)`` frames); λ = 1 is the seed's equal weighting and what the batch-equivalence tests use.

Shapes: ``m = frame_size[0] * frame_size[1]`` pixels, ``M = capacity``, ``r = rank``, ``J = num_slow``.
Per-frame cost is O(M·m + M·r² + M²·r + r³), independent of the stream length; the state's size is fixed.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from selfimitate_jax._batch import any_in_batch as _any_in_batch
from selfimitate_jax._batch import broadcast_together, check_params
from selfimitate_jax.errors import InputError, check_whole

KERNELS = ("rbf", "linear")
FULL_POLICIES = ("replace_lru", "freeze")
DELTA_WITH = ("previous", "current")
_BIG = 1e3  # whitened derivative variance is ≤ 4 for any signal; this parks unused directions last
_REORTH_EVERY = 64  # steps between re-orthonormalisations of U (float32 drift over long streams)


@dataclasses.dataclass(frozen=True)
class KSFAConfig:
    """Static settings (shapes, kernel kind). Hashable: ``jit`` specialises on it.

    Attributes:
      frame_size: (width, height) of the preprocessed frames (``frames.preprocess``).
      capacity: dictionary size M.
      rank: truncation rank r of the incremental SVD (whitening).
      num_slow: J, the number of slowest features in δ (Eq. (16)).
      kernel: "rbf" or "linear".
      full_policy: what happens to a novel frame once the dictionary is full ("replace_lru" | "freeze").
      delta_with: the slow features δ_t is measured with: "previous" (W_{t−1}, Eq. (18)'s δ_{i−1}(z_t))
        or "current" (W_t, updated with frame t first, Eq. (16)'s W_i).
      lag: k of the temporal difference ż_t = z_t − z_{t−k} (1 = the seed's forward difference P_n;
        a larger k raises the motion-to-noise ratio of δ by about k² for slow motions).
      dtype: "float32" or "float64" (the latter needs ``jax_enable_x64``).
    """

    frame_size: tuple[int, int] = (40, 30)
    capacity: int = 256
    rank: int = 32
    num_slow: int = 16
    kernel: str = "rbf"
    full_policy: str = "replace_lru"
    delta_with: str = "previous"
    lag: int = 1
    dtype: str = "float32"

    def __post_init__(self):
        if self.kernel not in KERNELS:
            raise InputError(f"kernel must be one of {KERNELS}, got {self.kernel!r}")
        if self.full_policy not in FULL_POLICIES:
            raise InputError(f"full_policy must be one of {FULL_POLICIES}, got {self.full_policy!r}")
        if self.delta_with not in DELTA_WITH:
            raise InputError(f"delta_with must be one of {DELTA_WITH}, got {self.delta_with!r}")
        if self.dtype not in ("float32", "float64"):
            raise InputError(f"dtype must be float32 or float64, got {self.dtype!r}")
        if isinstance(self.frame_size, (str, bytes)) or not hasattr(self.frame_size, "__len__") \
                or len(self.frame_size) != 2:
            raise InputError(f"frame_size must be (width, height), got {self.frame_size!r}")
        # a list ([40, 30], as JSON gives it) as the tuple a static argument must be (hashable)
        object.__setattr__(self, "frame_size", tuple(self.frame_size))
        w, h = self.frame_size
        check_whole("", frame_width=w, frame_height=h, capacity=self.capacity, rank=self.rank,
                    num_slow=self.num_slow, lag=self.lag)
        if w < 1 or h < 1:
            raise InputError(f"frame_size must be positive, got {self.frame_size}")
        if self.lag < 1:
            raise InputError(f"lag must be ≥ 1, got {self.lag}")
        if self.capacity < 2:
            raise InputError(f"capacity must be ≥ 2, got {self.capacity}")
        if not 1 <= self.rank <= self.capacity:
            raise InputError(f"rank must be in [1, capacity={self.capacity}], got {self.rank}")
        if not 1 <= self.num_slow <= self.rank:
            raise InputError(f"num_slow must be in [1, rank={self.rank}], got {self.num_slow}")

    @property
    def input_dim(self) -> int:
        return int(self.frame_size[0] * self.frame_size[1])


class KSFAParams(NamedTuple):
    """Traced hyper-parameters (a leading axis on each = one sweep point).

    Attributes:
      sigma: RBF width σ, as an RMS per-pixel difference (frames in [0, 1]); unused by "linear".
      admit: coherence threshold of the novelty rule: a frame joins the dictionary when
        ``max_k κ(x, d_k) / sqrt(κ(x,x) κ(d_k,d_k)) < admit``.
      noise_floor: whitening ignores directions of the feature covariance with variance below this.
      forget: forgetting factor λ ∈ (0, 1] of every running statistic (1 = the seed's equal weights).
    """

    sigma: Array
    admit: Array
    noise_floor: Array
    forget: Array


class KSFAState(NamedTuple):
    atoms: Array  # (M, m) dictionary frames
    atom_self: Array  # (M,) κ(d_k, d_k), for the normalised coherence
    active: Array  # (M,) bool
    num_active: Array  # () int32
    last_used: Array  # (M,) int32, step at which the atom was last the nearest (LRU policy)
    step: Array  # () int32, frames seen (valid, finite)
    count: Array  # () n: (discounted) number of feature samples
    mean: Array  # (M,) μ, Eq. (11)
    basis: Array  # (M, r) U, left singular vectors of the centred feature matrix
    sing: Array  # (r,) D, its singular values (descending)
    dcount: Array  # () number of derivative samples
    dmean: Array  # (M,) μ̇
    dcov: Array  # (M, M) centred derivative scatter, Eq. (15)
    z_prev: Array  # (lag, M) features of the last `lag` frames, ring buffer at step % lag
    x_prev: Array  # (m,) previous frame
    proj: Array  # (M, J) W = S R_J after the previous step
    mu: Array  # () μ after the previous step (Eq. (17))
    delta_sum: Array  # () running sum of δ (for the Eq. (17) cross-check)
    delta_num: Array  # ()
    num_admitted: Array
    num_replaced: Array
    num_refused: Array  # novel frames not admitted because the dictionary was frozen full
    num_nonfinite: Array  # frames skipped for NaN/inf pixels


class KSFAInfo(NamedTuple):
    delta: Array  # δ_t, Eq. (16)
    mu: Array  # μ_{t−1}, Eq. (17), from the eigen-spectrum
    mu_running: Array  # running mean of past δ (the quantity Eq. (17) approximates)
    zeta: Array  # ζ_t = δ_t / μ_{t−1}, Eq. (18)
    slowness: Array  # h_1, the smallest eigenvalue of H (whitened derivative variance)
    num_slow: Array  # slow directions actually available (≤ J; fewer while rank is low)
    coherence: Array  # largest normalised kernel value to the dictionary
    admitted: Array
    replaced: Array
    num_active: Array
    finite: Array  # False: the frame had NaN/inf pixels and was skipped
    valid: Array


def default_config() -> KSFAConfig:
    """The configuration chosen once for all episodes: 40×30 frames (results/table3.md says why), the
    whitening rank r = 48, J = 32 slow features and the temporal difference over two frames (lag 2),
    chosen with the kernel width, the admission threshold and the boundary rule by ``selfimitate
    reproduce segmentation_calibration`` (results/segmentation_calibration.md). The dataclass's own
    defaults (rank 32, J 16, lag 1: the seed's forward difference) are the earlier releases'."""
    return KSFAConfig(rank=48, num_slow=32, lag=2)


def default_params(dtype=jnp.float32) -> KSFAParams:
    """The hyper-parameters chosen once for all episodes (σ 0.025, admit 0.9), jointly with the boundary
    rule, by ``selfimitate reproduce segmentation_calibration`` (results/segmentation_calibration.md).

    The noise floor 10⁻⁶ is set from the sensor, not fitted: with one atom (before the first motion) the
    kernel feature κ(x_t, d_0) varies only with the sensor noise, by ≈ 1.6·10⁻⁷ (σ_noise 0.01) to
    3.6·10⁻⁷ (0.015) in variance at this σ and 40×30; below the floor such a direction is not whitened,
    so pure noise is not blown up to unit variance and ζ stays 0 until something moves (at 10⁻⁷ it did
    not: spurious segments before the first action, which moved its start by −16 … +4 frames with the
    noise seed)."""
    return make_params(sigma=0.025, admit=0.9, noise_floor=1e-6, forget=1.0, dtype=dtype)


def make_params(sigma=0.1, admit=0.8, noise_floor=1e-7, forget=1.0, dtype=jnp.float32) -> KSFAParams:
    """Build :class:`KSFAParams` from Python or array values, broadcast to one common shape: a grid is a
    leading axis, ``jax.vmap`` maps every field along it (``make_params(sigma=jnp.array([...]))``).

    The keyword defaults are the earlier releases' (and the feature streams' noise floor), not the values
    chosen for frames: for a grid around those, :func:`replace_params` on :func:`default_params`."""
    vals = dict(sigma=sigma, admit=admit, noise_floor=noise_floor, forget=forget)
    check_params((("sigma", sigma, lambda a: a > 0, "> 0 (a finite kernel width)"),
                  ("admit", admit, np.isfinite, "a finite coherence threshold"),
                  ("noise_floor", noise_floor, lambda a: a >= 0, "a finite number ≥ 0"),
                  ("forget", forget, lambda a: (a > 0) & (a <= 1), "in (0, 1]")))
    return KSFAParams(*broadcast_together([jnp.asarray(vals[k], dtype) for k in KSFAParams._fields]))


def replace_params(params: KSFAParams, **values) -> KSFAParams:
    """``params`` with ``values`` (scalars or arrays: a grid) in place of its own, checked as
    :func:`make_params` checks them and broadcast to one shape, e.g. a σ grid around the defaults:
    ``replace_params(default_params(), sigma=jnp.array([0.02, 0.025, 0.03]))``."""
    unknown = sorted(set(values) - set(KSFAParams._fields))
    if unknown:
        raise InputError(f"unknown KSFA parameter {unknown[0]!r}; valid: {', '.join(KSFAParams._fields)}")
    return make_params(**{**params._asdict(), **values}, dtype=params.sigma.dtype)


def _dtype(cfg: KSFAConfig):
    return jnp.float64 if cfg.dtype == "float64" else jnp.float32


def init(cfg: KSFAConfig, params: KSFAParams, dictionary=None) -> KSFAState:
    """An empty state; ``dictionary`` ``(k, m)`` (k ≤ capacity) pre-fills atoms (tests, warm starts)."""
    del params
    dt = _dtype(cfg)
    M, m, r, J = cfg.capacity, cfg.input_dim, cfg.rank, cfg.num_slow
    zero = jnp.zeros((), dt)
    izero = jnp.zeros((), jnp.int32)
    atoms = jnp.zeros((M, m), dt)
    active = jnp.zeros((M,), bool)
    atom_self = jnp.zeros((M,), dt)
    if dictionary is not None:
        d = jnp.asarray(dictionary, dt)
        if d.ndim != 2 or d.shape[1] != m or d.shape[0] > M:
            raise InputError(f"dictionary must have shape (k≤{M}, {m}), got {tuple(d.shape)}")
        k = d.shape[0]
        atoms = atoms.at[:k].set(d)
        active = active.at[:k].set(True)
        atom_self = atom_self.at[:k].set(_self_kernel(cfg, d))
        num_active = jnp.asarray(k, jnp.int32)
    else:
        num_active = izero
    return KSFAState(
        atoms=atoms, atom_self=atom_self, active=active, num_active=num_active,
        last_used=jnp.zeros((M,), jnp.int32), step=izero, count=zero,
        mean=jnp.zeros((M,), dt), basis=jnp.zeros((M, r), dt), sing=jnp.zeros((r,), dt),
        dcount=zero, dmean=jnp.zeros((M,), dt), dcov=jnp.zeros((M, M), dt),
        z_prev=jnp.zeros((cfg.lag, M), dt), x_prev=jnp.zeros((m,), dt), proj=jnp.zeros((M, J), dt),
        mu=zero, delta_sum=zero, delta_num=zero,
        num_admitted=izero, num_replaced=izero, num_refused=izero, num_nonfinite=izero,
    )


# --------------------------------------------------------------------------------------- kernels
def _self_kernel(cfg, x):
    """κ(x, x) for rows of x (RBF: 1)."""
    if cfg.kernel == "rbf":
        return jnp.ones(x.shape[:-1], x.dtype)
    return jnp.sum(x * x, axis=-1) / cfg.input_dim


def _kernel_row(cfg, params, atoms, x):
    """Eq. (8): κ(d_k, x) for every atom (unmasked)."""
    m = cfg.input_dim
    if cfg.kernel == "rbf":
        d2 = jnp.sum((atoms - x[None, :]) ** 2, axis=-1) / m
        return jnp.exp(-d2 / (2.0 * params.sigma**2))
    return atoms @ x / m


def _kernel_pair(cfg, params, a, b):
    m = cfg.input_dim
    if cfg.kernel == "rbf":
        return jnp.exp(-jnp.sum((a - b) ** 2) / m / (2.0 * params.sigma**2))
    return jnp.dot(a, b) / m


# --------------------------------------------------------------------------------------- linear algebra
def _small_svd(a):
    """Thin SVD ``(U, s, Vᵀ)`` of a small square matrix (Ψ of eq. 13, R of the re-orthonormalisation).

    On CPU it uses the QR algorithm: JAX's default there intermittently took 48 ms for a 49×49 matrix
    (92–96 ms at 65×65) on a 2-core machine whose cores were busy with other work, against 0.4–0.8 ms
    idle, and the QR algorithm 0.45–0.81 ms busy or idle (``benchmarks/svd_load.py``; results/
    benchmarks.md). Other platforms keep JAX's default.
    """
    def qr(m):
        return tuple(jax.lax.linalg.svd(m, full_matrices=False, algorithm=jax.lax.linalg.SvdAlgorithm.QR))

    def default(m):
        return tuple(jnp.linalg.svd(m, full_matrices=False))

    return jax.lax.platform_dependent(a, cpu=qr, default=default)


def _svd_add_column(basis, sing, col, keep):
    """Eqs. (12)–(14): rank-r SVD of [U D | c] from that of U D, through Ψ of size (r+1)×(r+1)."""
    r = sing.shape[0]
    p = basis.T @ col
    resid = col - basis @ p
    resid = resid - basis @ (basis.T @ resid)  # one re-projection: U is orthonormal only to rounding
    rho = jnp.sqrt(jnp.sum(resid**2))
    scale = jnp.maximum(jnp.max(sing), jnp.sqrt(jnp.sum(col**2)))
    has_new = rho > _rel_tol(basis.dtype) * jnp.maximum(scale, jnp.finfo(basis.dtype).tiny)
    q = jnp.where(has_new, resid / jnp.where(has_new, rho, 1.0), 0.0)
    rho = jnp.where(has_new, rho, 0.0)
    top = jnp.concatenate([jnp.diag(sing), p[:, None]], axis=1)
    bottom = jnp.concatenate([jnp.zeros((1, r), sing.dtype), rho[None, None]], axis=1)
    psi = jnp.concatenate([top, bottom], axis=0)  # Eq. (13)
    u_hat, d_hat, _ = _small_svd(psi)
    new_basis = jnp.concatenate([basis, q[:, None]], axis=1) @ u_hat  # Eq. (14): U' = [U q] Û
    new_basis, new_sing = _drop_null(new_basis[:, :r], d_hat[:r])
    return (jnp.where(keep, new_basis, basis), jnp.where(keep, new_sing, sing))


def _rel_tol(dtype):
    return 1e-6 if dtype == jnp.float32 else 1e-12


def _drop_null(basis, sing):
    """Zero the columns of numerically null singular values: U's columns are orthonormal or zero.

    Without this, rounding-level singular values carry arbitrary (non-orthogonal) columns that later
    columns mix into, and the decomposition drifts away from the data.
    """
    ok = sing > _rel_tol(sing.dtype) * jnp.maximum(sing[0], jnp.finfo(sing.dtype).tiny)
    return jnp.where(ok[None, :], basis, 0.0), jnp.where(ok, sing, 0.0)


def _svd_clear_row(basis, sing, k):
    """Exact SVD of (I − e_k e_kᵀ) U D: coordinate k of every past feature set to zero."""
    b = basis.at[k].set(0.0)
    bd = b * sing[None, :]
    gram = bd.T @ bd
    lam, vec = jnp.linalg.eigh(gram)
    lam, vec = lam[::-1], vec[:, ::-1]
    new_sing = jnp.sqrt(jnp.maximum(lam, 0.0))
    # eigh of the Gram squares the condition number: use √tol for the null test.
    ok = new_sing > jnp.sqrt(_rel_tol(sing.dtype)) * jnp.maximum(new_sing[0], jnp.finfo(sing.dtype).tiny)
    new_basis = (bd @ vec) / jnp.where(ok, new_sing, 1.0)[None, :]
    return jnp.where(ok[None, :], new_basis, 0.0), jnp.where(ok, new_sing, 0.0)


def _reorthonormalise(basis, sing):
    """Re-orthonormalise U D (keeps the product, fixes rounding drift) via a thin QR + small SVD."""
    qm, rm = jnp.linalg.qr(basis * sing[None, :])
    u_s, d_s, _ = _small_svd(rm)
    return _drop_null(qm @ u_s, d_s)


def slow_features(cfg: KSFAConfig, params: KSFAParams, state: KSFAState):
    """Whitening S and slow projection W = S R_J from the state's statistics (Eqs. (6), (15), (17)).

    Returns:
      proj: ``(M, J)`` W (zero columns where fewer than J directions exist).
      h: ``(J,)`` the J smallest eigenvalues of H = Sᵀ (Ċ / ṅ) S (zero where unused).
      sel: ``(J,)`` bool, which columns are real directions.
    """
    n = jnp.maximum(state.count, 1.0)
    var = state.sing**2 / n
    top = jnp.maximum(var[0], 1e-30)
    eps = 1e-10 if cfg.dtype == "float32" else 1e-14
    use = (var > params.noise_floor) & (var > eps * top) & (state.sing > 0)
    inv = jnp.where(use, jnp.sqrt(n) / jnp.where(use, state.sing, 1.0), 0.0)
    white = state.basis * inv[None, :]  # S = U D⁻¹ √n: Sᵀ (scatter / n) S = I on used directions
    dn = jnp.maximum(state.dcount, 1.0)
    g = white.T @ (state.dcov / dn) @ white
    g = 0.5 * (g + g.T)
    usef = use.astype(g.dtype)
    g = g * usef[:, None] * usef[None, :] + jnp.diag((1.0 - usef) * _BIG)
    h, rot = jnp.linalg.eigh(g)  # ascending: the slowest first
    J = cfg.num_slow
    h, rot = h[:J], rot[:, :J]
    sel = h < 0.5 * _BIG
    proj = (white @ rot) * sel[None, :].astype(white.dtype)
    return proj, jnp.where(sel, h, 0.0), sel


def _mu_from_spectrum(state_dmean, proj, h):
    """Eq. (17): mean of ‖Wᵀ ż‖² over past derivatives = Σ_J h_j + μ̇ᵀ W Wᵀ μ̇."""
    wm = proj.T @ state_dmean
    return jnp.sum(h) + jnp.sum(wm**2)


def _where_branch(pred, fn, operands):
    """``fn(operands)`` where ``pred`` holds, else ``operands``: a ``lax.cond`` that stays one under ``vmap``.

    With a batched predicate a plain ``lax.cond`` becomes a select that runs ``fn`` for every member at
    every frame (the re-orthonormalisation and the replacement's exact downdate, each an r×r
    decomposition: they halved a vmapped batch's frames/s). Here the branch runs when any member of the
    batch needs it (:func:`selfimitate_jax._batch.any_in_batch`) and each member keeps its own operands
    unless its own ``pred`` holds, so a member's result never depends on the rest of the batch and is the
    unbatched cond's, bit for bit.
    """
    def take(ops):
        return jax.tree.map(lambda new, old: jnp.where(pred, new, old), fn(ops), ops)

    return jax.lax.cond(_any_in_batch(pred), take, lambda ops: ops, operands)


# --------------------------------------------------------------------------------------- update
def update(cfg: KSFAConfig, params: KSFAParams, state: KSFAState, x: Array):
    """One Inc-KSFA step on one preprocessed frame ``x`` (``(m,)``, values in [0, 1]).

    Returns ``(new_state, info)``; a frame with NaN/inf pixels leaves the state unchanged (counted).
    """
    dt = _dtype(cfg)
    params = KSFAParams(*(jnp.asarray(p, dt) for p in params))
    _check_frame_array(cfg, x, 1)
    x = jnp.asarray(x, dt)
    finite = jnp.all(jnp.isfinite(x))
    x = jnp.where(finite, x, state.x_prev)
    lam = params.forget
    has_prev = state.step > 0  # x_prev exists; the first frame only seeds the dictionary
    do_deriv = state.step > cfg.lag  # z_{t−k} exists and was itself counted
    ring = state.step % cfg.lag

    # --- novelty rule and dictionary policy
    kv = jnp.where(state.active, _kernel_row(cfg, params, state.atoms, x), 0.0)
    sx = _self_kernel(cfg, x)
    norm = jnp.sqrt(jnp.maximum(sx * state.atom_self, 1e-30))
    coh_all = jnp.where(state.active, kv / norm, -jnp.inf)
    coherence = jnp.where(state.num_active > 0, jnp.max(coh_all), 0.0)
    novel = (state.num_active == 0) | (coherence < params.admit)
    full = state.num_active >= cfg.capacity
    if cfg.full_policy == "replace_lru":
        lru = jnp.argmin(jnp.where(state.active, state.last_used,
                                    jnp.iinfo(jnp.int32).max)).astype(jnp.int32)
        admit = novel
        slot = jnp.where(full, lru, state.num_active).astype(jnp.int32)
        replace = novel & full
        refused = jnp.zeros((), bool)
    else:
        admit = novel & ~full
        slot = jnp.minimum(state.num_active, cfg.capacity - 1).astype(jnp.int32)
        replace = jnp.zeros((), bool)
        refused = novel & full
    admit = admit & finite
    replace = replace & finite

    # Replacement clears coordinate `slot` of every statistic (exact for U D, see _svd_clear_row).
    def clear(args):
        basis, sing, mean, dmean, dcov, proj = args
        basis, sing = _svd_clear_row(basis, sing, slot)
        return (basis, sing, mean.at[slot].set(0.0), dmean.at[slot].set(0.0),
                dcov.at[slot, :].set(0.0).at[:, slot].set(0.0), proj.at[slot].set(0.0))

    stats = (state.basis, state.sing, state.mean, state.dmean, state.dcov, state.proj)
    if cfg.full_policy == "replace_lru":
        stats = _where_branch(replace, clear, stats)
    basis, sing, mean, dmean, dcov, proj_prev = stats

    atoms = jnp.where(admit, state.atoms.at[slot].set(x), state.atoms)
    atom_self = jnp.where(admit, state.atom_self.at[slot].set(sx), state.atom_self)
    active = state.active | (admit & (jnp.arange(cfg.capacity, dtype=jnp.int32) == slot))
    num_active = state.num_active + (admit & ~full).astype(jnp.int32)
    k_prev = jnp.where(has_prev, _kernel_pair(cfg, params, state.x_prev, x), sx)
    # The admitted frame's own value κ(x, x) is an outlier (noise-free self-match; a fresh noisy view
    # of the same scene scores lower), so the frame sees its new atom as its predecessor does.
    z = jnp.where(admit, kv.at[slot].set(k_prev), kv)
    z_hist = jnp.where(admit, state.z_prev.at[:, slot].set(k_prev), state.z_prev)
    z_prev = z_hist[ring]
    # The new coordinate's past is taken as constant at the previous frame's value: its centred history
    # and its derivatives are then zero (U row, Ċ row/column, μ̇ entry = 0), so the data covariance and
    # the derivative covariance stay consistent. (A zero past instead would show a step that Ċ never
    # saw: a spurious perfectly "slow" direction that captures every slow feature.)
    mean = jnp.where(admit, mean.at[slot].set(k_prev), mean)
    dmean = jnp.where(admit, dmean.at[slot].set(0.0), dmean)
    dcov = jnp.where(admit, dcov.at[slot, :].set(0.0).at[:, slot].set(0.0), dcov)
    proj_prev = jnp.where(admit, proj_prev.at[slot].set(0.0), proj_prev)
    nearest = jnp.argmax(jnp.where(active, z / jnp.sqrt(jnp.maximum(sx * atom_self, 1e-30)),
                                   -jnp.inf)).astype(jnp.int32)
    last_used = state.last_used.at[nearest].set(state.step + 1)

    # --- δ_t with the previous features (Eq. (16) / Eq. (18)'s δ_{i−1}(z_t)), before the update
    zdot = z - z_prev
    wz = proj_prev.T @ zdot
    delta = jnp.where(do_deriv, jnp.sum(wz**2), 0.0)

    # --- Eq. (11) and Eqs. (12)–(14): mean and truncated SVD, with the mean-correction column
    n_a = lam * state.count
    sing = jnp.sqrt(lam) * sing
    col = jnp.sqrt(n_a / (n_a + 1.0)) * (z - mean)
    basis, sing = _svd_add_column(basis, sing, col, n_a > 0)
    mean = jnp.where(has_prev, (n_a * mean + z) / (n_a + 1.0), mean)
    count = jnp.where(has_prev, n_a + 1.0, state.count)
    basis, sing = _where_branch((state.step + 1) % _REORTH_EVERY == 0,
                                lambda a: _reorthonormalise(*a), (basis, sing))

    # --- Eq. (15): derivative mean and centred derivative scatter (one new sample ż_t)
    nd_a = lam * state.dcount
    dev = zdot - dmean
    w15 = jnp.where(do_deriv, nd_a / (nd_a + 1.0), 0.0)
    dcov = jnp.where(do_deriv, lam * dcov + w15 * jnp.outer(dev, dev), dcov)
    dmean = jnp.where(do_deriv, (nd_a * dmean + zdot) / (nd_a + 1.0), dmean)
    dcount = jnp.where(do_deriv, nd_a + 1.0, state.dcount)

    new = state._replace(
        atoms=atoms, atom_self=atom_self, active=active, num_active=num_active,
        last_used=last_used, step=state.step + 1, count=count, mean=mean, basis=basis, sing=sing,
        dcount=dcount, dmean=dmean, dcov=dcov, z_prev=z_hist.at[ring].set(z), x_prev=x,
        num_admitted=state.num_admitted + admit.astype(jnp.int32),
        num_replaced=state.num_replaced + replace.astype(jnp.int32),
        num_refused=state.num_refused + (refused & finite).astype(jnp.int32),
    )
    # --- eigen-decomposition for the next step's slow features, and Eq. (17)
    proj, h, sel = slow_features(cfg, params, new)
    mu = _mu_from_spectrum(new.dmean, proj, h)
    if cfg.delta_with == "current":
        delta = jnp.where(do_deriv, jnp.sum((proj.T @ zdot) ** 2), 0.0)
    zeta = jnp.where(state.mu > 0, delta / jnp.where(state.mu > 0, state.mu, 1.0), 0.0)
    new = new._replace(
        proj=proj, mu=mu,
        delta_sum=jnp.where(do_deriv, lam * state.delta_sum + delta, state.delta_sum),
        delta_num=jnp.where(do_deriv, lam * state.delta_num + 1.0, state.delta_num))

    mu_running = jnp.where(state.delta_num > 0,
                           state.delta_sum / jnp.maximum(state.delta_num, 1e-30), 0.0)
    info = KSFAInfo(delta=delta, mu=state.mu, mu_running=mu_running, zeta=zeta,
                    slowness=h[0], num_slow=jnp.sum(sel).astype(jnp.int32), coherence=coherence,
                    admitted=admit, replaced=replace, num_active=num_active, finite=finite,
                    valid=jnp.ones((), bool))
    # A non-finite frame: keep the old state, count it.
    new = jax.tree.map(lambda a, b: jnp.where(finite, a, b), new, state)
    new = new._replace(num_nonfinite=state.num_nonfinite + (~finite).astype(jnp.int32))
    info = info._replace(delta=jnp.where(finite, delta, 0.0), zeta=jnp.where(finite, zeta, 0.0))
    return new, info


def update_valid(cfg: KSFAConfig, params: KSFAParams, state: KSFAState, x: Array, valid: Array):
    """:func:`update` where ``valid``; otherwise (a padded frame) the state unchanged and every info
    field zero, ``info.valid`` False. The step of :func:`run`'s scan."""
    new, info = update(cfg, params, state, x)
    new = jax.tree.map(lambda a, b: jnp.where(valid, a, b), new, state)
    info = jax.tree.map(lambda a: jnp.where(valid, a, jnp.zeros_like(a)), info)
    return new, info._replace(valid=jnp.asarray(valid, bool))


def _check_frame_array(cfg: KSFAConfig, x, ndim: int) -> None:
    """Shapes and dtypes are static under ``jit`` and ``vmap``: a frame (``ndim`` 1) or a stream of them
    (2) that is not ``cfg``'s is an :class:`InputError` naming it, not an XLA broadcasting error."""
    shape, dtype = jnp.shape(x), jnp.result_type(x)
    want = "(m,)" if ndim == 1 else "(T, m)"
    if len(shape) != ndim or shape[-1] != cfg.input_dim:
        raise InputError(f"Inc-KSFA takes {'a frame' if ndim == 1 else 'frames'} of shape {want} with m = "
                         f"{cfg.input_dim} (frame_size {cfg.frame_size}), got {tuple(shape)}: "
                         "frames.preprocess(images, cfg.frame_size) makes them")
    if not jnp.issubdtype(dtype, jnp.floating):
        raise InputError(f"Inc-KSFA takes frames as intensities in [0, 1] (floats), got {dtype}: "
                         "frames.preprocess converts uint8 images")


def _run(cfg: KSFAConfig, params: KSFAParams, xs, valid, state=None):
    _check_frame_array(cfg, xs, 2)
    if jnp.shape(valid) != jnp.shape(xs)[:1]:
        raise InputError(f"valid must have shape {tuple(jnp.shape(xs)[:1])} (one flag a frame), "
                         f"got {tuple(jnp.shape(valid))}")
    if state is None:
        state = init(cfg, params)

    def step(st, inp):
        return update_valid(cfg, params, st, *inp)

    return jax.lax.scan(step, state, (jnp.asarray(xs, _dtype(cfg)), jnp.asarray(valid, bool)))


@functools.partial(jax.jit, static_argnames="cfg")
def run(cfg: KSFAConfig, params: KSFAParams, xs: Array, valid: Array,
        state: KSFAState | None = None):
    """Inc-KSFA over one (padded) episode with ``lax.scan``; padded steps (``valid`` False) are no-ops.

    Returns ``(final_state, info)`` with every info field of shape ``(T,)``. Vmap over episodes and
    over params with ``jax.vmap(functools.partial(run, cfg))``.
    """
    return _run(cfg, params, xs, valid, state)


#: Frames per compiled call of :func:`run_chunked`.
RUN_CHUNK = 256


def run_chunked(cfg: KSFAConfig, params: KSFAParams, xs: np.ndarray, state: KSFAState | None = None,
                chunk: int = RUN_CHUNK, on_chunk=None) -> tuple[KSFAState, np.ndarray]:
    """:func:`run` over one whole stream ``xs`` ``(T, m)`` from the host, in chunks of ``chunk`` frames:
    the state carried from chunk to chunk and the last chunk padded with invalid frames, so a stream of
    any length runs one compiled program (a new length compiles nothing). Returns the final state and ζ
    ``(T,)`` as NumPy; ``on_chunk(n)``, where given, is called after each chunk with its n real frames (a
    progress bar)."""
    xs = np.asarray(xs, np.float32)
    state = init(cfg, params) if state is None else state
    zetas = []
    for i in range(0, len(xs), chunk):
        part = xs[i:i + chunk]
        n = len(part)
        padded = np.concatenate([part, np.zeros((chunk - n, xs.shape[1]), np.float32)])
        state, info = run(cfg, params, jnp.asarray(padded), jnp.asarray(np.arange(chunk) < n), state)
        zetas.append(np.asarray(info.zeta)[:n])
        if on_chunk is not None:
            on_chunk(n)
    return state, (np.concatenate(zetas) if zetas else np.zeros(0, np.float32))


def check_frames(cfg: KSFAConfig, xs: np.ndarray) -> None:
    """Raise InputError if ``xs`` is not ``(T, m)`` of finite values for this config."""
    xs = np.asarray(xs)
    if xs.ndim != 2 or xs.shape[1] != cfg.input_dim:
        raise InputError(f"frames must have shape (T, {cfg.input_dim}) for frame_size "
                         f"{cfg.frame_size}, got {xs.shape}")
    bad = ~np.isfinite(xs).all(axis=1)
    if bad.any():
        raise InputError(f"{int(bad.sum())} frames contain NaN/inf (first: frame {int(np.argmax(bad))})")
