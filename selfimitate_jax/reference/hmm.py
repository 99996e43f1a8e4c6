"""Plain NumPy TGAR-HMM algorithms written from the seed (§4.2–4.3, Table 2, eqs. (25)–(28)).

The oracle for :mod:`selfimitate_jax.hmm`: the forward and backward variables of Table 2 with Rabiner's
per-step scaling, eq. (25) and (26) re-estimation, the incremental rule of eqs. (27)–(28), Viterbi, and
the TGAR-HMM structure of §4.3 built from a node list and an edge set. Float64 loops; one unpadded
sequence at a time (padding is the JAX version's business), only the states that exist.
"""

from __future__ import annotations

import math

import numpy as np


def gaussian_log_pdf(x: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> float:
    diff = x - mean
    _, logdet = np.linalg.slogdet(cov)
    return -0.5 * (diff @ np.linalg.solve(cov, diff) + logdet + len(x) * math.log(2 * math.pi))


def emission_log_probs(xs, means, covs) -> np.ndarray:
    return np.array([[gaussian_log_pdf(x, m, c) for m, c in zip(means, covs)] for x in xs])


def structure(num_states: int, edges, pi0: float = 1.0, a0: float = 1.0):
    """§4.3: π_i = π0, a_ii = a0, a_ij = a0 on edges i → j with j > i (left-to-right); normalised."""
    pi = np.full(num_states, pi0, np.float64)
    a = np.zeros((num_states, num_states))
    for i in range(num_states):
        a[i, i] = a0
    for i, j in edges:
        if j > i:
            a[i, j] = a0
    return pi / pi.sum(), a / a.sum(axis=1, keepdims=True)


def forward_backward(pi, a, log_b):
    """Table 2 with scaling. Returns (log-likelihood, α̂ (T,K), β̂ (T,K), scales c (T,)), where
    ``α̂_t = α_t / Π_{s≤t} c_s`` and ``β̂_t = β_t / Π_{s>t} c_s``."""
    t_len, k = log_b.shape
    shift = log_b.max(axis=1, keepdims=True)
    b = np.exp(log_b - shift)
    alpha = np.zeros((t_len, k))
    beta = np.zeros((t_len, k))
    c = np.zeros(t_len)
    for t in range(t_len):
        prev = pi if t == 0 else alpha[t - 1] @ a
        alpha[t] = prev * b[t]
        c[t] = alpha[t].sum()
        alpha[t] /= c[t]
    beta[-1] = 1.0
    for t in range(t_len - 2, -1, -1):
        beta[t] = a @ (b[t + 1] * beta[t + 1]) / c[t + 1]
    loglik = float(np.sum(np.log(c)) + shift.sum())
    return loglik, alpha, beta, c, b


def posteriors(pi, a, log_b) -> tuple[float, np.ndarray]:
    ll, alpha, beta, _, _ = forward_backward(pi, a, log_b)
    g = alpha * beta
    return ll, g / g.sum(axis=1, keepdims=True)


def baum_welch_step(pi, a, log_b):
    """Eqs. (25)–(26) for one sequence: ``ā_ij = Σ_t α_t(i) a_ij b_j(O_{t+1}) β_{t+1}(j) /
    Σ_t α_t(i) β_t(i)`` (t = 1..T−1) and ``π̄_i = α_1(i) β_1(i) / P(O)``."""
    _, alpha, beta, c, b = forward_backward(pi, a, log_b)
    t_len, k = log_b.shape
    num = np.zeros((k, k))
    den = np.zeros(k)
    for t in range(t_len - 1):
        num += np.outer(alpha[t], b[t + 1] * beta[t + 1]) * a / c[t + 1]
        den += alpha[t] * beta[t]
    new_a = a.copy()
    for i in range(k):
        if den[i] > 0:
            new_a[i] = num[i] / den[i]
    new_pi = alpha[0] * beta[0]
    return new_pi / new_pi.sum(), new_a


def blend(old, new, num_seen: int):
    """Eqs. (27)–(28): ``(new + (N_p − 1)·old) / N_p``."""
    return (new + (num_seen - 1) * old) / num_seen


def blend_seen(old_pi, old_a, new_pi, new_a, num_seen: int):
    """Eqs. (27)–(28) over the sequences that had each entry: ``old_pi`` (K_old,) and ``old_a``
    (K_old, K_old) are the model before the sequence grew it to K states, ``new_*`` the Baum–Welch
    estimate (K,), (K, K). An entry the earlier sequences did not have counts 0 for them; the rows of
    the new states are their estimate."""
    k_old = len(old_pi)
    pi = np.zeros_like(new_pi)
    pi[:k_old] = old_pi
    a = np.zeros_like(new_a)
    a[:k_old, :k_old] = old_a
    pi = blend(pi, new_pi, num_seen)
    out = blend(a, new_a, num_seen)
    out[k_old:] = new_a[k_old:]
    return pi, out


def viterbi(pi, a, log_b) -> np.ndarray:
    t_len, k = log_b.shape
    with np.errstate(divide="ignore"):
        la = np.log(a)
        lp = np.log(pi)
    delta = lp + log_b[0]
    ptr = np.zeros((t_len, k), int)
    for t in range(1, t_len):
        cand = delta[:, None] + la
        ptr[t] = cand.argmax(axis=0)
        delta = cand.max(axis=0) + log_b[t]
    path = np.zeros(t_len, int)
    path[-1] = int(delta.argmax())
    for t in range(t_len - 1, 0, -1):
        path[t - 1] = ptr[t, path[t]]
    return path
