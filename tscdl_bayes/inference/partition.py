"""Bayesian multiple change-point inference per sequence: a product-partition model (Fearnhead 2006), exact or with
Fearnhead & Liu (2007) pruning so that its cost is linear in the sequence length.

A sequence y_0..y_{T-1} is cut into segments; each segment's length L has the prior P(L) = q (1 - q)^(L - D) for
L >= D (a minimum duration D and a geometric tail; the last segment is censored: P(L' >= L)), and, given its
segment, the data have the marginal likelihood ``seg[a, b]`` (of y_a..y_b, conjugate, any model). Then, exactly,
with F[t] = log p(y_0..t, a segment ends at t) and G[t] = log p(y_{t+1}.. | a segment ends at t)::

    F[t] = logsumexp_{s <= t - D} F[s] + seg[s+1, t] + log P(t - s)          (F[-1] = 0)
    G[t] = logsumexp_{u >= t + D} seg[t+1, u] + log P(u - t) + G[u]   (+ the censored last segment)
    P(a segment ends at t | y) = exp(F[t] + G[t] - log Z)

and a segmentation is drawn exactly by sampling the last segment's start, then the one before, and so on.

``seg`` is either a dense (T + 1, T) array indexed [start, end] or a :class:`SegmentScore` (a callable
``seg(starts, ends)`` that broadcasts its integer arrays, plus its length ``T``), so that no T x T table is stored;
entries with end - start + 1 < D are ignored.

**Pruning** (``prune`` = eps > 0). The exact forward pass sums over every earlier change s, O(T^2). After the data
up to t, the weight of "the current segment started after s" is W_t(s) = F[s] + seg[s+1, t] + log P(L' >= t - s);
a candidate s with W_t(s) < log(eps) + max_s' W_t(s') (for every rate q of the grid, once it is at least D old) is
dropped for good (Fearnhead & Liu 2007, Section 3's threshold variant; Killick et al.'s PELT is its max-product
twin). Then each candidate lives about as long as the segment after it plus the next one, and the cost is
O(T x the typical segment length): linear in T when the number of changes grows with T. Every output (the
evidence, F, G, the marginals, the draws, the MAP) is the *exact* posterior of the product-partition model whose
segments are the kept (start, end) pairs; the mass dropped at each pruning step is below eps x (number of
candidates) of the total at that step. ``prune = 0`` is the exact model.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

__all__ = ["PartitionPosterior", "SegmentScore", "partition_posterior", "partition_sample", "partition_map",
           "CountedPartition", "counted_partition", "counted_sample", "counted_map", "log_compositions"]

_NEG = -np.inf


def _lse(x: np.ndarray, axis: int = -1) -> np.ndarray:
    m = np.max(x, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        return np.log(np.sum(np.exp(x - m), axis=axis)) + np.squeeze(m, axis=axis)


class SegmentScore:
    """The segment marginal likelihood as a function: ``score(starts, ends)`` -> log p(y_start..y_end as one
    segment), numpy-broadcast over integer arrays; ``T`` is the sequence length."""

    def __init__(self, T: int, fn: Callable[[np.ndarray, np.ndarray], np.ndarray]):
        self.T = int(T)
        self._fn = fn

    def __call__(self, a, b) -> np.ndarray:
        return self._fn(np.asarray(a), np.asarray(b))


def _as_score(seg) -> SegmentScore:
    if isinstance(seg, SegmentScore):
        return seg
    seg = np.asarray(seg, dtype=float)
    return SegmentScore(seg.shape[1], lambda a, b: seg[a, b])


class PartitionPosterior(NamedTuple):
    """F (T,), G (T,), log_z, p_end (T - 1,): P(a segment ends at t | y) for t < T - 1; with a grid of R rates, a
    leading axis R on each (log_z (R,)). The kept segments: those with end t that start after ``cand[ptr[t]:
    ptr[t + 1]]`` (the candidate previous ends, -1 for the sequence start), equivalently s + D <= t <= death[s + 1];
    ``map_ends`` the most probable segmentation per rate (a list of arrays)."""

    F: np.ndarray
    G: np.ndarray
    log_z: np.ndarray | float
    p_end: np.ndarray
    ptr: np.ndarray
    cand: np.ndarray
    death: np.ndarray
    map_ends: list
    lp: np.ndarray | None = None
    ls: np.ndarray | None = None

    def at(self, r: int) -> "PartitionPosterior":
        """The posterior of rate r of a grid."""
        if np.ndim(self.log_z) == 0:
            return self
        return PartitionPosterior(self.F[r], self.G[r], float(self.log_z[r]), self.p_end[r], self.ptr, self.cand,
                                  self.death, [self.map_ends[r]], self.lp[r : r + 1], self.ls[r : r + 1])


def _length_logs(T: int, D: int, q: np.ndarray, shape=None) -> tuple[np.ndarray, np.ndarray]:
    """log P(L) and log P(L' >= L) for L = 0..T (-inf below D), one row per rate: (R, T + 1) each. L - D is
    geometric(q), or negative binomial with ``shape`` r (one per rate; r = 1 is the geometric): P(L - D = k) =
    C(k + r - 1, k) q^r (1 - q)^k."""
    L = np.arange(T + 1)[None, :]
    q = np.asarray(q, dtype=float).reshape(-1, 1)
    r = np.ones_like(q) if shape is None else np.broadcast_to(np.asarray(shape, dtype=float).reshape(-1, 1), q.shape)
    if np.all(r == 1.0):
        tail = (L - D) * np.log1p(-q)
        lp = np.where(L >= D, np.log(q) + tail, _NEG)
        ls = np.where(L >= D, tail, _NEG)
        return lp, ls
    from scipy.special import gammaln
    from scipy.stats import nbinom

    k = np.maximum(L - D, 0).astype(float)
    lp = gammaln(k + r) - gammaln(r) - gammaln(k + 1) + r * np.log(q) + k * np.log1p(-q)
    ls = nbinom.logsf(k - 1, r, q)
    return np.where(L >= D, lp, _NEG), np.where(L >= D, ls, _NEG)


def partition_posterior(seg, D: int, q, prune: float = 0.0, backward: bool = True, shape=None) -> PartitionPosterior:
    """The posterior for a rate q (a float) or for each rate of a grid (an array: outputs get a leading axis), the
    kept segments shared by all rates. ``prune``: the relative weight below which a change candidate is dropped
    (module docstring; 0 = exact). ``backward=False`` skips G and the marginals (the evidence and MAP only).
    ``shape``: the negative-binomial shape of the lengths, one per rate (None: geometric)."""
    score = _as_score(seg)
    T = score.T
    scalar = np.ndim(q) == 0
    qs = np.atleast_1d(np.asarray(q, dtype=float))
    R = len(qs)
    lp, ls = _length_logs(T, D, qs, None if shape is None else np.broadcast_to(np.asarray(shape, float), qs.shape))
    thr = np.log(prune) if prune > 0 else None
    Fx = np.full((R, T + 1), _NEG)  # Fx[:, s + 1] = F[s], Fx[:, 0] = F[-1] = 0
    Fx[:, 0] = 0.0
    Mx = Fx.copy()  # max-product twin
    back = np.full((R, T), -2, dtype=np.int64)
    death = np.full(T + 1, T - 1, dtype=np.int64)  # death[s + 1]: the last end t for which s is a candidate
    ptr = np.zeros(T + 1, dtype=np.int64)
    kept: list[np.ndarray] = []
    alive = np.array([-1], dtype=np.int64)  # candidate previous ends
    log_z = np.full(R, _NEG)
    last_best = np.full(R, -2, dtype=np.int64)
    n_kept = 0
    for t in range(T):
        mature = alive[alive <= t - D]
        kept.append(mature)
        n_kept += len(mature)
        ptr[t + 1] = n_kept
        if len(mature):
            sc = score(mature + 1, t)[None, :]
            base = sc + Fx[:, mature + 1]
            if t < T - 1:
                w = base + lp[:, t - mature]
                Fx[:, t + 1] = _lse(w, axis=1)
                wm = sc + Mx[:, mature + 1] + lp[:, t - mature]
                j = np.argmax(wm, axis=1)
                Mx[:, t + 1] = wm[np.arange(R), j]
                back[:, t] = mature[j]
            else:
                w = base + ls[:, t - mature]
                log_z = _lse(w, axis=1)
                wm = sc + Mx[:, mature + 1] + ls[:, t - mature]
                last_best = mature[np.argmax(wm, axis=1)]
            if thr is not None and t < T - 1:
                on = base + ls[:, t - mature]  # W_t(s): the current segment started after s
                rel = on - np.max(on, axis=1, keepdims=True)
                drop = np.all(~(rel >= thr), axis=0)  # below the threshold (or impossible) for every rate
                if drop.any():
                    death[mature[drop] + 1] = t
                    alive = alive[~np.isin(alive, mature[drop])]
        if t < T - 1:
            alive = np.append(alive, t)
    cand = np.concatenate(kept) if kept else np.zeros(0, dtype=np.int64)
    map_ends = []
    for r in range(R):
        ends, t = [], int(last_best[r])
        while t >= 0:
            ends.append(t)
            t = int(back[r, t])
        map_ends.append(np.array(sorted(ends), dtype=int))
    F = Fx[:, 1:].copy()
    G = np.full((R, T), _NEG)
    p_end = np.zeros((R, max(T - 1, 0)))
    if backward:
        G[:, T - 1] = 0.0
        for t in range(T - 2, -1, -1):
            hi = min(int(death[t + 1]), T - 1)
            terms = []
            u = np.arange(t + D, min(hi, T - 2) + 1)  # the next segment ends at u < T - 1 ...
            if len(u):
                terms.append(score(t + 1, u)[None, :] + lp[:, u - t] + G[:, u])
            if hi >= T - 1 and T - 1 - t >= D:  # ... or it is the last one
                terms.append(score(t + 1, np.array([T - 1]))[None, :] + ls[:, [T - 1 - t]])
            if terms:
                G[:, t] = _lse(np.concatenate(terms, axis=1), axis=1)
        p_end = np.exp(np.clip(F[:, : T - 1] + G[:, : T - 1] - log_z[:, None], -700, 0))
    if scalar:
        return PartitionPosterior(F[0], G[0], float(log_z[0]), p_end[0], ptr, cand, death, map_ends, lp, ls)
    return PartitionPosterior(F, G, log_z, p_end, ptr, cand, death, map_ends, lp, ls)


def _draw(s: np.ndarray, w: np.ndarray, rng: np.random.Generator) -> int:
    """One entry of ``s`` drawn with log weights ``w`` (inverse CDF of one uniform)."""
    p = np.exp(w - w.max())
    p /= p.sum()
    return int(s[min(int((np.cumsum(p) < rng.random()).sum()), len(s) - 1)])


def partition_sample(seg, D: int, q: float, post: PartitionPosterior, rng: np.random.Generator,
                     shape: float | None = None) -> np.ndarray:
    """One exact draw (of the kept segments' model) of the segment ends (0-based frames t after which a new segment
    starts), increasing. ``post``: :func:`partition_posterior` for this q (``post.at(r)`` of a grid)."""
    score = _as_score(seg)
    T = score.T
    lp, ls = (post.lp, post.ls) if post.lp is not None else _length_logs(T, D, np.asarray(q), shape)
    lp, ls = lp[0], ls[0]
    Fx = np.concatenate([[0.0], post.F])
    ends = []
    t, last = T - 1, True
    while True:
        s = post.cand[post.ptr[t] : post.ptr[t + 1]]
        if len(s) == 0:
            break
        s_draw = _draw(s, Fx[s + 1] + score(s + 1, t) + (ls[t - s] if last else lp[t - s]), rng)
        if s_draw < 0:
            break
        ends.append(s_draw)
        t, last = s_draw, False
    return np.array(sorted(ends), dtype=int)


def partition_map(seg, D: int, q: float, prune: float = 0.0, shape: float | None = None) -> np.ndarray:
    """The most probable segmentation's ends (max-product version of the forward recursion)."""
    return partition_posterior(seg, D, q, prune=prune, backward=False, shape=shape).map_ends[0]


# -- a known number of segments --------------------------------------------------------------------------------------
# A segmentation into exactly k segments of lengths L_i = D + m_i (summing to T) has the prior
#     p(L_1..L_k | k, a) = prod_i C(m_i + a - 1, m_i) / C(M + k a - 1, M),        M = T - k D,
# the Dirichlet-multinomial over the excess lengths m_i (symmetric, parameter a): i.i.d. negative-binomial excess
# lengths of shape a conditioned on their sum, whatever their rate (it cancels, so demos of different speeds share
# a). a = 1 is uniform over the segmentations; a larger a favours segments of similar length (a step cut into a
# long and a short piece costs prior mass). The normaliser is the Vandermonde-type identity
# sum over compositions of prod_i C(m_i + a - 1, m_i) = C(M + k a - 1, M).
def _log_excess_weight(m, a) -> np.ndarray:
    """log C(m + a - 1, m) (the unnormalised weight of one segment's excess length m; 0 when a = 1)."""
    from scipy.special import gammaln

    m = np.asarray(m, dtype=float)
    return gammaln(m + a) - gammaln(a) - gammaln(m + 1.0)


class CountedPartition(NamedTuple):
    """Forward tables of segmentations into exactly k segments, k = 0..k_max, one per balance a of ``alpha``:
    ``H[j, k, t + 1]`` = log of the sum over segmentations of y_0..y_t into k kept segments of the product of their
    ``seg`` scores and excess-length weights C(m + a_j - 1, m) (H[j, 0, 0] = 0 for the empty prefix);
    ``log_norm[j, k]`` = log C(M + k a_j - 1, M), their sum over *every* segmentation of the whole sequence (block
    comment above), so that ``log_evidence()`` is log p(y | k, a). ``ptr``, ``cand``: the kept segments of the
    :class:`PartitionPosterior` they came from; ``alpha`` the grid; ``D`` the minimum length."""

    H: np.ndarray
    log_norm: np.ndarray
    ptr: np.ndarray
    cand: np.ndarray
    alpha: np.ndarray
    D: int

    def log_evidence(self) -> np.ndarray:
        """log p(y | k segments, a): (len(alpha), k_max + 1), -inf where no kept segmentation has k segments."""
        with np.errstate(invalid="ignore"):
            out = self.H[:, :, -1] - self.log_norm
        return np.where(np.isfinite(self.log_norm) & np.isfinite(self.H[:, :, -1]), out, _NEG)


def log_compositions(T: int, D: int, k_max: int, a: float = 1.0) -> np.ndarray:
    """log C(M + k a - 1, M), M = T - k D, for k = 0..k_max (block comment above): with a = 1 the number of ways to
    cut T frames into k segments of at least D frames; -inf where there is none."""
    from scipy.special import gammaln

    k = np.arange(k_max + 1, dtype=float)
    M = T - k * D
    ok = (k >= 1) & (M >= 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        val = gammaln(M + k * a) - gammaln(np.maximum(k * a, 1e-300)) - gammaln(M + 1.0)
    out = np.where(ok, val, _NEG)
    if T == 0:
        out[0] = 0.0
    return out


def _ending_at(score, cand, ptr, t: int, D: int, alpha: np.ndarray):
    """The kept segments ending at t, as their previous ends s, and each one's score plus log excess-length weight
    under every balance of ``alpha``: (s (n,), (len(alpha), n))."""
    s = cand[ptr[t] : ptr[t + 1]]
    return s, score(s + 1, t)[None, :] + _log_excess_weight((t - s - D)[None, :], alpha[:, None])


def counted_partition(seg, D: int, post: PartitionPosterior, k_max: int, alpha=(1.0,)) -> CountedPartition:
    """Forward tables for 0..k_max segments and each balance a of ``alpha``, over the kept segments of ``post``
    (from :func:`partition_posterior` on the same ``seg`` and D; its pruning decides which (start, end) pairs exist,
    so that the cost is O(len(alpha) k_max x the kept pairs); the normaliser is closed-form). Exact for
    ``prune = 0``."""
    score = _as_score(seg)
    T = score.T
    alpha = np.atleast_1d(np.asarray(alpha, dtype=float))
    if np.any(alpha <= 0):
        raise ValueError("the balance a must be > 0")
    H = np.full((len(alpha), k_max + 1, T + 1), _NEG)
    H[:, 0, 0] = 0.0
    for t in range(T):
        s, sc = _ending_at(score, post.cand, post.ptr, t, D, alpha)
        if len(s):
            H[:, 1:, t + 1] = _lse(H[:, :-1, s + 1] + sc[:, None, :], axis=2)
    norm = np.stack([log_compositions(T, D, k_max, a) for a in alpha])
    return CountedPartition(H, norm, post.ptr, post.cand, alpha, int(D))




def counted_sample(seg, table: CountedPartition, k: int, rng: np.random.Generator, j: int = 0) -> np.ndarray:
    """One exact draw (kept segments) of the ends of a segmentation into exactly k segments, balance alpha[j]."""
    score = _as_score(seg)
    t = score.T - 1
    if not np.isfinite(table.H[j, k, t + 1]):
        raise ValueError(f"no kept segmentation has {k} segments")
    ends = []
    alpha = table.alpha[j : j + 1]
    while k > 1:
        s, sc = _ending_at(score, table.cand, table.ptr, t, table.D, alpha)
        t = _draw(s, table.H[j, k - 1, s + 1] + sc[0], rng)
        ends.append(t)
        k -= 1
    return np.array(sorted(ends), dtype=int)


def counted_map(seg, table: CountedPartition, k: int, j: int = 0) -> np.ndarray:
    """The most probable segmentation into exactly k segments (max-product over the kept segments), balance
    alpha[j]."""
    score = _as_score(seg)
    T = score.T
    M = np.full((k + 1, T + 1), _NEG)
    M[0, 0] = 0.0
    back = np.full((k + 1, T), -2, dtype=np.int64)
    for t in range(T):
        s, sc = _ending_at(score, table.cand, table.ptr, t, table.D, table.alpha[j : j + 1])
        if len(s) == 0:
            continue
        w = M[:-1, s + 1] + sc
        i = np.argmax(w, axis=1)
        M[1:, t + 1] = w[np.arange(k), i]
        back[1:, t] = s[i]
    ends, t, i = [], T - 1, k
    while i > 1:
        t = int(back[i, t])
        ends.append(t)
        i -= 1
    return np.array(sorted(ends), dtype=int)
