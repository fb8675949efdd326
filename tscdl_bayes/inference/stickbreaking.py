"""Truncated stick-breaking (the DP prior of the mixtures, paper Section III-A "DP-GMM"), as pure torch functions.

A Dirichlet process truncated at K components (Ishwaran & James 2001) draws K - 1 sticks beta_k ~ Beta(1, alpha)
and sets

    pi_k = beta_k * prod_{j<k} (1 - beta_j)      (k < K),        pi_K = prod_{j<K} (1 - beta_j),

so the weights sum to one exactly. Everything here works on log weights, computed from log(beta) and log(1 - beta)
so a weight of 1e-300 is still representable and no ``log(0)`` appears. The functions
take arrays (any leading batch shape, sticks on the last axis) and know nothing about a model.
"""

from __future__ import annotations


import torch

__all__ = [
    "stick_breaking_log_weights",
    "stick_breaking_weights",
    "sticks_from_weights",
    "dp_expected_clusters",
    "expected_occupied_components",
]

_TINY = 1e-300


def _cat_zero(x: torch.Tensor, front: bool) -> torch.Tensor:
    zero = torch.zeros(x.shape[:-1] + (1,), dtype=x.dtype, device=x.device)
    return torch.cat([zero, x] if front else [x, zero], dim=-1)


def stick_breaking_log_weights(beta: torch.Tensor, eps: float = 0.0) -> torch.Tensor:
    """log pi from sticks ``beta`` (..., K-1) in [0, 1]: (..., K).

    ``beta`` is clamped into [eps, 1 - eps] (``eps=0``: only to keep the logarithms finite), so a stick of exactly 0
    or 1 gives a very negative, not infinite, log weight. Differentiable in ``beta``.
    """
    tiny = max(float(eps), _TINY if beta.dtype == torch.float64 else 1e-38)
    b = beta.clamp(tiny, 1.0 - max(float(eps), torch.finfo(beta.dtype).eps / 2))
    log_beta = torch.log(b)
    log_rest = torch.log1p(-b)
    return _cat_zero(log_beta, front=False) + _cat_zero(torch.cumsum(log_rest, dim=-1), front=True)


def stick_breaking_weights(beta: torch.Tensor) -> torch.Tensor:
    """pi from sticks (..., K-1) -> (..., K); rows sum to one."""
    return torch.exp(stick_breaking_log_weights(beta))


def sticks_from_weights(weights: torch.Tensor, lo: float = 1e-4, hi: float = 1.0 - 1e-4) -> torch.Tensor:
    """The inverse map: sticks (..., K-1) whose stick-breaking weights are ``weights`` (..., K), up to clamping.

    beta_k = pi_k / (1 - sum_{j<k} pi_j). Weights need not be normalised (they are). The sticks are clamped into
    [lo, hi] so that they are valid initial values for a Beta site (whose support excludes 0 and 1).
    """
    w = weights / weights.sum(dim=-1, keepdim=True)
    remaining = 1.0 - _cat_zero(torch.cumsum(w, dim=-1)[..., :-1], front=True)
    beta = w / remaining.clamp_min(1e-12)
    return beta[..., :-1].clamp(lo, hi)


def dp_expected_clusters(alpha: float, n: int) -> float:
    """E[number of clusters among n draws] under a DP(alpha): sum_{i<n} alpha / (alpha + i)
    = alpha (digamma(alpha + n) - digamma(alpha))."""
    if n <= 0:
        return 0.0
    a = torch.tensor(float(alpha), dtype=torch.float64)
    return float(a * (torch.digamma(a + n) - torch.digamma(a)))


def expected_occupied_components(resp: torch.Tensor, weight: torch.Tensor | None = None) -> torch.Tensor:
    """E[#components holding at least one point] when point n is in k with probability ``resp[n, k]``, independently.

    sum_k 1 - prod_n (1 - r_nk), in log space. ``weight`` (n,) optionally discounts points (1 - r)^w.
    Shapes: ``resp`` (..., N, K) -> (...).
    """
    log_miss = torch.log1p(-resp.clamp(0.0, 1.0 - 1e-16))
    if weight is not None:
        log_miss = log_miss * weight[..., :, None]
    return (-torch.expm1(log_miss.sum(dim=-2))).sum(dim=-1)
