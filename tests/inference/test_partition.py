"""Exact product-partition change points against brute-force enumeration of every segmentation."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tscdl_bayes.inference.partition import SegmentScore, partition_map, partition_posterior, partition_sample


def _brute(seg, D, q):
    """Every segmentation of 0..T-1 into segments of length >= D: (log weight, ends) pairs."""
    T = seg.shape[1]
    out = []
    for k in range(T):
        for ends in itertools.combinations(range(T - 1), k):
            bounds = [-1, *ends, T - 1]
            lengths = np.diff(bounds)
            if np.any(lengths < D):
                continue
            w = sum(seg[a + 1, b] for a, b in zip(bounds[:-1], bounds[1:]))
            w += sum(np.log(q) + (L - D) * np.log1p(-q) for L in lengths[:-1]) + (lengths[-1] - D) * np.log1p(-q)
            out.append((w, ends))
    return out


@pytest.mark.parametrize("T,D", [(7, 1), (8, 2), (9, 3)])
def test_marginals_and_evidence_match_enumeration(T, D):
    rng = np.random.default_rng(T + D)
    seg = rng.normal(size=(T + 1, T)) * 2
    q = 0.3
    post = partition_posterior(seg, D, q)
    segs = _brute(seg, D, q)
    w = np.array([s[0] for s in segs])
    log_z = np.log(np.exp(w - w.max()).sum()) + w.max()
    assert post.log_z == pytest.approx(log_z, abs=1e-9)
    p = np.exp(w - log_z)
    p_end = np.zeros(T - 1)
    for pi, (_, ends) in zip(p, segs):
        p_end[list(ends)] += pi
    np.testing.assert_allclose(post.p_end, p_end, atol=1e-9)
    best = segs[int(np.argmax(w))][1]
    assert tuple(partition_map(seg, D, q)) == tuple(best)
    # sampled segmentations follow the exact distribution
    draws = [tuple(partition_sample(seg, D, q, post, np.random.default_rng(i))) for i in range(3000)]
    freq = np.zeros(T - 1)
    for ends in draws:
        freq[list(ends)] += 1
    np.testing.assert_allclose(freq / len(draws), p_end, atol=0.04)
    assert all(np.all(np.diff([-1, *e, T - 1]) >= D) for e in draws)


def _gaussian_mean_score(y, s2=4.0):
    """Conjugate marginal of a segment of unit-noise frames with a N(0, s2) mean (up to shared terms)."""
    C = np.concatenate([[0.0], np.cumsum(y)])

    def fn(a, b):
        n = b + 1 - a
        A = C[b + 1] - C[a]
        return np.where(n >= 1, -0.5 * np.log1p(n * s2) + A**2 * s2 / (2 * (1 + n * s2)), -np.inf)

    return SegmentScore(len(y), fn)


def _steps(T, seed):
    rng = np.random.default_rng(seed)
    y, ends = [], []
    while len(y) < T:
        n = int(rng.integers(15, 40))
        y += list(rng.normal(2.0 * rng.standard_normal(), 1.0, size=n))
        ends.append(len(y) - 1)
    return np.array(y[:T]), [e for e in ends if e < T - 1]


def test_pruned_recursion_matches_the_exact_one_and_keeps_linear_work():
    """Pruning candidates below 1e-12 of the best (Fearnhead & Liu 2007) changes the evidence by < 1e-8 nats and
    the change marginals by < 1e-8, keeps the same MAP, and keeps O(T) (start, end) pairs, where the exact
    recursion keeps O(T^2)."""
    D, qs = 3, np.array([0.02, 0.05, 0.2])
    kept = {}
    for T in (300, 600):
        y, _ = _steps(T, seed=T)
        score = _gaussian_mean_score(y)
        exact = partition_posterior(score, D, qs)
        pruned = partition_posterior(score, D, qs, prune=1e-12)
        np.testing.assert_allclose(pruned.log_z, exact.log_z, atol=1e-8, rtol=0)
        np.testing.assert_allclose(pruned.p_end, exact.p_end, atol=1e-8, rtol=0)
        for r in range(len(qs)):
            np.testing.assert_array_equal(pruned.map_ends[r], exact.map_ends[r])
            np.testing.assert_array_equal(pruned.map_ends[r], partition_map(score, D, qs[r]))
        assert len(exact.cand) > (T - D) ** 2 / 2 - T * D
        kept[T] = len(pruned.cand)
        assert kept[T] < 60 * T
    assert kept[600] / kept[300] < 2.5  # linear, not quadratic (4x)


def test_pruned_draws_follow_the_pruned_posterior_and_find_the_changes():
    y, ends = _steps(400, seed=3)
    score = _gaussian_mean_score(y)
    post = partition_posterior(score, 3, 0.05, prune=1e-12)
    exact = partition_posterior(score, 3, 0.05)
    draws = [partition_sample(score, 3, 0.05, post, np.random.default_rng(i)) for i in range(400)]
    freq = np.zeros(len(y) - 1)
    for e in draws:
        freq[e] += 1
    np.testing.assert_allclose(freq / len(draws), exact.p_end, atol=0.1)
    # a grid's rate r is the scalar posterior of that rate
    grid = partition_posterior(score, 3, np.array([0.01, 0.05]), prune=1e-12).at(1)
    np.testing.assert_allclose(grid.p_end, post.p_end, atol=1e-8)
    # the clear changes are found
    big = [e for e in ends if abs(y[e - 5 : e + 1].mean() - y[e + 1 : e + 7].mean()) > 3]
    assert all(post.p_end[max(e - 3, 0) : e + 4].sum() > 0.5 for e in big)


def test_negative_binomial_lengths_match_enumeration():
    """Lengths L - D ~ NegBin(r, q) (the censored last segment P(L' >= L)): evidence, marginals and MAP against
    every segmentation, and r = 1 is the geometric."""
    from scipy.stats import nbinom

    T, D, q, r = 8, 2, 0.3, 2.5
    rng = np.random.default_rng(7)
    seg = rng.normal(size=(T + 1, T)) * 2
    out = []
    for k in range(T):
        for ends in itertools.combinations(range(T - 1), k):
            lengths = np.diff([-1, *ends, T - 1])
            if np.any(lengths < D):
                continue
            bounds = [-1, *ends, T - 1]
            w = sum(seg[a + 1, b] for a, b in zip(bounds[:-1], bounds[1:]))
            w += sum(nbinom.logpmf(L - D, r, q) for L in lengths[:-1]) + nbinom.logsf(lengths[-1] - D - 1, r, q)
            out.append((w, ends))
    w = np.array([o[0] for o in out])
    log_z = np.log(np.exp(w - w.max()).sum()) + w.max()
    post = partition_posterior(seg, D, q, shape=r)
    assert post.log_z == pytest.approx(log_z, abs=1e-9)
    p_end = np.zeros(T - 1)
    for pi, (_, ends) in zip(np.exp(w - log_z), out):
        p_end[list(ends)] += pi
    np.testing.assert_allclose(post.p_end, p_end, atol=1e-9)
    assert tuple(partition_map(seg, D, q, shape=r)) == tuple(out[int(np.argmax(w))][1])
    one = partition_posterior(seg, D, np.array([q, q]), shape=np.array([1.0, 1.0 + 1e-12]))
    assert one.log_z[0] == pytest.approx(one.log_z[1], abs=1e-6)
    assert one.log_z[0] == pytest.approx(partition_posterior(seg, D, q).log_z, abs=1e-12)
