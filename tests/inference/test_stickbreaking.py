"""Stick-breaking in log space against the direct product formula, its inverse, and the DP summaries."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from tscdl_bayes.inference.stickbreaking import (
    dp_expected_clusters,
    expected_occupied_components,
    stick_breaking_log_weights,
    stick_breaking_weights,
    sticks_from_weights,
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


def test_extreme_sticks_stay_finite_and_differentiable():
    beta = torch.tensor([1.0, 0.0, 1.0 - 1e-17, 1e-300], dtype=torch.float64, requires_grad=True)
    lw = stick_breaking_log_weights(beta)
    assert torch.all(torch.isfinite(lw))
    lw.sum().backward()
    assert torch.all(torch.isfinite(beta.grad))
    np.testing.assert_allclose(torch.logsumexp(lw, -1).item(), 0.0, atol=1e-12)


def test_sticks_from_weights_inverts():
    w = torch.tensor([0.5, 0.2, 0.2, 0.05, 0.05], dtype=torch.float64)
    beta = sticks_from_weights(w, lo=0.0, hi=1.0)
    np.testing.assert_allclose(stick_breaking_weights(beta).numpy(), w.numpy(), rtol=1e-12)
    # unnormalised weights with zeros give valid (clamped) Beta values
    beta2 = sticks_from_weights(torch.tensor([3.0, 0.0, 1.0, 0.0], dtype=torch.float64))
    assert torch.all((beta2 > 0) & (beta2 < 1))


@pytest.mark.parametrize("alpha,n", [(1.0, 1), (1.0, 10), (0.5, 37), (3.0, 200)])
def test_dp_expected_clusters_is_the_harmonic_sum(alpha, n):
    assert dp_expected_clusters(alpha, n) == pytest.approx(sum(alpha / (alpha + i) for i in range(n)), rel=1e-10)
    assert dp_expected_clusters(alpha, 0) == 0.0


def test_expected_occupied_components_by_brute_force():
    resp = torch.tensor([[0.9, 0.1, 0.0], [0.5, 0.5, 0.0], [0.2, 0.7, 0.1]], dtype=torch.float64)
    N, K = resp.shape
    total = 0.0
    for combo in np.ndindex(*(K,) * N):  # every joint assignment
        p = math.prod(float(resp[n, k]) for n, k in enumerate(combo))
        total += p * len(set(combo))
    assert float(expected_occupied_components(resp)) == pytest.approx(total, rel=1e-12)
