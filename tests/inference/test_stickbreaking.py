"""Stick-breaking in log space against the direct product formula, its inverse, and the DP summaries."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from tscdl_bayes.inference.stickbreaking import (
    dp_expected_clusters,
    expected_occupied_components,
    expected_used_components,
    prior_mean_weights,
    stick_breaking_log_weights,
    stick_breaking_log_weights_from_logits,
    stick_breaking_weights,
    sticks_from_weights,
    summarize_sticks,
)


def _direct(beta: np.ndarray) -> np.ndarray:
    w, rest = [], 1.0
    for b in beta:
        w.append(b * rest)
        rest *= 1.0 - b
    return np.array(w + [rest])


def test_weights_match_the_product_formula_and_sum_to_one():
    beta = torch.tensor([0.3, 0.5, 0.9, 0.1], dtype=torch.float64)
    w = stick_breaking_weights(beta)
    np.testing.assert_allclose(w.numpy(), _direct(beta.numpy()), rtol=1e-12)
    assert float(w.sum()) == pytest.approx(1.0, abs=1e-12)


def test_batched_and_logit_forms_agree():
    torch.manual_seed(0)
    logits = torch.randn(3, 7, dtype=torch.float64) * 3
    a = stick_breaking_log_weights_from_logits(logits)
    b = stick_breaking_log_weights(torch.sigmoid(logits))
    assert a.shape == (3, 8)
    np.testing.assert_allclose(a.numpy(), b.numpy(), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(torch.logsumexp(a, -1).numpy(), 0.0, atol=1e-12)


def test_extreme_sticks_stay_finite_and_differentiable():
    beta = torch.tensor([1.0, 0.0, 1.0 - 1e-17, 1e-300], dtype=torch.float64, requires_grad=True)
    lw = stick_breaking_log_weights(beta)
    assert torch.all(torch.isfinite(lw))
    lw.sum().backward()
    assert torch.all(torch.isfinite(beta.grad))
    # logits far in the tails: weights of 1e-300 and below are still represented in log space
    lw2 = stick_breaking_log_weights_from_logits(torch.tensor([-800.0, 800.0, 0.0], dtype=torch.float64))
    assert torch.all(torch.isfinite(lw2)) and float(lw2[0]) == pytest.approx(-800.0)


def test_sticks_from_weights_inverts():
    w = torch.tensor([0.5, 0.2, 0.2, 0.05, 0.05], dtype=torch.float64)
    beta = sticks_from_weights(w, lo=0.0, hi=1.0)
    np.testing.assert_allclose(stick_breaking_weights(beta).numpy(), w.numpy(), rtol=1e-12)
    # unnormalised weights with zeros give valid (clamped) Beta values
    beta2 = sticks_from_weights(torch.tensor([3.0, 0.0, 1.0, 0.0], dtype=torch.float64))
    assert torch.all((beta2 > 0) & (beta2 < 1))


def test_prior_mean_weights_match_monte_carlo():
    alpha, K = 2.0, 6
    m = prior_mean_weights(alpha, K)
    assert float(m.sum()) == pytest.approx(1.0)
    beta = torch.distributions.Beta(1.0, alpha).sample((100_000, K - 1)).double()
    mc = stick_breaking_weights(beta).mean(0)
    np.testing.assert_allclose(m.numpy(), mc.numpy(), atol=5e-3)


@pytest.mark.parametrize("alpha,n", [(1.0, 1), (1.0, 10), (0.5, 37), (3.0, 200)])
def test_dp_expected_clusters_is_the_harmonic_sum(alpha, n):
    assert dp_expected_clusters(alpha, n) == pytest.approx(sum(alpha / (alpha + i) for i in range(n)), rel=1e-10)
    assert dp_expected_clusters(alpha, 0) == 0.0


def test_expected_used_components_matches_monte_carlo():
    w = torch.tensor([0.6, 0.3, 0.09, 0.01], dtype=torch.float64)
    n = 20
    exact = float(expected_used_components(torch.log(w), n))
    rng = np.random.default_rng(0)
    draws = rng.choice(4, size=(20_000, n), p=w.numpy())
    mc = np.mean([len(np.unique(d)) for d in draws])
    assert exact == pytest.approx(mc, abs=0.02)
    # a weight of 1e-30 still counts ~ n * 1e-30, not exactly zero
    tiny = float(expected_used_components(torch.log(torch.tensor([1.0 - 1e-30, 1e-30], dtype=torch.float64)), 5))
    assert tiny >= 1.0


def test_expected_occupied_components_by_brute_force():
    resp = torch.tensor([[0.9, 0.1, 0.0], [0.5, 0.5, 0.0], [0.2, 0.7, 0.1]], dtype=torch.float64)
    N, K = resp.shape
    total = 0.0
    for combo in np.ndindex(*(K,) * N):  # every joint assignment
        p = math.prod(float(resp[n, k]) for n, k in enumerate(combo))
        total += p * len(set(combo))
    assert float(expected_occupied_components(resp)) == pytest.approx(total, rel=1e-12)


def test_summarize_sticks():
    lw = torch.log(torch.tensor([0.5, 0.5, 1e-9, 1e-12], dtype=torch.float64))
    s = summarize_sticks(lw)
    assert s.n_above == 2 and s.n_effective == pytest.approx(2.0, rel=1e-6)
