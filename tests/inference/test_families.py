"""The guide families' numpy draws have the families' means (one table serves draws, means and NUTS starts)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tscdl_bayes.inference.families import FAMILIES, family_draws, family_mean, family_start

PARAMS = {
    "beta": (np.array([2.0, 5.0]), np.array([3.0, 1.0])),
    "dirichlet": (np.array([1.0, 2.0, 7.0]),),
    "normal": (np.array([0.5, -1.0]), np.array([0.2, 0.1])),
    "lognormal": (np.array([0.0, -2.0]), np.array([0.3, 0.5])),
}


@pytest.mark.parametrize("family", list(FAMILIES))
def test_draws_average_to_the_family_mean(family):
    params = PARAMS[family]
    assert len(params) == len(FAMILIES[family])
    draws = family_draws(family, params, 20000, np.random.default_rng(0))
    assert draws.shape == (20000,) + params[0].shape and draws.dtype == torch.float64
    mean = family_mean(family, tuple(torch.as_tensor(p) for p in params))
    np.testing.assert_allclose(draws.mean(0).numpy(), mean.numpy(), rtol=0.03, atol=0.01)
    start = family_start(family, tuple(torch.as_tensor(p) for p in params))
    assert torch.all(torch.isfinite(start))


def test_same_generator_same_draws():
    a = family_draws("dirichlet", PARAMS["dirichlet"], 5, np.random.default_rng(3))
    b = family_draws("dirichlet", PARAMS["dirichlet"], 5, np.random.default_rng(3))
    assert torch.equal(a, b) and torch.allclose(a.sum(-1), torch.ones(5, dtype=torch.float64))
