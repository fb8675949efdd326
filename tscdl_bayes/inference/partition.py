"""Exact Bayesian multiple change-point inference per sequence: a product-partition model (Fearnhead 2006).

A sequence y_0..y_{T-1} is cut into segments; each segment's length L has the prior P(L) = q (1 - q)^(L - D) for
L >= D (a minimum duration D and a geometric tail; the last segment is censored: P(L' >= L)), and, given its
segment, the data have the marginal likelihood ``seg[a, b]`` (of y_a..y_b, conjugate, any model). Then, exactly,
with F[t] = log p(y_0..t, a segment ends at t) and G[t] = log p(y_{t+1}.. | a segment ends at t)::

    F[t] = logsumexp_{s <= t - D} F[s] + seg[s+1, t] + log P(t - s)          (F[-1] = 0)
    G[t] = logsumexp_{u >= t + D} seg[t+1, u] + log P(u - t) + G[u]   (+ the censored last segment)
    P(a segment ends at t | y) = exp(F[t] + G[t] - log Z)

and a segmentation is drawn exactly by sampling the last segment's start, then the one before, and so on.
``seg`` is a dense (T + 1, T) array indexed [start, end] (entries with end - start + 1 < D are ignored).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["PartitionPosterior", "partition_posterior", "partition_sample", "partition_map"]

_NEG = -np.inf


def _lse(x: np.ndarray, axis: int = -1) -> np.ndarray:
    m = np.max(x, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        return np.log(np.sum(np.exp(x - m), axis=axis)) + np.squeeze(m, axis=axis)


class PartitionPosterior(NamedTuple):
    """F (T,), G (T,), log_z, p_end (T - 1,): P(a segment ends at t | y) for t < T - 1."""

    F: np.ndarray
    G: np.ndarray
    log_z: float
    p_end: np.ndarray


def _length_logs(T: int, D: int, q: float) -> tuple[np.ndarray, np.ndarray]:
    """log P(L) and log P(L' >= L) for L = 0..T (-inf below D)."""
    L = np.arange(T + 1)
    lp = np.where(L >= D, np.log(q) + (L - D) * np.log1p(-q), _NEG)
    ls = np.where(L >= D, (L - D) * np.log1p(-q), _NEG)
    return lp, ls


def partition_posterior(seg: np.ndarray, D: int, q: float) -> PartitionPosterior:
    T = seg.shape[1]
    lp, ls = _length_logs(T, D, q)
    F = np.full(T, _NEG)
    # F index shift: Fx[s + 1] = F[s], Fx[0] = F[-1] = 0
    Fx = np.full(T + 1, _NEG)
    Fx[0] = 0.0
    for t in range(T - 1):
        s = np.arange(-1, t - D + 1)  # previous end
        if len(s) == 0:
            continue
        F[t] = _lse(Fx[s + 1] + seg[s + 1, t] + lp[t - s])
        Fx[t + 1] = F[t]
    s = np.arange(-1, T - D)
    log_z = float(_lse(Fx[s + 1] + seg[s + 1, T - 1] + ls[T - 1 - s])) if len(s) else _NEG
    G = np.full(T, _NEG)
    G[T - 1] = 0.0
    for t in range(T - 2, -1, -1):
        u = np.arange(t + D, T - 1)  # the next segment ends at u < T - 1 ...
        terms = [seg[t + 1, u] + lp[u - t] + G[u]] if len(u) else []
        if T - 1 - t >= D:  # ... or it is the last one
            terms.append(np.array([seg[t + 1, T - 1] + ls[T - 1 - t]]))
        G[t] = _lse(np.concatenate(terms)) if terms else _NEG
    p_end = np.exp(np.clip(F[: T - 1] + G[: T - 1] - log_z, -700, 0))
    return PartitionPosterior(F, G, log_z, p_end)


def partition_sample(seg: np.ndarray, D: int, q: float, post: PartitionPosterior, rng: np.random.Generator) -> np.ndarray:
    """One exact draw of the segment ends (0-based frames t after which a new segment starts), increasing."""
    T = seg.shape[1]
    lp, ls = _length_logs(T, D, q)
    Fx = np.concatenate([[0.0], post.F])
    ends = []
    t, last = T - 1, True
    while True:
        s = np.arange(-1, t - D + 1)
        if len(s) == 0:
            break
        w = Fx[s + 1] + seg[s + 1, t] + (ls[t - s] if last else lp[t - s])
        p = np.exp(w - w.max())
        p /= p.sum()
        s_draw = int(s[min(int((np.cumsum(p) < rng.random()).sum()), len(s) - 1)])
        if s_draw < 0:
            break
        ends.append(s_draw)
        t, last = s_draw, False
    return np.array(sorted(ends), dtype=int)


def partition_map(seg: np.ndarray, D: int, q: float) -> np.ndarray:
    """The most probable segmentation's ends (max-product version of the forward recursion)."""
    T = seg.shape[1]
    lp, ls = _length_logs(T, D, q)
    Fx = np.full(T + 1, _NEG)
    Fx[0] = 0.0
    back = np.full(T, -2, dtype=int)
    for t in range(T - 1):
        s = np.arange(-1, t - D + 1)
        if len(s) == 0:
            continue
        w = Fx[s + 1] + seg[s + 1, t] + lp[t - s]
        j = int(np.argmax(w))
        Fx[t + 1], back[t] = w[j], s[j]
    s = np.arange(-1, T - D)
    if len(s) == 0:
        return np.zeros(0, dtype=int)
    w = Fx[s + 1] + seg[s + 1, T - 1] + ls[T - 1 - s]
    ends, t = [], int(s[int(np.argmax(w))])
    while t >= 0:
        ends.append(t)
        t = int(back[t])
    return np.array(sorted(ends), dtype=int)
