"""Building blocks of the Pyro mixtures: component priors, vectorised component log-likelihoods, initialisation.

Shared by the DP mixture over stacked windows (:mod:`tscdl_bayes.changepoints.dpgmm`, paper Section IV-C) and the
nested transition-state mixture (:mod:`tscdl_bayes.transitions.bayes_clustering`, Section IV-D): a component is a
Gaussian with a low-rank-plus-diagonal, diagonal or full covariance under priors centred on the data's scale, its
log-likelihood is evaluated for all rows and components at once, and a fit starts from k-means labels.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import pyro
import pyro.distributions as dist
import torch

from tscdl_bayes.errors import InputError
from tscdl_bayes.inference.stickbreaking import sticks_from_weights

__all__ = [
    "COVARIANCES",
    "DTYPE",
    "ComponentPrior",
    "noise_prior",
    "sample_components",
    "component_log_prob",
    "lowrank_log_prob",
    "init_components",
    "initial_sticks",
    "kmeans_labels",
    "fast_float",
]

COVARIANCES = ("lowrank", "diagonal", "full")
DTYPE = torch.float64
_LOG_2PI = math.log(2.0 * math.pi)


# -- building blocks ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ComponentPrior:
    """Priors of K Gaussian components over standardised d-dimensional data (see the module docstring, step 3).

    mean_scale : prior sd of each mean coordinate
    noise_scale, noise_sd : the per-column residual sd sigma ~ LogNormal(log noise_scale, noise_sd)
    factor_scale : prior sd of the entries of the low-rank factor W
    lkj : concentration of the LKJ prior on the correlation Cholesky factor (``full``)
    noise_floor : an sd added in quadrature to every component's sigma (variance sigma^2 + noise_floor^2): the
        resolution below which the model does not resolve the data, so a component's likelihood stays bounded
        as its sigma shrinks (noise-free rows on a line); 0 lets sigma shrink to the jitter
    jitter : variance added to every diagonal (a numerical floor, so no component collapses onto identical rows)
    """

    dim: int
    covariance: str = "lowrank"
    rank: int = 2
    mean_scale: float = 1.0
    noise_scale: float = 0.2
    noise_sd: float = 1.0
    factor_scale: float = 1.0
    lkj: float = 1.0
    noise_floor: float = 0.0
    jitter: float = 1e-6

    def __post_init__(self):
        if self.covariance not in COVARIANCES:
            raise InputError(
                "covariance", f"unknown covariance {self.covariance!r}", f"use one of {', '.join(COVARIANCES)}"
            )
        if self.covariance == "lowrank" and not 1 <= self.rank:
            raise InputError("rank", f"the low-rank covariance needs rank >= 1, got {self.rank}")

    @property
    def eff_rank(self) -> int:
        return int(min(self.rank, self.dim))


def noise_prior(prior: ComponentPrior) -> dist.Distribution:
    """sigma ~ LogNormal(log noise_scale, noise_sd) per column, as one event of size d."""
    loc = torch.full((prior.dim,), math.log(prior.noise_scale), dtype=DTYPE)
    return dist.LogNormal(loc, prior.noise_sd).to_event(1)


def sample_components(prior: ComponentPrior, prefix: str = "", noise: bool = True) -> dict[str, torch.Tensor]:
    """Sample the component sites under the plates the caller has entered (their sizes give the batch shape).

    Sites: ``{prefix}mu`` (..., d), ``{prefix}sigma`` (..., d; left to the caller when ``noise`` is False, e.g. one
    sigma shared by all components) and, by covariance, ``{prefix}W`` (..., d, r) or
    ``{prefix}L`` (..., d, d) (correlation Cholesky factor).
    """
    d = prior.dim
    zeros = torch.zeros(d, dtype=DTYPE)
    out = {"mu": pyro.sample(f"{prefix}mu", dist.Normal(zeros, prior.mean_scale).to_event(1))}
    if noise:
        out["sigma"] = pyro.sample(f"{prefix}sigma", noise_prior(prior))
    if prior.covariance == "lowrank":
        r = prior.eff_rank
        factor = dist.Normal(torch.zeros(d, r, dtype=DTYPE), prior.factor_scale).to_event(2)
        out["W"] = pyro.sample(f"{prefix}W", factor)
    elif prior.covariance == "full" and d > 1:
        out["L"] = pyro.sample(f"{prefix}L", dist.LKJCholesky(d, torch.tensor(prior.lkj, dtype=DTYPE)))
    return out


def lowrank_log_prob(
    X: torch.Tensor, loc: torch.Tensor, cov_factor: torch.Tensor, cov_diag: torch.Tensor
) -> torch.Tensor:
    """log N(x_n | loc_k, W_k W_k^T + diag(D_k)) for every row and component: (N, K).

    The same density as ``dist.LowRankMultivariateNormal(loc, cov_factor, cov_diag).log_prob(X[:, None])``, by the
    Woodbury identity and the matrix determinant lemma written as a few (N x d)(d x K r) products, so its cost is
    O(N K d r) with no (N, K, d) intermediate. Shapes: X (N, d), loc (K, d), cov_factor (K, d, r), cov_diag (K, d).
    """
    K, d, r = cov_factor.shape
    inv = 1.0 / cov_diag
    quad = (X * X) @ inv.T - 2.0 * X @ (loc * inv).T + (loc * loc * inv).sum(-1)  # (N, K): x' D^-1 x terms
    A = cov_factor * inv[..., None]  # D^-1 W (K, d, r)
    cap = torch.eye(r, dtype=X.dtype) + cov_factor.transpose(-1, -2) @ A  # I + W' D^-1 W
    L = torch.linalg.cholesky(cap)
    proj = (X @ A.permute(1, 0, 2).reshape(d, K * r)).reshape(-1, K, r) - torch.einsum("kd,kdr->kr", loc, A)
    y = torch.linalg.solve_triangular(L, proj.permute(1, 2, 0), upper=False)  # (K, r, N)
    maha = (quad - (y * y).sum(-2).T).clamp_min(0.0)
    logdet = torch.log(cov_diag).sum(-1) + 2.0 * torch.log(torch.diagonal(L, dim1=-2, dim2=-1)).sum(-1)
    return -0.5 * (maha + logdet + d * _LOG_2PI)


def _diag_log_prob(X, loc, var):
    inv = 1.0 / var
    quad = (X * X) @ inv.T - 2.0 * X @ (loc * inv).T + (loc * loc * inv).sum(-1)
    return -0.5 * (quad.clamp_min(0.0) + torch.log(var).sum(-1) + X.shape[-1] * _LOG_2PI)


def _full_log_prob(X, loc, scale_tril):
    out = []
    for k in range(loc.shape[0]):  # one component at a time: no (K, d, N) intermediate
        y = torch.linalg.solve_triangular(scale_tril[k], (X - loc[k]).T, upper=False)
        logdet = 2.0 * torch.log(torch.diagonal(scale_tril[k])).sum()
        out.append(-0.5 * ((y * y).sum(0) + logdet + X.shape[-1] * _LOG_2PI))
    return torch.stack(out, dim=-1)


def component_log_prob(X: torch.Tensor, comps: dict[str, torch.Tensor], prior: ComponentPrior) -> torch.Tensor:
    """log N(x_n | component) for components of any batch shape B: returns (*B, N).

    ``comps`` holds the sites of :func:`sample_components` (``mu`` (*B, d), ...). The diagonal gets
    ``prior.noise_floor ** 2 + prior.jitter`` added (the resolution floor and the numerical one).
    """
    mu = comps["mu"]
    batch, d = mu.shape[:-1], mu.shape[-1]
    mu2 = mu.reshape(-1, d)
    var = comps["sigma"].reshape(-1, d) ** 2 + (prior.noise_floor**2 + prior.jitter)
    if prior.covariance == "lowrank":
        W = comps["W"].reshape(-1, d, comps["W"].shape[-1])
        ll = lowrank_log_prob(X, mu2, W, var)
    elif prior.covariance == "full" and d > 1:
        Lc = comps["L"].reshape(-1, d, d)
        # Sigma = diag(s) Lc Lc' diag(s) + jitter I: the jitter enters through s, so the factor stays triangular
        s = torch.sqrt(var)
        ll = _full_log_prob(X, mu2, s[..., :, None] * Lc)
    else:
        ll = _diag_log_prob(X, mu2, var)
    return ll.T.reshape(*batch, X.shape[0])


def init_components(
    X: np.ndarray,
    labels: np.ndarray,
    K: int,
    prior: ComponentPrior,
    rng: np.random.Generator,
    weight: np.ndarray | None = None,
) -> tuple[dict[str, torch.Tensor], np.ndarray, np.ndarray]:
    """Initial values of K components from a hard clustering of the (standardised) rows of ``X``.

    Clusters become components in decreasing (weighted) size; each gets its mean and, from its covariance, the r
    leading principal directions (W = U_r sqrt(lambda_r - s^2)) and the residual per-column sd, floored at a tenth
    of the prior median. Components beyond the clusters start at the data's mean and spread with a tiny factor.
    Returns (site values, component masses, the cluster label of each used component), masses in component order
    (for the sticks). ``X`` may have no rows (every component then starts empty).
    """
    N, d = X.shape
    w = np.ones(N) if weight is None else np.asarray(weight, dtype=float)
    labels = np.asarray(labels)
    uniq = np.unique(labels)
    mass = np.array([w[labels == u].sum() for u in uniq])
    order = uniq[np.argsort(-mass, kind="stable")][:K]
    r = prior.eff_rank
    floor = (0.1 * prior.noise_scale) ** 2
    # empty components start wide and central (the data's own mean and spread), so they explain nothing better
    # than the clusters do and only take rows the clusters fit badly
    centre = X.mean(axis=0) if N else np.zeros(d)
    spread = X.std(axis=0) if N > 1 else np.ones(d)
    mu = centre + rng.normal(0.0, 1e-2, size=(K, d)) * np.maximum(spread, 1e-3)
    sigma = np.broadcast_to(np.maximum(spread, prior.noise_scale), (K, d)).copy()
    W = rng.normal(0.0, 1e-3, size=(K, d, r))
    L = np.broadcast_to(np.eye(d), (K, d, d)).copy()
    masses = np.zeros(K)
    for j, u in enumerate(order):
        rows = labels == u
        wj = w[rows]
        Y = X[rows]
        masses[j] = wj.sum()
        m = np.average(Y, axis=0, weights=wj)
        mu[j] = m
        if rows.sum() < 2:
            continue
        wn = wj / wj.sum() if wj.sum() > 0 else np.full(len(wj), 1.0 / len(wj))
        Yc = (Y - m) * np.sqrt(wn)[:, None]  # Yc' Yc = the weighted covariance
        var = (Yc * Yc).sum(0)
        diag = np.maximum(var, floor)
        if prior.covariance == "lowrank":
            U, ev = _top_directions(Yc, r, rng)
            rest = max(float(np.mean(var)) * 1e-3, floor)
            lam = np.maximum(ev - rest, 0.0)
            W[j] = U * np.sqrt(lam)
            diag = np.maximum(var - (W[j] ** 2).sum(1), floor)
        elif prior.covariance == "full" and d > 1:
            C = Yc.T @ Yc
            s = np.sqrt(diag)
            corr = C / np.outer(s, s) + 1e-3 * np.eye(d)
            corr = corr / np.sqrt(np.outer(np.diag(corr), np.diag(corr)))
            L[j] = np.linalg.cholesky(corr)
        sigma[j] = np.sqrt(diag)
    T = lambda a: torch.as_tensor(np.ascontiguousarray(a), dtype=DTYPE)  # noqa: E731
    values = {"mu": T(mu), "sigma": T(sigma)}
    if prior.covariance == "lowrank":
        values["W"] = T(W)
    elif prior.covariance == "full" and d > 1:
        values["L"] = T(L)
    return values, masses, order


def _top_directions(Yc: np.ndarray, r: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The r leading eigenvectors (d, r) and eigenvalues of Yc' Yc, without forming the d x d matrix when d is
    large (randomized SVD, O(n d r))."""
    n, d = Yc.shape
    if d <= 64 or n <= 64:
        ev, U = np.linalg.eigh(Yc.T @ Yc)
        return U[:, ::-1][:, :r], np.maximum(ev[::-1][:r], 0.0)
    from sklearn.utils.extmath import randomized_svd

    _, s, Vt = randomized_svd(Yc, n_components=r, n_iter=4, random_state=int(rng.integers(2**31)))
    return Vt.T, s**2


