"""The mean-field guide's families as plain functions: draws in numpy, means, NUTS starts (no Pyro, no param store).

A model describes its guide once, as (site, family, variational parameter names) rows (``ARHMM._guide_sites``); the
posterior draws that ``posterior()`` and ``global_draws()`` share, the point summary behind the Viterbi path and the
start of NUTS are all read from that one table through these functions, so the guide is not translated by hand in
several places.
"""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["FAMILIES", "family_draws", "family_mean", "family_start"]

#: family -> the variational parameters it reads, in order
FAMILIES = {"beta": ("c1", "c0"), "dirichlet": ("conc",), "normal": ("loc", "scale"), "lognormal": ("loc", "scale")}


def family_draws(family: str, params: tuple[np.ndarray, ...], S: int, rng: np.random.Generator) -> torch.Tensor:
    """S draws (leading axis) from a guide family with numpy parameters (no Pyro): the export and the posterior."""
    if family == "beta":
        a = rng.gamma(np.broadcast_to(params[0], (S,) + params[0].shape))
        b = rng.gamma(np.broadcast_to(params[1], (S,) + params[1].shape))
        return torch.as_tensor(a / np.maximum(a + b, 1e-300))
    if family == "dirichlet":
        gam = np.maximum(rng.gamma(np.broadcast_to(params[0], (S,) + params[0].shape)), 1e-300)
        return torch.as_tensor(gam / gam.sum(-1, keepdims=True))
    z = torch.as_tensor(params[0] + params[1] * rng.standard_normal((S,) + params[0].shape))
    return z.exp() if family == "lognormal" else z


def family_mean(family: str, params: tuple[torch.Tensor, ...]) -> torch.Tensor:
    """The family's mean (the point summary behind the Viterbi path)."""
    if family == "beta":
        return params[0] / (params[0] + params[1])
    if family == "dirichlet":
        return params[0] / params[0].sum(-1, keepdim=True)
    if family == "lognormal":
        return (params[0] + 0.5 * params[1] ** 2).exp()
    return params[0]


def family_start(family: str, params: tuple[torch.Tensor, ...]) -> torch.Tensor:
    """Where NUTS starts for the family: its mean, except the median for a log-normal (the initial guide's centre)."""
    return params[0].exp() if family == "lognormal" else family_mean(family, params)
