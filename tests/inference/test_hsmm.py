"""The minimum-duration chain's exact inference against the dense expanded HMM (and brute force via hmm.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tscdl_bayes.inference.hmm import hmm_smoother
from tscdl_bayes.inference.hsmm import expanded_dense, hsmm_counts, hsmm_sample, hsmm_smoother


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


@pytest.mark.parametrize("K,D", [(2, 1), (3, 2), (2, 3), (3, 4)])
def test_smoother_matches_the_dense_expanded_chain(K, D):
    T = 9
    log_pi, log_a, log_1ma, log_B, loglik = _chain(K, D, T, seed=K * 10 + D)
    lengths = np.array([T, T - 3])
    post = hsmm_smoother(log_pi, log_a, log_1ma, log_B, loglik, lengths, D)
    for b in range(2):
        n = lengths[b]
        init, trans = expanded_dense(log_pi[b], log_a[b], log_1ma[b], log_B[b], D)
        ll = np.repeat(loglik[b, :n], D, axis=1)  # expanded state (k, c) emits like regime k
        if D >= 2:  # the last regime, too, must have lasted D steps: only tail states may end the sequence
            ll[n - 1, np.arange(K * D) % D != D - 1] = -np.inf
        dense = hmm_smoother(torch.tensor(init), torch.tensor(trans), torch.tensor(ll))
        assert post.log_marginal[b] == pytest.approx(float(dense.log_marginal), abs=1e-9)
        occ = dense.smoothed.numpy().reshape(n, K, D).sum(-1)
        np.testing.assert_allclose(post.occupancy[b, :n], occ, atol=1e-9)
        pair = dense.pairwise.numpy().reshape(n - 1, K, D, K, D)
        change = pair.sum((2, 4))
        idx = np.arange(K)
        stays_dense = pair[:, idx, D - 1, idx, D - 1].sum(0) if D > 1 else change[:, idx, idx].sum(0)
        change_off = change.copy()
        change_off[:, idx, idx] = 0.0
        if D > 1:
            np.testing.assert_allclose(post.stays[b], stays_dense, atol=1e-9)
        np.testing.assert_allclose(post.exits[b], change_off.sum(0), atol=1e-9)
        np.testing.assert_allclose(post.entry[b, 1:n], change_off.sum((1, 2)), atol=1e-9)
        assert np.all(post.occupancy[b, n:] == 0)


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
