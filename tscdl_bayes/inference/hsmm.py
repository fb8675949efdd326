"""Exact inference in a semi-Markov regime chain with a minimum duration, by state expansion (log space).

A regime, once entered, lasts at least ``D`` steps; after that it stays with probability ``a_k`` per step (a
geometric tail) or leaves for regime j != k with probability ``(1 - a_k) B[k, j]``. Written as a Markov chain over
expanded states (k, c), c = 0..D-1 counting the steps spent in the regime (capped at D-1), as pyhsmm's and Fox et
al.'s HSMMs do with a duration distribution expressed by state expansion::

    (k, c) -> (k, c+1)           probability 1, c < D-1            (the minimum duration)
    (k, D-1) -> (k, D-1)         a_k                               (the geometric tail)
    (k, D-1) -> (j, 0)           (1 - a_k) B[k, j],  j != k        (a regime change: only entries land on c = 0)

The transition matrix is sparse, so one step costs O(K D + K^2) rather than O((K D)^2), and everything below is
exact: no sampled discrete sites, no truncation of durations. Because a change of regime is the only way into a
state (j, 0) (for D >= 2), P(regime changes after step t | data) = sum_j P(s_{t+1} = (j, 0) | data).

Arrays are numpy, batched over sequences (B, ...), padded at the end: ``lengths[b]`` real steps. Inputs::

    log_pi   (B, K)       log P(first regime)              log_a, log_1ma  (B, K)   log a_k, log (1 - a_k)
    log_B    (B, K, K)    log B[k, j] (diagonal -inf)      loglik  (B, T, K)        log p(y_t | regime k)

Tested against a brute-force enumeration of every regime path (a tiny case) in ``tests/inference/test_hsmm.py``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["HSMMPosterior", "hsmm_smoother", "hsmm_sample", "hsmm_counts"]

_NEG = -np.inf


def logsumexp(x: np.ndarray, axis: int) -> np.ndarray:
    """log sum exp over ``axis`` (-inf where every entry is -inf); scipy's is general and slow on small arrays."""
    m = np.max(x, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        return np.log(np.sum(np.exp(x - m), axis=axis)) + np.squeeze(m, axis=axis)


class HSMMPosterior(NamedTuple):
    """Smoothing results. occupancy (B, T, K): P(regime k at t); entry (B, T): P(a new regime starts at t), t >= 1
    (0 at t = 0 and on padding); stays (B, K), exits (B, K, K): expected tail stays and k -> j changes; first (B, K):
    P(first regime k); log_marginal (B,)."""

    occupancy: np.ndarray
    entry: np.ndarray
    stays: np.ndarray
    exits: np.ndarray
    first: np.ndarray
    log_marginal: np.ndarray


def _step(alpha, log_a, log_1ma, log_B, D):
    """One forward step before the emission: (B, K, D) -> (B, K, D)."""
    out = np.full_like(alpha, _NEG)
    leave = alpha[:, :, D - 1] + log_1ma  # (B, K)
    out[:, :, 0] = logsumexp(leave[:, :, None] + log_B, axis=1)
    if D >= 2:
        out[:, :, 1:D - 1] = alpha[:, :, 0:D - 2]
        out[:, :, D - 1] = np.logaddexp(alpha[:, :, D - 2], alpha[:, :, D - 1] + log_a)
    else:
        out[:, :, 0] = np.logaddexp(out[:, :, 0], alpha[:, :, 0] + log_a)
    return out


def _forward(log_pi, log_a, log_1ma, log_B, loglik, lengths, D):
    Bn, T, K = loglik.shape
    alphas = np.full((T, Bn, K, D), _NEG)
    a = np.full((Bn, K, D), _NEG)
    a[:, :, 0] = log_pi + loglik[:, 0]
    alphas[0] = a
    for t in range(1, T):
        nxt = _step(a, log_a, log_1ma, log_B, D) + loglik[:, t, :, None]
        live = (t < lengths)[:, None, None]
        a = np.where(live, nxt, a)
        alphas[t] = a
    if D >= 2:  # the last regime, too, lasts at least D steps (where the sequence is long enough)
        for b in np.flatnonzero(lengths >= D):
            alphas[lengths[b] - 1:, b, :, : D - 1] = _NEG
    log_z = logsumexp(alphas[-1].reshape(Bn, -1), axis=1)
    return alphas, log_z


def hsmm_smoother(log_pi, log_a, log_1ma, log_B, loglik, lengths, D: int) -> HSMMPosterior:
    """Forward-backward on the expanded chain (module docstring); exact marginals and expected counts."""
    loglik = np.asarray(loglik, dtype=float)
    Bn, T, K = loglik.shape
    lengths = np.asarray(lengths)
    alphas, log_z = _forward(log_pi, log_a, log_1ma, log_B, loglik, lengths, D)
    occupancy = np.zeros((Bn, T, K))
    entry = np.zeros((Bn, T))
    stays = np.zeros((Bn, K))
    exits = np.zeros((Bn, K, K))
    beta = np.zeros((Bn, K, D))  # log beta at the last step (the last regime must have lasted D steps)
    if D >= 2:
        beta[lengths >= D, :, : D - 1] = _NEG
    lz = log_z[:, None, None]
    occupancy[:, T - 1] = np.exp(logsumexp(alphas[T - 1] + beta - lz, axis=2))
    for t in range(T - 2, -1, -1):
        live = (t + 1 < lengths)
        e = loglik[:, t + 1]  # (B, K)
        nb = beta + e[:, :, None]  # log p(y_{t+1}) + beta_{t+1}, per next state
        a_t = alphas[t]
        # expected transitions t -> t+1
        stay = a_t[:, :, D - 1] + log_a + nb[:, :, D - 1] - log_z[:, None]
        move = a_t[:, :, D - 1, None] + log_1ma[:, :, None] + log_B + nb[:, None, :, 0] - log_z[:, None, None]
        stays += np.where(live[:, None], np.exp(stay), 0.0)
        exits += np.where(live[:, None, None], np.exp(move), 0.0)
        entry[:, t + 1] = np.where(live, np.exp(logsumexp(move.reshape(Bn, -1), axis=1)), 0.0)
        # beta_t
        new = np.full_like(beta, _NEG)
        into = logsumexp(log_B + nb[:, None, :, 0], axis=2)  # (B, K): leave k, enter any j
        if D >= 2:
            new[:, :, 0:D - 2] = nb[:, :, 1:D - 1]
            new[:, :, D - 2] = nb[:, :, D - 1]
            new[:, :, D - 1] = np.logaddexp(log_a + nb[:, :, D - 1], log_1ma + into)
        else:
            new[:, :, 0] = np.logaddexp(log_a + nb[:, :, 0], log_1ma + into)
        beta = np.where(live[:, None, None], new, beta)
        occupancy[:, t] = np.exp(logsumexp(a_t + beta - lz, axis=2))
    first = occupancy[:, 0]
    pad = np.arange(T)[None, :] >= lengths[:, None]
    occupancy[pad] = 0.0
    return HSMMPosterior(occupancy, entry, stays, exits, first, log_z)


def hsmm_sample(log_pi, log_a, log_1ma, log_B, loglik, lengths, D: int, rng: np.random.Generator) -> np.ndarray:
    """One exact draw of the regime path per sequence (forward filtering, backward sampling): (B, T) ints, padding
    carries the last real regime."""
    loglik = np.asarray(loglik, dtype=float)
    Bn, T, K = loglik.shape
    lengths = np.asarray(lengths)
    alphas, _ = _forward(log_pi, log_a, log_1ma, log_B, loglik, lengths, D)
    S = K * D
    path = np.zeros((Bn, T), dtype=np.int64)
    # the state at the last real step of each sequence
    last = alphas[lengths - 1, np.arange(Bn)].reshape(Bn, S)
    state = _draw(last, rng)
    k, c = np.divmod(state, D)
    path[np.arange(Bn), lengths - 1] = k
    for t in range(T - 2, -1, -1):
        live = np.flatnonzero(t + 1 < lengths)  # step t+1 is real: draw s_t given s_{t+1}
        if len(live) == 0:
            continue
        a_t = alphas[t][live]  # (L, K, D)
        kk, cc = k[live], c[live]
        r = np.arange(len(live))
        logits = np.full((len(live), K, D), _NEG)
        # predecessors of (kk, cc): (kk, cc - 1) when cc >= 1, and (kk, D-1) with a_kk when cc == D-1;
        # (j, D-1) for j != kk with (1 - a_j) B[j, kk] when cc == 0
        inner = cc >= 1
        logits[r[inner], kk[inner], cc[inner] - 1] = a_t[r[inner], kk[inner], cc[inner] - 1]
        tail = cc == D - 1
        la = log_a[live]
        logits[r[tail], kk[tail], D - 1] = np.logaddexp(logits[r[tail], kk[tail], D - 1],
                                                       a_t[r[tail], kk[tail], D - 1] + la[r[tail], kk[tail]])
        enter = cc == 0
        if enter.any():
            lb = log_B[live][r[enter], :, kk[enter]]  # (E, K): B[j, kk]
            moved = a_t[r[enter], :, D - 1] + log_1ma[live][r[enter]] + lb
            logits[r[enter], :, D - 1] = np.logaddexp(logits[r[enter], :, D - 1], moved)
        s = _draw(logits.reshape(len(live), S), rng)
        k[live], c[live] = np.divmod(s, D)
        path[live, t] = k[live]
    # padding after the last real step carries it
    for i in range(Bn):
        path[i, lengths[i]:] = path[i, lengths[i] - 1]
    return path


def hsmm_counts(paths: np.ndarray, lengths, K: int, D: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sufficient statistics of regime paths (B, T), padded as :func:`hsmm_sample` pads them: tail stays (K,),
    changes k -> j (K, K) and first regimes (K,), summed over the sequences. A regime visit of L steps holds
    max(0, L - D) tail stays, and every visit but the last ends in a change; the counts of one path are what
    :class:`HSMMPosterior`'s expected ``stays``, ``exits`` and ``first`` are for a posterior sure of that path."""
    stays, exits, first = np.zeros(K), np.zeros((K, K)), np.zeros(K)
    for path, n in zip(np.asarray(paths), np.asarray(lengths)):
        z = path[: int(n)]
        starts = np.flatnonzero(np.r_[True, z[1:] != z[:-1]])
        ends = np.r_[starts[1:], len(z)]
        np.add.at(stays, z[starts], np.maximum(0, ends - starts - D))
        np.add.at(exits, (z[starts[1:] - 1], z[starts[1:]]), 1.0)
        first[z[0]] += 1.0
    return stays, exits, first


def _draw(logits: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    p = np.exp(logits - logits.max(axis=1, keepdims=True))
    p /= p.sum(axis=1, keepdims=True)
    u = rng.random(len(p))[:, None]
    return np.minimum((np.cumsum(p, axis=1) < u).sum(axis=1), p.shape[1] - 1)

