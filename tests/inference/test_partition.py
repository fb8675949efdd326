"""Exact product-partition change points against brute-force enumeration of every segmentation."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tscdl_bayes.inference.partition import (
    SegmentScore,
    counted_map,
    counted_partition,
    counted_sample,
    log_compositions,
    partition_map,
    partition_posterior,
    partition_sample,
)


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


# -- a known number of segments (the shared count of ``steps = "shared"``) ----------------------------------------
@pytest.mark.parametrize("T,D", [(8, 1), (9, 2), (10, 3)])
def test_counted_tables_match_enumeration_for_every_count(T, D):
    """H[k, T] - log_n[k] is the log evidence of exactly k segments under the uniform prior; draws and the MAP
    follow the enumeration of every k-segment segmentation."""
    rng = np.random.default_rng(10 * T + D)
    seg = rng.normal(size=(T + 1, T)) * 2
    table = counted_partition(seg, D, partition_posterior(seg, D, 0.3), T)
    for k in range(1, T + 1):
        segs = [(w, e) for w, e in _brute(seg, D, 0.5) if len(e) == k - 1]
        assert np.isfinite(table.log_norm[0, k]) == bool(segs)
        if not segs:
            assert not np.isfinite(table.log_evidence()[0, k])
            continue
        assert table.log_norm[0, k] == pytest.approx(np.log(len(segs)), abs=1e-9)
        # _brute adds the length law; take the data part alone
        w = np.array([sum(seg[a + 1, b] for a, b in zip([-1, *e], [*e, T - 1])) for _, e in segs])
        lse = np.log(np.exp(w - w.max()).sum()) + w.max()
        assert table.log_evidence()[0, k] == pytest.approx(lse - np.log(len(segs)), abs=1e-9)
        assert tuple(counted_map(seg, table, k)) == tuple(segs[int(np.argmax(w))][1])
        if k == 3:
            p = np.exp(w - lse)
            p_end = np.zeros(T - 1)
            for pi, (_, e) in zip(p, segs):
                p_end[list(e)] += pi
            draws = [counted_sample(seg, table, k, np.random.default_rng(i)) for i in range(3000)]
            assert all(len(d) == k - 1 and np.all(np.diff([-1, *d, T - 1]) >= D) for d in draws)
            freq = np.zeros(T - 1)
            for d in draws:
                freq[list(d)] += 1
            np.testing.assert_allclose(freq / len(draws), p_end, atol=0.04)


def test_log_compositions_counts_and_rejects_impossible_counts():
    assert np.exp(log_compositions(10, 3, 4)[1:4]) == pytest.approx([1, 5, 3])  # 10; 3+7 .. 7+3; 3+3+4 in 3 orders
    assert np.isneginf(log_compositions(10, 3, 4)[[0, 4]]).all()
    with pytest.raises(ValueError, match="no kept segmentation has 5 segments"):
        seg = np.zeros((11, 10))
        counted_sample(seg, counted_partition(seg, 3, partition_posterior(seg, 3, 0.3), 5), 5, np.random.default_rng(0))


def test_pruned_counted_tables_keep_the_exact_evidence_and_recover_the_count():
    """Over the pruned recursion's kept segments the evidence of every count with posterior mass (within 10 nats of
    the best) stays within 1e-6 nats of the exact one, within 0.01 nats up to 30 below it, and never above it
    (pruning sums fewer terms; it drops counts far from the data's); the evidence peaks near the true count, and
    the MAP at the true count finds the changes."""
    rng = np.random.default_rng(3)
    lengths = rng.integers(15, 40, size=20)
    means = np.cumsum(rng.choice([-1.0, 1.0], size=20) * rng.uniform(1.5, 3.0, size=20))  # neighbours differ
    y = np.concatenate([rng.normal(m, 1.0, size=n) for m, n in zip(means, lengths)])
    ends = list(np.cumsum(lengths)[:-1] - 1)
    seg = _gaussian_mean_score(y - y.mean(), s2=16.0)
    D, k_true = 5, len(ends) + 1
    exact = counted_partition(seg, D, partition_posterior(seg, D, 0.05, backward=False), k_true + 6)
    pruned = counted_partition(seg, D, partition_posterior(seg, D, 0.05, prune=1e-12, backward=False), k_true + 6)
    assert len(pruned.cand) < len(exact.cand) / 5
    ev_e, ev_p = exact.log_evidence()[0], pruned.log_evidence()[0]
    near, mid = ev_e > ev_e.max() - 10.0, ev_e > ev_e.max() - 30.0
    np.testing.assert_allclose(ev_p[near], ev_e[near], atol=1e-6)
    np.testing.assert_allclose(ev_p[mid], ev_e[mid], atol=1e-2)
    assert np.all(ev_p[np.isfinite(ev_p)] <= ev_e[np.isfinite(ev_p)] + 1e-9)
    assert abs(int(np.argmax(ev_p)) - k_true) <= 3
    found = np.asarray(counted_map(seg, pruned, k_true))
    assert len(found) == k_true - 1
    assert np.mean([np.min(np.abs(found - e)) <= 2 for e in ends]) >= 0.9


def test_balance_prior_is_normalised_and_uniform_at_one():
    """sum over compositions of T into k parts >= D of prod C(m + a - 1, m) = C(M + k a - 1, M) (the closed-form
    normaliser), checked by enumeration; a = 1 counts the compositions."""
    from scipy.special import gammaln

    T, D = 12, 2
    for a in (1.0, 2.5, 8.0, 64.0):
        got = log_compositions(T, D, 6, a)
        for k in range(1, 7):
            tot = []
            for cuts in itertools.combinations(range(1, T), k - 1):
                L = np.diff([0, *cuts, T])
                if np.all(L >= D):
                    m = L - D
                    tot.append(np.sum(gammaln(m + a) - gammaln(a) - gammaln(m + 1.0)))
            want = np.log(np.exp(np.array(tot) - max(tot)).sum()) + max(tot)
            assert got[k] == pytest.approx(want, abs=1e-9)
            if a == 1.0:
                assert np.exp(got[k]) == pytest.approx(len(tot))


def test_balanced_prior_draws_follow_enumeration():
    """With a = 4 the counted tables, draws and MAP follow the enumeration of the 3-segment segmentations weighted
    by their scores and excess-length weights."""
    from scipy.special import gammaln

    T, D, a, k = 10, 2, 4.0, 3
    seg = np.random.default_rng(5).normal(size=(T + 1, T))
    table = counted_partition(seg, D, partition_posterior(seg, D, 0.3), 4, alpha=(1.0, a))
    segs = []
    for cuts in itertools.combinations(range(1, T), k - 1):
        L = np.diff([0, *cuts, T])
        if np.all(L >= D):
            b = [0, *cuts, T]
            w = sum(seg[b[i], b[i + 1] - 1] for i in range(k)) + np.sum(gammaln(L - D + a) - gammaln(a) - gammaln(L - D + 1.0))
            segs.append((w, tuple(c - 1 for c in cuts)))
    w = np.array([x[0] for x in segs])
    lse = np.log(np.exp(w - w.max()).sum()) + w.max()
    assert table.log_evidence()[1, k] == pytest.approx(lse - log_compositions(T, D, 4, a)[k], abs=1e-9)
    assert tuple(counted_map(seg, table, k, j=1)) == segs[int(np.argmax(w))][1]
    p_end = np.zeros(T - 1)
    for pi, (_, e) in zip(np.exp(w - lse), segs):
        p_end[list(e)] += pi
    freq = np.zeros(T - 1)
    for i in range(3000):
        freq[list(counted_sample(seg, table, k, np.random.default_rng(i), j=1))] += 1
    np.testing.assert_allclose(freq / 3000, p_end, atol=0.04)
