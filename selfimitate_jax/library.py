"""The action library: a fixed-capacity bank of TGAR-HMMs, one per learned action (DESIGN.md).

Each segment of joint angles (from Inc-KSFA, or ground truth) is, in order:

1. scored against every learned model: the per-frame log-likelihood ``log P(O | λ_m) / T``;
2. given to the best model if its score clears the threshold, else it founds a new model in the next
   free slot (a full bank: the segment is not learned and ``num_model_overflow`` counts it);
3. learned by that model's TGARM (eqs. (19)–(24)), which grows the HMM's states and edges (§4.3);
4. used for one Baum–Welch step of ``π`` and ``A`` (eqs. (25)–(26)) blended into the model with weight
   ``1 / N_p`` (eqs. (27)–(28)), over the sequences that had each entry (``LibraryConfig.blend``: an
   entry this sequence added counts 0 for the earlier ones; ``π0`` / ``a0`` only start the
   Baum–Welch step).

The threshold. A per-frame log-likelihood has the scale of the Gaussians, so it is stated relative to
``(ρ, γ)``: a segment is "explained" when its frames are on average at least as likely as a point on
the vigilance boundary of a fresh node (``Γ = γ·I``, ``exp(−½d²) = ρ``)::

    threshold = −(D/2)·log(2πγ) + log ρ + loglik_margin          (nats per frame)

``loglik_margin`` (default 0) moves it. Ground-truth labels are never used here; :func:`purity` and
:func:`adjusted_rand_index` score the assignments afterwards.

Everything in :func:`learn_segments` is one ``lax.scan`` over segments, so ``jax.vmap`` over a batch of
:class:`LibraryParams` runs a whole (ρ, γ, …) grid as one program.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from selfimitate_jax import hmm as hmm_lib
from selfimitate_jax._batch import broadcast_together, check_params
from selfimitate_jax._batch import max_in_batch as _max_in_batch
from selfimitate_jax import tgarm
from selfimitate_jax.errors import InputError, check_whole
from selfimitate_jax.io import check_file, read_npz

__all__ = [
    "LibraryConfig", "LibraryParams", "LibraryState", "LibraryInfo", "make_params", "init",
    "threshold", "model_hmm", "learn_segments", "score_segments", "segment_mse", "mse", "segment_node_mse",
    "node_mse", "compression_ratio",
    "purity", "adjusted_rand_index", "save_library", "load_library", "segments_from_bounds",
    "FORMAT", "FORMAT_VERSION", "BLENDS", "default_config", "default_params", "LibrarySummary", "summarize",
    "summary_row", "grow",
]

FORMAT = "selfimitate-jax action library"
FORMAT_VERSION = 1
#: How eqs. (27)–(28) treat the entries a new sequence adds (``LibraryConfig.blend``).
BLENDS = ("seen", "prior")


@dataclasses.dataclass(frozen=True)
class LibraryConfig:
    """Static settings: ``num_models`` model slots, each a TGARM of ``tgarm.capacity`` nodes, and how
    eqs. (27)–(28) treat the entries a sequence adds (``blend``, one of :data:`BLENDS`):

    - ``"seen"`` (default): a running average over the sequences that had each entry — a new state's
      ``π`` and a new edge count 0 for the earlier sequences, a new state's row is its first estimate
      (:func:`selfimitate_jax.hmm.blend_seen`);
    - ``"prior"``: the grown model, ``π0`` / ``a0`` on new entries, stands for the earlier sequences
      (:func:`selfimitate_jax.hmm.blend`; the release before). A branch a later demonstration took for
      one frame then keeps most of ``a0``, and the chain a model plays can take it and stop.
    """

    num_models: int = 48
    tgarm: tgarm.TGARMConfig = tgarm.TGARMConfig()
    blend: str = "seen"

    def __post_init__(self):
        check_whole("library ", num_models=self.num_models)
        if int(self.num_models) < 1:
            raise InputError(f"library num_models must be >= 1, got {self.num_models}")
        if self.blend not in BLENDS:
            raise InputError(f"unknown library blend {self.blend!r}; valid: {', '.join(BLENDS)}")


class LibraryParams(NamedTuple):
    """Traced, sweepable parameters (every field an array; a grid is a common leading axis)."""

    rho: Array            # () f32: TGARM vigilance ρ̄ (eq. 21)
    gamma: Array          # () f32: TGARM initial covariance γ (rad²)
    pi0: Array            # () f32: π0 for new states (§4.3)
    a0: Array             # () f32: a0 for new self-loops and edges (§4.3)
    loglik_margin: Array  # () f32: added to the (ρ, γ) threshold, nats per frame


def make_params(rho=0.85, gamma=0.01, pi0=1.0, a0=1.0, loglik_margin=0.0) -> LibraryParams:
    """``LibraryParams`` of float32 arrays broadcast to one common shape; a value out of range (a NaN or
    inf, ρ outside (0, 1), γ, π0 or a0 ≤ 0) is an :class:`InputError` naming it."""
    check_params((*tgarm.vigilance_checks(rho, gamma),
                  ("pi0", pi0, lambda a: a > 0, "a finite number > 0 (a new state's π before normalising)"),
                  ("a0", a0, lambda a: a > 0, "a finite number > 0 (a new transition's weight before normalising)"),
                  ("loglik_margin", loglik_margin, np.isfinite, "a finite number of nats per frame")))
    return LibraryParams(*broadcast_together([jnp.asarray(v, jnp.float32) for v in (rho, gamma, pi0, a0,
                                                                                     loglik_margin)]))


class LibraryState(NamedTuple):
    tgarm: tgarm.TGARMState   # every field with a leading (num_models,) axis
    log_pi: Array             # (num_models, capacity) f32
    log_A: Array              # (num_models, capacity, capacity) f32
    model_active: Array       # (num_models,) bool
    num_models: Array         # () int32
    num_seen: Array           # (num_models,) int32: N_p of eqs. (27)–(28)
    num_samples: Array        # (num_models,) int32: frames learned
    num_model_overflow: Array  # () int32: segments not learned, bank full
    visits: Array             # (num_models, capacity) int32: learned segments in which each node won a frame


class LibraryInfo(NamedTuple):
    """Per segment (stacked by :func:`learn_segments`)."""

    model: Array        # () int32: the model that learned the segment; −1 if none
    founded: Array      # () bool: the segment founded a new model
    best_score: Array   # () f32: best per-frame log-likelihood over existing models (−inf if none)
    scores: Array       # (num_models,) f32: per-frame log-likelihood under each model before learning
    overflow: Array     # () bool: the bank was full and no model explained the segment
    new_nodes: Array    # () int32: nodes the segment added to its model
    node_overflow: Array  # () int32: frames its model's TGARM could not learn (node buffer full)
    winners: Array      # (L,) int32: the node of that model that learned each frame (−1: not learned / padding)
    nonfinite: Array    # () int32: frames of the segment with a NaN or inf, left out of its scores and learning


def init(cfg: LibraryConfig, params: LibraryParams | None = None) -> LibraryState:
    del params
    m, c = cfg.num_models, cfg.tgarm.capacity
    one = tgarm.init(cfg.tgarm)
    return LibraryState(
        tgarm=jax.tree.map(lambda a: jnp.broadcast_to(a, (m,) + a.shape), one),
        log_pi=jnp.full((m, c), -jnp.inf, jnp.float32),
        log_A=jnp.full((m, c, c), -jnp.inf, jnp.float32),
        model_active=jnp.zeros((m,), bool),
        num_models=jnp.zeros((), jnp.int32),
        num_seen=jnp.zeros((m,), jnp.int32),
        num_samples=jnp.zeros((m,), jnp.int32),
        num_model_overflow=jnp.zeros((), jnp.int32),
        visits=jnp.zeros((m, c), jnp.int32),
    )


def grow(cfg: LibraryConfig, state: LibraryState, num_models: int | None = None,
         capacity: int | None = None) -> tuple[LibraryConfig, LibraryState]:
    """A learned library in a bigger bank (``num_models`` slots) or with room for more nodes a model
    (``capacity``): ``(cfg, state)`` of the new sizes, its learned entries where they were, the new
    slots as an empty library's. Learning goes on as if the library had had these sizes from the start,
    for what it learned without overflow (frames and segments a full buffer lost are not brought back).

    Raises:
      InputError: a size smaller than the library's (what it learned would not fit).
    """
    num_models = cfg.num_models if num_models is None else int(num_models)
    capacity = cfg.tgarm.capacity if capacity is None else int(capacity)
    if num_models < cfg.num_models or capacity < cfg.tgarm.capacity:
        raise InputError(f"a library of {cfg.num_models} models × {cfg.tgarm.capacity} nodes cannot shrink to "
                         f"{num_models} × {capacity}")
    new_cfg = dataclasses.replace(cfg, num_models=num_models,
                                  tgarm=dataclasses.replace(cfg.tgarm, capacity=capacity))

    def put(empty, learned):
        return empty.at[tuple(slice(0, n) for n in jnp.shape(learned))].set(learned)

    return new_cfg, jax.tree.map(put, init(new_cfg), state)


def threshold(cfg: LibraryConfig, params: LibraryParams) -> Array:
    """Per-frame log-likelihood a segment needs to join a model (see the module docstring)."""
    d = cfg.tgarm.dim
    return (-0.5 * d * jnp.log(2.0 * math.pi * params.gamma) + jnp.log(params.rho)
            + params.loglik_margin)


def model_hmm(state: LibraryState, m) -> hmm_lib.HMM:
    """The TGAR-HMM of model slot ``m``."""
    t = jax.tree.map(lambda a: a[m], state.tgarm)
    return hmm_lib.HMM(state.log_pi[m], state.log_A[m], t.means, t.covs, t.active, t.whiten, t.log_dets)


def _all_hmms(state: LibraryState) -> hmm_lib.HMM:
    t = state.tgarm
    return hmm_lib.HMM(state.log_pi, state.log_A, t.means, t.covs, t.active, t.whiten, t.log_dets)


def _tparams(params: LibraryParams) -> tgarm.TGARMParams:
    return tgarm.TGARMParams(params.rho, params.gamma)


def _finite_frames(segs: Array, seg_valid: Array) -> tuple[Array, Array, Array]:
    """Segments with their non-finite frames left out: ``(segs, seg_valid, nonfinite)``, those frames
    zeroed and no longer valid, and how many valid frames each segment lost. One NaN frame would make
    every score of its segment NaN and poison the node it reached."""
    finite = jnp.all(jnp.isfinite(segs), axis=-1)
    seg_valid = jnp.asarray(seg_valid, bool)
    nonfinite = jnp.sum((seg_valid & ~finite).astype(jnp.int32), axis=-1)
    return jnp.where(finite[..., None], segs, 0.0), seg_valid & finite, nonfinite


def score_segments(state: LibraryState, segs: Array, seg_valid: Array) -> Array:
    """``(S, num_models)`` per-frame log-likelihoods over each segment's finite frames; −inf for empty
    model slots."""
    hmms = _all_hmms(state)
    segs, seg_valid, _ = _finite_frames(segs, seg_valid)

    def one(x, v):
        ll = hmm_lib.log_likelihood_per_model(hmms, x, v, num_models=state.num_models)
        n = jnp.maximum(jnp.sum(v.astype(jnp.float32)), 1.0)
        return jnp.where(state.model_active, ll / n, -jnp.inf)

    return jax.lax.map(lambda a: one(*a), (segs, seg_valid))


def _length_buckets(length: int) -> tuple[int, ...]:
    """The static lengths a padded segment is cut to before its per-frame scans: ``L``, then about a
    quarter of the previous one (a multiple of 16, at least 32) while that is above 128 — e.g.
    (64, 208, 784) for 784 (a few long segments then do not make every segment's scans 784 steps
    long; on a GPU each scan step is a device round trip). A handful, since each is compiled."""
    out = [int(length)]
    while out[-1] > 128:
        out.append(max(32, -(-(out[-1] // 4) // 16) * 16))
    return tuple(sorted(set(out)))


def _by_length(valid: Array, buckets: tuple[int, ...], branch, *args):
    """``branch(n)(*args)`` for the shortest bucket ``n`` that holds every valid frame of ``valid`` (L,)
    — over the whole batch under ``vmap`` (:func:`selfimitate_jax._batch.max_in_batch`), so one branch
    runs. Every stage skips padded steps, so cutting trailing padding does not change a result."""
    if len(buckets) == 1:
        return branch(buckets[0])(*args)
    last = jnp.max(jnp.where(valid, jnp.arange(1, valid.shape[0] + 1, dtype=jnp.int32), 0))
    idx = jnp.searchsorted(jnp.asarray(buckets, jnp.int32), _max_in_batch(last)).astype(jnp.int32)
    return jax.lax.switch(jnp.minimum(idx, len(buckets) - 1), [branch(n) for n in buckets], *args)


def learn_segments(
    cfg: LibraryConfig,
    params: LibraryParams,
    segs: Array,
    seg_valid: Array,
    seg_mask: Array | None = None,
    state: LibraryState | None = None,
) -> tuple[LibraryState, LibraryInfo]:
    """Learn segments one after the other (a ``lax.scan``).

    Args:
        segs: (S, L, D) joint angles of each segment, padded to a common length L.
        seg_valid: (S, L) bool, the real frames of each segment.
        seg_mask: (S,) bool, which segments exist (padding segments are skipped); default all.
        state: a library to continue; default an empty one.

    Frames with a NaN or inf are left out of scoring and learning and counted (``info.nonfinite``).
    """
    shape = tuple(jnp.shape(segs))
    if len(shape) != 3 or shape[-1] != cfg.tgarm.dim:
        raise InputError(f"segments must have shape (S, L, {cfg.tgarm.dim}) for this library "
                         f"(dim {cfg.tgarm.dim}), got {shape}")
    if tuple(jnp.shape(seg_valid)) != shape[:2]:
        raise InputError(f"seg_valid must have shape {shape[:2]} (a flag per frame), got "
                         f"{tuple(jnp.shape(seg_valid))}")
    if seg_mask is not None and tuple(jnp.shape(seg_mask)) != shape[:1]:
        raise InputError(f"seg_mask must have shape {shape[:1]}, got {tuple(jnp.shape(seg_mask))}")
    if state is None:
        state = init(cfg, params)
    if seg_mask is None:
        seg_mask = jnp.ones(segs.shape[:1], bool)
    segs, seg_valid, nonfinite = _finite_frames(jnp.asarray(segs, jnp.float32), seg_valid)
    tcfg = cfg.tgarm
    thr = threshold(cfg, params)
    empty = tgarm.init(tcfg)

    seg_len = segs.shape[1]
    buckets = _length_buckets(seg_len)

    def step(lib: LibraryState, inp):
        x, v, use = inp
        return _by_length(v, buckets, lambda n: lambda lib, x, v, use: learn_one(lib, x[:n], v[:n], use),
                          lib, x, v, use)

    def learn_one(lib: LibraryState, x, v, use):
        v = v.astype(bool)
        nframes = jnp.sum(v.astype(jnp.int32))
        use = use & (nframes > 0)
        ll = hmm_lib.log_likelihood_per_model(_all_hmms(lib), x, v, num_models=lib.num_models)
        scores = jnp.where(lib.model_active, ll / jnp.maximum(nframes, 1).astype(jnp.float32),
                           -jnp.inf)
        best = jnp.argmax(scores).astype(jnp.int32)
        best_score = scores[best]
        explained = best_score >= thr
        full = lib.num_models >= cfg.num_models
        found = ~explained & ~full
        learn = use & (explained | found)
        overflow = use & ~explained & full
        m = jnp.where(found, lib.num_models, best)

        old_t = jax.tree.map(lambda a, e: jnp.where(found, e, a[m]), lib.tgarm, empty)
        old_h = hmm_lib.HMM(jnp.where(found, -jnp.inf, lib.log_pi[m]),
                            jnp.where(found, -jnp.inf, lib.log_A[m]),
                            old_t.means, old_t.covs, old_t.active, old_t.whiten, old_t.log_dets)
        old_allowed = hmm_lib.structure_mask(old_t.active, old_t.edges)
        new_t, t_info = tgarm.run(tcfg, _tparams(params), x, v, old_t)
        grown = hmm_lib.grow(old_h, old_allowed, new_t, params.pi0, params.a0)
        est = hmm_lib.baum_welch_step(grown, x, v)
        n_p = jnp.where(found, 0, lib.num_seen[m]) + 1
        if cfg.blend == "seen":
            blended = hmm_lib.blend_seen(old_h, old_allowed, est, n_p)
        else:
            blended = hmm_lib.blend(grown, est, n_p)

        def put(buf, val):
            return buf.at[m].set(jnp.where(learn, val, buf[m]))

        new_lib = LibraryState(
            tgarm=jax.tree.map(put, lib.tgarm, new_t),
            log_pi=put(lib.log_pi, blended.log_pi),
            log_A=put(lib.log_A, blended.log_A),
            model_active=put(lib.model_active, jnp.ones((), bool)),
            num_models=lib.num_models + (learn & found).astype(jnp.int32),
            num_seen=put(lib.num_seen, n_p),
            num_samples=put(lib.num_samples, jnp.where(found, 0, lib.num_samples[m]) + nframes),
            num_model_overflow=lib.num_model_overflow + overflow.astype(jnp.int32),
            visits=put(lib.visits, jnp.where(found, 0, lib.visits[m])
                       + jnp.zeros((tcfg.capacity,), jnp.int32).at[
                           jnp.where(t_info.winner >= 0, t_info.winner, tcfg.capacity)].max(1, mode="drop")),
        )
        info = LibraryInfo(
            model=jnp.where(learn, m, -1).astype(jnp.int32),
            founded=learn & found,
            best_score=best_score,
            scores=scores,
            overflow=overflow,
            new_nodes=jnp.where(learn, new_t.num_active - old_t.num_active, 0).astype(jnp.int32),
            node_overflow=jnp.where(learn, new_t.num_overflow - old_t.num_overflow, 0).astype(jnp.int32),
            winners=jnp.full((seg_len,), -1, jnp.int32).at[: x.shape[0]].set(
                jnp.where(learn, t_info.winner, -1).astype(jnp.int32)),
            nonfinite=jnp.zeros((), jnp.int32),  # counted over the whole segment below
        )
        return new_lib, info

    state, info = jax.lax.scan(step, state, (segs, seg_valid, seg_mask.astype(bool)))
    return state, info._replace(nonfinite=jnp.where(seg_mask.astype(bool), nonfinite, 0))


def segment_mse(state: LibraryState, segs: Array, seg_valid: Array, models: Array) -> Array:
    """(S,) DESIGN.md MSE of each segment along its Viterbi path through model ``models[s]``
    (NaN where ``models[s] < 0``)."""

    buckets = _length_buckets(segs.shape[1])

    def one(x, v, m):
        h = model_hmm(state, jnp.maximum(m, 0))
        err = _by_length(v, buckets, lambda n: lambda x, v: hmm_lib.viterbi_mse(h, x[:n], v[:n]), x, v)
        return jnp.where(m >= 0, err, jnp.nan)

    return jax.lax.map(lambda a: one(*a), (segs, seg_valid, models))


def mse(state: LibraryState, segs: Array, seg_valid: Array, models: Array) -> Array:
    """DESIGN.md MSE over all learned segments (frame-weighted mean of :func:`segment_mse`)."""
    return _frame_weighted(segment_mse(state, segs, seg_valid, models), seg_valid, models)


def segment_node_mse(state: LibraryState, segs: Array, seg_valid: Array, models: Array,
                     winners: Array) -> Array:
    """(S,) the map MSE of each segment: mean over its learned frames and the dimensions of
    ``(O_t − M_w(t))²``, ``M_w(t)`` the (final) mean of the node ``winners[s, t]`` of model ``models[s]``
    that learned ``O_t`` (:attr:`LibraryInfo.winners`); NaN where ``models[s] < 0`` or no frame was
    learned.

    This is the error of the learned *map* — the paper's Fig. 10 text: "the mean square error among the
    observed and learned values decreases by adding more number of nodes to the network" — free of the
    HMM's decoding. Frames a full node buffer could not learn have no node: they are left out here and
    counted in the summary's ``node_overflow``/``frames_not_learned`` instead.
    """

    def one(x, v, m, w):
        means = state.tgarm.means[jnp.maximum(m, 0)]                           # (K, D)
        ok = v & (w >= 0) & (m >= 0)
        err = jnp.sum((x - means[jnp.maximum(w, 0)]) ** 2, axis=-1)
        n = jnp.sum(ok.astype(jnp.float32))
        return jnp.where(n > 0, jnp.sum(jnp.where(ok, err, 0.0)) / jnp.maximum(n, 1.0) / x.shape[-1], jnp.nan)

    return jax.vmap(one)(segs.astype(jnp.float32), seg_valid.astype(bool), models, winners)


def _frame_weighted(per: Array, seg_valid: Array, models: Array) -> Array:
    w = jnp.where(models >= 0, jnp.sum(seg_valid.astype(jnp.float32), axis=1), 0.0)
    return jnp.sum(jnp.where(models >= 0, per, 0.0) * w) / jnp.maximum(jnp.sum(w), 1.0)


def node_mse(state: LibraryState, segs: Array, seg_valid: Array, models: Array, winners: Array) -> Array:
    """The map MSE over all learned frames (each weighted once: :func:`segment_node_mse` weighted by
    the learned frames of each segment)."""
    per = segment_node_mse(state, segs, seg_valid, models, winners)
    w = jnp.sum((seg_valid.astype(bool) & (winners >= 0) & (models[:, None] >= 0)).astype(jnp.float32), axis=1)
    return jnp.sum(jnp.where(w > 0, per, 0.0) * w) / jnp.maximum(jnp.sum(w), 1.0)


def compression_ratio(state: LibraryState, num_samples=None) -> Array:
    """Eq. (29): samples / nodes, over the whole library (``num_samples`` default: frames learned)."""
    nodes = jnp.sum(jnp.where(state.model_active, state.tgarm.num_active, 0))
    if num_samples is None:
        num_samples = jnp.sum(state.num_samples)
    return jnp.asarray(num_samples, jnp.float32) / jnp.maximum(nodes, 1).astype(jnp.float32)


def segments_from_bounds(joints: np.ndarray, bounds, length: int | None = None):
    """Pad inclusive ``[(start, end), ...]`` frame ranges of ``joints`` (T, D) into
    ``(segs (S, L, D) f32, seg_valid (S, L) bool)``; ``length`` default the longest segment."""
    joints = np.asarray(joints, np.float32)
    bounds = [(int(s), int(e)) for s, e in bounds]
    for s, e in bounds:
        if not (0 <= s <= e < joints.shape[0]):
            raise InputError(f"segment [{s}, {e}] is outside the episode's frames 0..{joints.shape[0] - 1}")
    longest = max((e - s + 1 for s, e in bounds), default=1)
    length = longest if length is None else int(length)
    if length < longest:
        raise InputError(f"segment length {length} is shorter than the longest segment ({longest})")
    segs = np.zeros((len(bounds), length, joints.shape[1]), np.float32)
    valid = np.zeros((len(bounds), length), bool)
    for i, (s, e) in enumerate(bounds):
        segs[i, : e - s + 1] = joints[s : e + 1]
        valid[i, : e - s + 1] = True
    return segs, valid


def state_nbytes(cfg: LibraryConfig) -> int:
    """Bytes of a library's state under ``cfg`` (shapes only: nothing is allocated). It grows as
    ``num_models × capacity²`` (the transitions and edges) and ``num_models × capacity × dim²`` (the
    covariances): 48 × 64 nodes over 20 joints is 11 MB, 48 × 5 000 is 6.8 GB."""
    state = jax.eval_shape(lambda: init(cfg))
    return int(sum(math.prod(leaf.shape) * leaf.dtype.itemsize for leaf in jax.tree.leaves(state)))


#: Learning holds a library's state a few times over (the scan's carry, the updated model, its
#: Baum–Welch step): libraries whose states alone take more than this share of the memory are refused.
MEMORY_SHARE = 1 / 3


def check_memory(cfg: LibraryConfig, memory: int | None, where: str, hint: str, copies: int = 1) -> None:
    """Raise :class:`InputError` naming the size when ``copies`` libraries of ``cfg`` (a vmapped grid's
    points on one device) would take more than :data:`MEMORY_SHARE` of ``memory`` bytes (``where``: whose
    memory, for the message; None: not known, nothing is refused)."""
    need = copies * state_nbytes(cfg)
    if memory is not None and need > MEMORY_SHARE * memory:
        what = f"{copies} libraries" if copies > 1 else "a library"
        raise InputError(f"{what} of {cfg.num_models} models × {cfg.tgarm.capacity} nodes over {cfg.tgarm.dim} "
                         f"channels hold{'' if copies > 1 else 's'} {_size(need)}, and learning needs a few "
                         f"times that: more than {where} {_size(memory)} of memory; {hint}")


def _size(nbytes: float) -> str:
    return f"{nbytes / 1e9:,.1f} GB" if nbytes >= 1e9 else f"{nbytes / 1e6:,.1f} MB"


def default_config(dim: int = 20, num_models: int = 48, capacity: int = 64,
                   cov_floor: float = 1e-4) -> LibraryConfig:
    """The library the CLI and the sweep use: 48 model slots of 64 nodes over 20 joint angles."""
    return LibraryConfig(int(num_models), tgarm.TGARMConfig(int(capacity), int(dim), float(cov_floor)))


def default_params(cfg: LibraryConfig | None = None) -> LibraryParams:
    """ρ = 0.85 (the seed's), γ = 0.01 rad², π0 = a0 = 1, margin 0."""
    del cfg
    return make_params()


class LibrarySummary(NamedTuple):
    """Pure-JAX summary of one learned library (vmappable; :func:`summary_row` turns it into a row)."""

    num_nodes: Array           # () int32: active nodes over all models
    num_models: Array          # () int32
    num_samples: Array         # () int32: frames learned
    mse: Array                 # () f32: DESIGN.md MSE (Viterbi path), frame-weighted over the learned segments
    mse_nodes: Array           # () f32: map MSE (each learned frame to the node that learned it)
    frames_not_learned: Array  # () int32: frames lost to a full node buffer or a full bank
    node_overflow: Array       # () int32: frames lost to full node buffers
    model_overflow: Array      # () int32: segments lost to a full bank
    models: Array              # (S,) int32: model of each segment (−1 not learned / padding)
    seg_mask: Array            # (S,) bool


def summarize(cfg: LibraryConfig, params: LibraryParams, state: LibraryState, info: LibraryInfo,
              segs: Array, seg_valid: Array, seg_mask: Array | None = None) -> LibrarySummary:
    """Compression, MSE and overflow of a library after :func:`learn_segments` on ``segs``."""
    del cfg, params
    if seg_mask is None:
        seg_mask = jnp.ones(segs.shape[:1], bool)
    seg_mask = seg_mask.astype(bool)
    models = jnp.where(seg_mask, info.model, -1)
    frames = jnp.sum(seg_valid.astype(jnp.int32), axis=1)
    err = mse(state, segs, seg_valid, models)
    node_overflow = jnp.sum(jnp.where(seg_mask, info.node_overflow, 0))
    lost_segments = jnp.sum(jnp.where(seg_mask & info.overflow, frames, 0))
    return LibrarySummary(
        num_nodes=jnp.sum(jnp.where(state.model_active, state.tgarm.num_active, 0)).astype(jnp.int32),
        num_models=state.num_models,
        num_samples=jnp.sum(state.num_samples).astype(jnp.int32),
        mse=err,
        mse_nodes=node_mse(state, segs, seg_valid, models, jnp.where(seg_mask[:, None], info.winners, -1)),
        frames_not_learned=(node_overflow + lost_segments).astype(jnp.int32),
        node_overflow=node_overflow.astype(jnp.int32),
        model_overflow=state.num_model_overflow,
        models=models,
        seg_mask=seg_mask,
    )


def summary_row(summary: LibrarySummary, labels=None) -> dict:
    """One unbatched summary as a flat dict (NumPy scalars); ``labels`` (one per real segment, in
    order) add purity and the adjusted Rand index of the assignments."""
    s = jax.tree.map(np.asarray, summary)
    row = {
        "num_nodes": int(s.num_nodes), "num_models": int(s.num_models),
        "num_samples_learned": int(s.num_samples), "mse": float(s.mse),
        "mse_nodes": float(s.mse_nodes),
        "overflow": int(s.frames_not_learned), "node_overflow": int(s.node_overflow),
        "model_overflow": int(s.model_overflow),
    }
    if labels is not None:
        pred = s.models[s.seg_mask]
        labels = list(labels)
        if len(labels) != len(pred):
            raise InputError(f"{len(labels)} labels for {len(pred)} segments")
        row["purity"] = purity(pred, np.asarray(labels, dtype=object).astype(str))
        row["adjusted_rand"] = adjusted_rand_index(pred, np.asarray(labels, dtype=object).astype(str))
    return row


# ----------------------------------------------------------------------------- evaluation (NumPy)


def _contingency(pred, true) -> np.ndarray:
    pred = np.asarray(pred)
    true = np.asarray(true)
    if pred.shape != true.shape or pred.ndim != 1:
        raise InputError(f"labels must be two 1-D arrays of one length, got {pred.shape} and {true.shape}")
    _, p = np.unique(pred, return_inverse=True)
    _, t = np.unique(true, return_inverse=True)
    table = np.zeros((p.max(initial=-1) + 1, t.max(initial=-1) + 1), np.int64)
    np.add.at(table, (p, t), 1)
    return table


def purity(pred, true) -> float:
    """Fraction of segments whose model's majority label is their own label."""
    table = _contingency(pred, true)
    n = table.sum()
    return float(table.max(axis=1).sum() / n) if n else float("nan")


def adjusted_rand_index(pred, true) -> float:
    """Hubert–Arabie adjusted Rand index of two labellings."""
    table = _contingency(pred, true)
    n = int(table.sum())
    if n < 2:
        return 1.0

    def comb2(x):
        x = np.asarray(x, np.float64)
        return x * (x - 1) / 2

    index = comb2(table).sum()
    a = comb2(table.sum(axis=1)).sum()
    b = comb2(table.sum(axis=0)).sum()
    expected = a * b / comb2(n)
    top = 0.5 * (a + b)
    if top == expected:
        return 1.0
    return float((index - expected) / (top - expected))


# ----------------------------------------------------------------------------- files


_STATE_FIELDS = ("log_pi", "log_A", "model_active", "num_models", "num_seen", "num_samples",
                 "num_model_overflow", "visits")


def save_library(path, state: LibraryState, cfg: LibraryConfig, params: LibraryParams) -> Path:
    """Write one library (single, unbatched) to ``path`` as an ``.npz`` (atomic)."""
    from selfimitate_jax.io import atomic_path

    arrays = {
        "format": np.array(FORMAT),
        "format_version": np.array(FORMAT_VERSION, np.int64),
        "cfg_num_models": np.array(cfg.num_models, np.int64),
        "cfg_capacity": np.array(cfg.tgarm.capacity, np.int64),
        "cfg_dim": np.array(cfg.tgarm.dim, np.int64),
        "cfg_cov_floor": np.array(cfg.tgarm.cov_floor, np.float64),
        "cfg_blend": np.array(cfg.blend),
    }
    for name, val in params._asdict().items():
        arrays[f"params_{name}"] = np.asarray(val)
    for name in _STATE_FIELDS:
        arrays[f"state_{name}"] = np.asarray(getattr(state, name))
    for name, val in state.tgarm._asdict().items():
        arrays[f"tgarm_{name}"] = np.asarray(val)
    if arrays["state_log_pi"].ndim != 2:
        raise InputError("save_library takes one library, not a batch: index the sweep point first")
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
    return path


def load_library(path) -> tuple[LibraryState, LibraryConfig, LibraryParams]:
    """Read a file written by :func:`save_library`; a missing, corrupt or foreign file is an
    :class:`InputError` naming it."""
    path = check_file(path, "library file")
    data, _ = read_npz(path, what="an action library file")
    if "format" not in data or str(data["format"]) != FORMAT:
        raise InputError(f"{path} is not a selfimitate-jax action library (no '{FORMAT}' header)")
    version = int(data.get("format_version", -1))
    if version != FORMAT_VERSION:
        raise InputError(f"{path} has library format version {version}; this build reads {FORMAT_VERSION}")
    try:
        # A file without cfg_blend was learned by the release before, with the "prior" blend; it
        # goes on learning the way it was made.
        blend = str(data["cfg_blend"]) if "cfg_blend" in data else "prior"
        try:
            cfg = LibraryConfig(int(data["cfg_num_models"]), tgarm.TGARMConfig(
                int(data["cfg_capacity"]), int(data["cfg_dim"]), float(data["cfg_cov_floor"])), blend)
        except InputError as err:  # the config's own checks, naming the file
            raise InputError(f"{path}: {err}") from None
        params = LibraryParams(*(jnp.asarray(data[f"params_{n}"], jnp.float32)
                                 for n in LibraryParams._fields))
        t = tgarm.TGARMState(*(jnp.asarray(data[f"tgarm_{n}"]) for n in tgarm.TGARMState._fields))
        if "state_visits" not in data:  # written before visits were kept: every node counted as
            # visited by every segment its model learned (the occupancy those files were made with)
            data["state_visits"] = np.where(data["tgarm_counts"] > 0, data["state_num_seen"][:, None],
                                            0).astype(np.int32)
        rest = {n: jnp.asarray(data[f"state_{n}"]) for n in _STATE_FIELDS}
    except KeyError as err:
        raise InputError(f"{path} is missing the array {err.args[0]!r}: a damaged library file") from None
    state = LibraryState(tgarm=t, **rest)
    expect = jax.eval_shape(lambda: init(cfg))
    for name, got, want in zip(_flat_names(), jax.tree.leaves(state), jax.tree.leaves(expect)):
        if got.shape != want.shape or got.dtype != want.dtype:
            raise InputError(f"{path}: array {name} has shape {got.shape} {got.dtype}, "
                             f"expected {want.shape} {want.dtype}")
    return state, cfg, params


def _flat_names() -> list[str]:
    return [f"tgarm_{n}" for n in tgarm.TGARMState._fields] + [f"state_{n}" for n in _STATE_FIELDS]
