"""Conjugate Normal-Wishart pieces for mean-field variational Bayes (Bishop 2006, Section 10.2), batched over K.

q(mu_k, Lambda_k) = N(mu_k | m_k, (beta_k Lambda_k)^-1) W(Lambda_k | W_k, nu_k). The likelihood may be *tempered*:
the data's sufficient statistics enter with weight ``power`` (a power likelihood p(x | theta)^power), which is
how overlapping context windows, each counting a frame ``width`` times, are counted once.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.special import digamma, gammaln, multigammaln

__all__ = ["NormalWishart", "nw_posterior", "nw_expected_loglik", "nw_kl", "nw_sample", "dirichlet_kl", "beta_kl"]


class NormalWishart(NamedTuple):
    m: np.ndarray  # (K, p)
    beta: np.ndarray  # (K,)
    W: np.ndarray  # (K, p, p)
    nu: np.ndarray  # (K,)


def nw_posterior(prior: NormalWishart, X: np.ndarray, R: np.ndarray, power: float = 1.0) -> NormalWishart:
    """Posterior given data X (n, p) with responsibilities R (n, K), each weighted by ``power``."""
    Nk = power * R.sum(0) + 1e-12  # (K,)
    xbar = power * (R.T @ X) / Nk[:, None]
    diff = X[None, :, :] - xbar[:, None, :]  # (K, n, p)
    S = np.einsum("kn,kni,knj->kij", power * R.T, diff, diff) / Nk[:, None, None]
    beta = prior.beta + Nk
    m = (prior.beta[:, None] * prior.m + Nk[:, None] * xbar) / beta[:, None]
    d0 = xbar - prior.m
    Winv = (np.linalg.inv(prior.W) + Nk[:, None, None] * S
            + (prior.beta * Nk / beta)[:, None, None] * np.einsum("ki,kj->kij", d0, d0))
    Winv = 0.5 * (Winv + np.swapaxes(Winv, 1, 2))
    return NormalWishart(m, beta, np.linalg.inv(Winv), prior.nu + Nk)


def _expected_logdet(q: NormalWishart) -> np.ndarray:
    p = q.m.shape[1]
    i = np.arange(1, p + 1)
    _, logdet = np.linalg.slogdet(q.W)
    return digamma((q.nu[:, None] + 1 - i[None, :]) / 2).sum(1) + p * np.log(2.0) + logdet


def nw_expected_loglik(q: NormalWishart, X: np.ndarray) -> np.ndarray:
    """E_q[log N(x_n | mu_k, Lambda_k^-1)]: (n, K)."""
    p = X.shape[1]
    diff = X[:, None, :] - q.m[None, :, :]  # (n, K, p)
    maha = np.einsum("nki,kij,nkj->nk", diff, q.W, diff)
    return 0.5 * _expected_logdet(q)[None, :] - 0.5 * p * np.log(2 * np.pi) - 0.5 * (p / q.beta[None, :] + q.nu[None, :] * maha)


def _log_wishart_norm(W: np.ndarray, nu: np.ndarray) -> np.ndarray:
    p = W.shape[-1]
    _, logdet = np.linalg.slogdet(W)
    return -0.5 * nu * logdet - 0.5 * nu * p * np.log(2.0) - multigammaln(nu / 2, p)


def nw_kl(q: NormalWishart, prior: NormalWishart) -> np.ndarray:
    """KL(q || prior) per component: (K,)."""
    p = q.m.shape[1]
    elogdet = _expected_logdet(q)
    prior_Winv = np.linalg.inv(prior.W)
    # KL of the Wishart parts
    tr = np.einsum("kij,kji->k", prior_Winv, q.W)
    kl_w = (_log_wishart_norm(q.W, q.nu) - _log_wishart_norm(prior.W, prior.nu)
            + 0.5 * (q.nu - prior.nu) * elogdet - 0.5 * q.nu * p + 0.5 * q.nu * tr)
    # expected KL of the Gaussian parts given Lambda
    d = q.m - prior.m
    maha = np.einsum("ki,kij,kj->k", d, q.W, d)
    kl_n = 0.5 * (p * prior.beta / q.beta - p + p * np.log(q.beta / prior.beta) + prior.beta * q.nu * maha)
    return kl_w + kl_n


def nw_sample(q: NormalWishart, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """One draw (mu (K, p), Lambda (K, p, p)) by the Bartlett decomposition."""
    K, p = q.m.shape
    mus, lams = np.zeros((K, p)), np.zeros((K, p, p))
    for k in range(K):
        L = np.linalg.cholesky(q.W[k])
        A = np.zeros((p, p))
        A[np.diag_indices(p)] = np.sqrt(rng.chisquare(q.nu[k] - np.arange(p)))
        A[np.tril_indices(p, -1)] = rng.standard_normal(p * (p - 1) // 2)
        LA = L @ A
        lam = LA @ LA.T
        lams[k] = lam
        cov = np.linalg.inv(q.beta[k] * lam)
        mus[k] = rng.multivariate_normal(q.m[k], 0.5 * (cov + cov.T))
    return mus, lams


def dirichlet_kl(q: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """KL(Dir(q) || Dir(prior)) over the last axis (entries where both are 0 are ignored)."""
    q0, p0 = q.sum(-1), prior.sum(-1)
    dq = digamma(q) - digamma(q0)[..., None]
    return (gammaln(q0) - gammaln(q).sum(-1) - gammaln(p0) + gammaln(prior).sum(-1)
            + ((q - prior) * dq).sum(-1))


def beta_kl(a: np.ndarray, b: np.ndarray, a0: float, b0: float) -> np.ndarray:
    return dirichlet_kl(np.stack([a, b], -1), np.broadcast_to(np.array([a0, b0]), np.shape(a) + (2,)))
