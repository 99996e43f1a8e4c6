"""Plain NumPy action library: the sequential oracle of :func:`selfimitate_jax.library.learn_segments`.

Straight from the rules in :mod:`selfimitate_jax.library` (DESIGN.md, "Action library"), one segment
at a time, with the NumPy TGARM (:mod:`selfimitate_jax.reference.tgarm`) and the NumPy HMM algorithms
(:mod:`selfimitate_jax.reference.hmm`), float64, growing Python lists instead of fixed buffers:

1. score the segment against every model: per-frame ``log P(O | λ_m) / T`` (Table 2's forward pass,
   in log space);
2. the best model learns it if its score clears ``−(D/2)·log(2πγ) + log ρ + margin``, else it founds a
   new model (none when ``num_models`` are in use: the segment is counted as overflow);
3. that model's TGARM learns the frames (eqs. 19–24), new nodes become states with ``π0`` and new edges
   ``a0`` (§4.3), rows normalised;
4. one Baum–Welch step (eqs. 25–26) blended with weight ``1 / N_p`` (eqs. 27–28): with ``blend="seen"``
   over the sequences that had each entry (what the sequence added counts 0 for the earlier ones),
   with ``"prior"`` into the grown model.

It is the baseline of ``benchmarks/sweep.py`` (one grid point after the other, as a sequential
implementation would run them) and is tested equal to the JAX library.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from selfimitate_jax.reference import hmm as rhmm
from selfimitate_jax.reference.tgarm import ReferenceTGARM


@dataclasses.dataclass
class Model:
    tgarm: ReferenceTGARM
    pi: np.ndarray  # (K,) over the nodes that exist
    a: np.ndarray  # (K, K)
    num_seen: int = 0
    num_samples: int = 0
    visits: dict = dataclasses.field(default_factory=dict)  # node -> learned segments in which it won a frame


def _allowed(num_states: int, edges) -> np.ndarray:
    m = np.eye(num_states, dtype=bool)
    for i, j in edges:
        if j > i:
            m[i, j] = True
    return m


def _log_b(model: Model, xs: np.ndarray) -> np.ndarray:
    return rhmm.emission_log_probs(xs, model.tgarm.means(), model.tgarm.covs())


def _lse(x: np.ndarray, axis: int) -> np.ndarray:
    m = np.max(x, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        return np.squeeze(m, axis) + np.log(np.sum(np.exp(x - m), axis=axis))


def log_forward_backward(pi, a, log_b):
    """Table 2 in log space (real joint-angle data underflows the scaled recursion in float64 too:
    emissions 20-D Gaussians of small covariance are ~e^-1000 away from their node).

    Returns ``(log P(O), log α (T,K), log β (T,K))``.
    """
    t_len, k = log_b.shape
    with np.errstate(divide="ignore"):
        lpi, la = np.log(pi), np.log(a)
    log_alpha = np.empty((t_len, k))
    log_beta = np.zeros((t_len, k))
    log_alpha[0] = lpi + log_b[0]
    for t in range(1, t_len):
        log_alpha[t] = _lse(log_alpha[t - 1][:, None] + la, axis=0) + log_b[t]
    for t in range(t_len - 2, -1, -1):
        log_beta[t] = _lse(la + (log_b[t + 1] + log_beta[t + 1])[None, :], axis=1)
    return float(_lse(log_alpha[-1], axis=0)), log_alpha, log_beta


def log_baum_welch_step(pi, a, log_b):
    """Eqs. (25)–(26) in log space; a state with no posterior mass on a step with a successor keeps
    its row (eq. 25 is 0/0 there), as the JAX version does."""
    ll, log_alpha, log_beta = log_forward_backward(pi, a, log_b)
    with np.errstate(divide="ignore"):
        la = np.log(a)
    gamma = np.exp(log_alpha + log_beta - ll)
    xi = np.zeros_like(a)
    for t in range(len(log_b) - 1):
        xi += np.exp(log_alpha[t][:, None] + la + (log_b[t + 1] + log_beta[t + 1])[None, :] - ll)
    row = xi.sum(axis=1, keepdims=True)
    new_a = np.where(row > 0, xi / np.where(row > 0, row, 1.0), a)
    new_pi = gamma[0] / gamma[0].sum()
    return new_pi, new_a


def learn_segments(segments, *, rho: float, gamma: float, pi0: float = 1.0, a0: float = 1.0,
                   loglik_margin: float = 0.0, num_models: int = 48, capacity: int = 64,
                   cov_floor: float = 1e-4, winners: list | None = None, blend: str = "seen"):
    """Learn ``segments`` (a list of (T_s, D) arrays) in order.

    Returns ``(models, assignment, overflow)``: the learned models, the model index of each segment
    (−1 when not learned) and the number of segments lost to a full bank. A ``winners`` list, if given,
    gets each segment's learning nodes (one list per segment, −1 for a frame not learned; an empty list
    for a segment not learned).
    """
    models: list[Model] = []
    assignment: list[int] = []
    overflow = 0
    for xs in segments:
        xs = np.asarray(xs, np.float64)
        dim = xs.shape[1]
        thr = -0.5 * dim * math.log(2 * math.pi * gamma) + math.log(rho) + loglik_margin
        scores = [log_forward_backward(m.pi, m.a, _log_b(m, xs))[0] / len(xs) for m in models]
        best = int(np.argmax(scores)) if scores else -1
        if best >= 0 and scores[best] >= thr:
            model = models[best]
        elif len(models) < num_models:
            model = Model(ReferenceTGARM(rho, gamma, dim, cov_floor, capacity), np.zeros(0), np.zeros((0, 0)))
            models.append(model)
            best = len(models) - 1
        else:
            overflow += 1
            assignment.append(-1)
            if winners is not None:
                winners.append([])
            continue
        k_old = len(model.pi)
        old_edges = {(i, j) for i, j in model.tgarm.edges}
        learned_by = model.tgarm.learn_sequence(xs)
        if winners is not None:
            winners.append(learned_by)
        k = len(model.tgarm.nodes)
        allowed = _allowed(k, model.tgarm.edges)
        old_allowed = np.zeros((k, k), bool)
        old_allowed[:k_old, :k_old] = _allowed(k_old, old_edges) if k_old else np.zeros((0, 0), bool)
        pi = np.concatenate([model.pi, np.full(k - k_old, pi0)])
        a = np.zeros((k, k))
        a[:k_old, :k_old] = model.a
        a = np.where(allowed & ~old_allowed, a0, np.where(allowed, a, 0.0))
        pi, a = pi / pi.sum(), a / a.sum(axis=1, keepdims=True)
        new_pi, new_a = log_baum_welch_step(pi, a, _log_b(model, xs))
        model.num_seen += 1
        if blend == "seen":
            model.pi, model.a = rhmm.blend_seen(model.pi, model.a, new_pi, new_a, model.num_seen)
        else:
            model.pi = rhmm.blend(pi, new_pi, model.num_seen)
            model.a = rhmm.blend(a, new_a, model.num_seen)
        model.num_samples += len(xs)
        for node in set(learned_by) - {-1}:
            model.visits[node] = model.visits.get(node, 0) + 1
        assignment.append(best)
    return models, assignment, overflow


def viterbi_mse(model: Model, xs: np.ndarray) -> float:
    """DESIGN.md MSE of one segment along its Viterbi path through ``model``."""
    xs = np.asarray(xs, np.float64)
    path = rhmm.viterbi(model.pi, model.a, _log_b(model, xs))
    return float(np.mean((xs - model.tgarm.means()[path]) ** 2))


def node_mse(model: Model, xs: np.ndarray, learned_by) -> tuple[float, int]:
    """The map MSE of one segment: (sum over learned frames of the mean over dimensions of
    ``(O_t − M_w(t))²``) / learned frames, with ``M_w(t)`` the final mean of the node that learned
    ``O_t``; and the number of learned frames."""
    xs = np.asarray(xs, np.float64)
    w = np.asarray(learned_by, int)
    ok = w >= 0
    if not ok.any():
        return float("nan"), 0
    return float(np.mean((xs[ok] - model.tgarm.means()[w[ok]]) ** 2)), int(ok.sum())


def summarize(models, assignment, segments, winners=None) -> dict:
    """The sweep's numbers for one grid point: nodes, frame-weighted MSE, compression ratio (and the map
    MSE ``mse_nodes`` when the ``winners`` that :func:`learn_segments` filled are given)."""
    nodes = sum(len(m.tgarm.nodes) for m in models)
    frames = [len(x) for x, a in zip(segments, assignment) if a >= 0]
    mses = [viterbi_mse(models[a], x) for x, a in zip(segments, assignment) if a >= 0]
    samples = sum(len(x) for x in segments)
    out = {}
    if winners is not None:
        per = [node_mse(models[a], x, w) for x, a, w in zip(segments, assignment, winners) if a >= 0]
        per = [(e, n) for e, n in per if n > 0]
        out["mse_nodes"] = (float(np.average([e for e, _ in per], weights=[n for _, n in per]))
                            if per else float("nan"))
    return out | {
        "num_nodes": nodes, "num_models": len(models),
        "mse": float(np.average(mses, weights=frames)) if frames else float("nan"),
        "compression_ratio": samples / max(nodes, 1),
        "node_overflow": sum(m.tgarm.num_overflow for m in models),
    }