def initial_sticks(masses: np.ndarray, empty_share: float = 1e-3) -> torch.Tensor:
    """Sticks whose weights follow the cluster masses, with ``empty_share`` of the mass spread over empty ones."""
    K = len(masses)
    used = masses > 0
    w = np.where(used, masses / max(masses.sum(), 1e-12) * (1.0 - empty_share), 0.0)
    n_empty = int((~used).sum())
    if n_empty:
        w[~used] = empty_share / n_empty
    else:
        w = w / w.sum()
    return sticks_from_weights(torch.as_tensor(w, dtype=DTYPE)) if K > 1 else torch.zeros(0, dtype=DTYPE)


def kmeans_labels(X: np.ndarray, k: int, seed: int, max_rows: int = 5000, weight=None) -> np.ndarray:
    """k-means++ labels of the rows (fitted on at most ``max_rows`` of them, then every row assigned)."""
    from sklearn.cluster import KMeans
    from sklearn.exceptions import ConvergenceWarning

    N = len(X)
    k = int(max(1, min(k, N)))
    if k == 1:
        return np.zeros(N, dtype=int)
    rng = np.random.default_rng(seed)
    sub = rng.choice(N, size=max_rows, replace=False) if N > max_rows else np.arange(N)
    sw = None if weight is None else np.asarray(weight)[sub]
    km = KMeans(n_clusters=k, init="k-means++", n_init=1, random_state=int(seed) % (2**31))
    with warnings.catch_warnings():
        # fewer distinct rows than k (identical demos, a still robot): the clustering is exact, some centres repeat
        warnings.filterwarnings("ignore", message="Number of distinct clusters", category=ConvergenceWarning)
        km.fit(X[sub], sample_weight=sw)
    return km.predict(X).astype(int)


# -- the model -------------------------------------------------------------------------------------------------------


class fast_float:
    """Flush denormals to zero while the model runs: log-sum-exp over components that explain a row e^-700 times
    worse than the best produces subnormal floats, which are ~50x slower on x86 and change nothing."""

    def __enter__(self):
        self._was = torch.set_flush_denormal(True)
        return self

    def __exit__(self, *exc):
        torch.set_flush_denormal(False)
        return False
