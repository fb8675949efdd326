"""The minimum-duration chain's exact inference against brute force: every regime path of a tiny case, weighted."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tscdl_bayes.inference.hsmm import hsmm_counts, hsmm_sample, hsmm_smoother


def _chain(K, D, T, seed, n=2):
    rng = np.random.default_rng(seed)
    log_pi = np.log(rng.dirichlet(np.ones(K), size=n))
    a = rng.uniform(0.3, 0.95, size=(n, K))
    B = rng.dirichlet(np.ones(K), size=(n, K))
    for b in range(n):
        np.fill_diagonal(B[b], 0.0)
    B /= B.sum(-1, keepdims=True)
    with np.errstate(divide="ignore"):
        log_B = np.log(B)
    loglik = rng.normal(size=(n, T, K)) * 2
    return log_pi, np.log(a), np.log1p(-a), log_B, loglik


def _enumerate(log_pi, log_a, log_1ma, log_B, loglik, D):
    """Exact posterior summaries of one sequence by listing all K^T regime paths (the model's definition, nothing of
    hsmm.py): a regime lasts at least D steps (the last one too, when T >= D); after that it stays with a_k or moves
    to j != k with (1 - a_k) B[k, j]. Returns log p(y), P(regime k at t) (T, K), P(new regime at t) (T,), expected
    tail stays (K,) and changes k -> j (K, K), P(first regime k) (K,)."""
    T, K = loglik.shape
    paths = np.array(list(itertools.product(range(K), repeat=T)))  # (P, T)
    P = len(paths)
    logw = log_pi[paths[:, 0]] + loglik[0, paths[:, 0]]
    run = np.ones(P, dtype=int)  # steps spent in the current regime so far
    stays, changes, entry = np.zeros((P, K)), np.zeros((P, K, K)), np.zeros((P, T))
    rows = np.arange(P)
    for t in range(1, T):
        prev, cur = paths[:, t - 1], paths[:, t]
        same, grown = prev == cur, run >= D
        step = np.where(same, np.where(grown, log_a[prev], 0.0),
                        np.where(grown, log_1ma[prev] + log_B[prev, cur], -np.inf))
        logw = logw + step + loglik[t, cur]
        stays[rows, prev] += same & grown
        changes[rows, prev, cur] += ~same
        entry[:, t] = ~same
        run = np.where(same, run + 1, 1)
    if T >= D:
        logw[run < D] = -np.inf
    m = logw.max()
    log_z = m + np.log(np.exp(logw - m).sum())
    w = np.exp(logw - log_z)
    occupancy = np.stack([w @ (paths == k) for k in range(K)], axis=1)
    first = np.array([w[paths[:, 0] == k].sum() for k in range(K)])
    return log_z, occupancy, w @ entry, w @ stays, np.einsum("p,pij->ij", w, changes), first


@pytest.mark.parametrize("K,D", [(2, 1), (3, 2), (2, 3), (3, 4)])
def test_smoother_matches_brute_force_enumeration(K, D):
    T = 9
    log_pi, log_a, log_1ma, log_B, loglik = _chain(K, D, T, seed=K * 10 + D)
    lengths = np.array([T, T - 3])  # the second sequence is padded
    post = hsmm_smoother(log_pi, log_a, log_1ma, log_B, loglik, lengths, D)
    for b in range(2):
        n = lengths[b]
        log_z, occ, entry, stays, changes, first = _enumerate(log_pi[b], log_a[b], log_1ma[b], log_B[b],
                                                              loglik[b, :n], D)
        assert post.log_marginal[b] == pytest.approx(log_z, abs=1e-9)
        np.testing.assert_allclose(post.occupancy[b, :n], occ, atol=1e-9)
        np.testing.assert_allclose(post.entry[b, :n], entry, atol=1e-9)
        np.testing.assert_allclose(post.stays[b], stays, atol=1e-9)
        np.testing.assert_allclose(post.exits[b], changes, atol=1e-9)
        np.testing.assert_allclose(post.first[b], first, atol=1e-9)
        assert np.all(post.occupancy[b, n:] == 0) and np.all(post.entry[b, n:] == 0)


def test_sampled_paths_follow_the_exact_marginals_and_respect_the_minimum_duration():
    K, D, T = 3, 3, 10
    log_pi, log_a, log_1ma, log_B, loglik = _chain(K, D, T, seed=5, n=1)
    S = 4000
    rep = lambda x: np.repeat(x, S, axis=0)  # noqa: E731
    paths = hsmm_sample(rep(log_pi), rep(log_a), rep(log_1ma), rep(log_B), rep(loglik), np.full(S, T), D,
                        np.random.default_rng(0))
    post = hsmm_smoother(log_pi, log_a, log_1ma, log_B, loglik, np.array([T]), D)
    freq = np.stack([(paths == k).mean(0) for k in range(K)], axis=1)
    np.testing.assert_allclose(freq, post.occupancy[0], atol=0.03)
    for p in paths[:200]:  # every run of a regime, the last included, lasts at least D steps
        change = np.flatnonzero(p[1:] != p[:-1]) + 1
        runs = np.diff(np.concatenate([[0], change, [len(p)]]))
        assert np.all(runs >= D)


def test_counts_of_sampled_paths_average_to_the_smoothers_expected_counts():
    """hsmm_counts is the Gibbs sampler's sufficient statistic: over exact path draws its mean is the smoother's
    expected tail stays, changes and first regimes (padding ignored: the second sequence is shorter)."""
    K, D, T = 3, 3, 12
    log_pi, log_a, log_1ma, log_B, loglik = _chain(K, D, T, seed=7, n=1)
    S = 4000
    rep = lambda x: np.repeat(x, S, axis=0)  # noqa: E731
    lengths = np.tile([T, T - 4], S // 2)
    paths = hsmm_sample(rep(log_pi), rep(log_a), rep(log_1ma), rep(log_B), rep(loglik), lengths, D,
                        np.random.default_rng(1))
    post = hsmm_smoother(np.repeat(log_pi, 2, 0), np.repeat(log_a, 2, 0), np.repeat(log_1ma, 2, 0),
                         np.repeat(log_B, 2, 0), np.repeat(loglik, 2, 0), np.array([T, T - 4]), D)
    stays, changes, first = hsmm_counts(paths, lengths, K, D)
    np.testing.assert_allclose(stays / (S // 2), post.stays.sum(0), atol=0.06)
    np.testing.assert_allclose(changes / (S // 2), post.exits.sum(0), atol=0.04)
    np.testing.assert_allclose(first / (S // 2), post.first.sum(0), atol=0.04)
    # one path by hand: regimes 0 x4, 2 x3, 1 x5 with D = 3 -> tail stays 1, 0, 2; changes 0->2, 2->1
    s, c, f = hsmm_counts(np.array([[0, 0, 0, 0, 2, 2, 2, 1, 1, 1, 1, 1, 1]]), [12], 3, 3)
    np.testing.assert_array_equal(s, [1, 2, 0])
    assert c[0, 2] == 1 and c[2, 1] == 1 and c.sum() == 2 and f.tolist() == [1, 0, 0]
