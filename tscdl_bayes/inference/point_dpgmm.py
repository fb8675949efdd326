"""The point-estimate DP-GMM: scikit-learn's ``BayesianGaussianMixture`` with priors that let it prune.

The original code used ``sklearn.mixture.DPGMM``, which no longer exists; its successor is
``BayesianGaussianMixture(weight_concentration_prior_type="dirichlet_process")`` (a truncated stick-breaking
variational DP mixture). With full covariance and scikit-learn's default priors (Wishart degrees of freedom = d,
covariance prior = the data covariance) every component can shrink its covariance around a few points, so unused
components are not pruned and a smooth trajectory is cut into many tiny pieces. Two priors fix that, both exposed:

- ``dof_prior``: the Wishart degrees of freedom; a larger value (default ``d + dof_extra``) makes components keep
  the prior's covariance shape unless the data insist;
- ``cov_prior_scale``: the prior covariance is ``cov_prior_scale**2`` times the per-dimension data variance
  (diagonal), so the expected component width is a fixed fraction of the data's spread, whatever the units.

Used for the paper's point estimate at both of its mixture steps: the change points over stacked windows
(``changepoints/point.py``, Algorithm 1 steps 4-8) and the nested transition-state clustering
(``transitions/clustering.py``, steps 9-13), and to group transitions into events (``transitions/events.py``).
The Pyro mixtures' building blocks are in :mod:`tscdl_bayes.inference.mixture_components`.
"""

from __future__ import annotations

import copy
import warnings
from dataclasses import dataclass

import numpy as np
from sklearn.exceptions import ConvergenceWarning as SkConvergenceWarning
from sklearn.mixture import BayesianGaussianMixture

__all__ = ["DPGMMSettings", "fit_dpgmm", "rescale_mixture", "relabel_by_order"]


@dataclass
class DPGMMSettings:
    """Priors and truncation of one scikit-learn DP-GMM (all exposed in the model presets).

    ``covariance_type`` is a scikit-learn type or ``auto``: full when there are at least 10 points per dimension,
    else diagonal (transition states are few — about one per demo and cluster — and up to ~140-d, where a full
    covariance per component cannot be estimated and every point becomes its own cluster)."""

    truncation: int = 20
    alpha: float = 1.0
    covariance_type: str = "full"
    dof_extra: float = 10.0
    cov_prior_scale: float = 0.1
    mean_precision_prior: float = 1.0
    max_iter: int = 500
    n_init: int = 1
    tol: float = 1e-4
    reg_covar: float = 1e-6
    init_params: str = "k-means++"


def fit_dpgmm(
    X: np.ndarray, settings: DPGMMSettings, random_state: int | None = 0, reference_var: np.ndarray | None = None,
    init: BayesianGaussianMixture | None = None,
) -> tuple[np.ndarray, BayesianGaussianMixture, bool]:
    """Fit a DP-GMM to the rows of ``X``; return (hard labels, fitted mixture, converged).

    The covariance prior is ``cov_prior_scale**2`` times ``reference_var`` (default: the per-column variance of
    ``X``). A nested level passes the variance of the whole set, so that a subset's prior width is not shrunk to
    the subset's own spread (which would split every subset again).

    The truncation is capped at the number of rows; with one row, or rows that are all identical, every row is
    one cluster (a mixture cannot be fitted and there is nothing to split).

    ``init``: a mixture fitted to similar data (the full fit, for a jackknife fold) whose variational parameters
    start the iterations instead of k-means++ and ``n_init`` restarts (scikit-learn's ``warm_start``); ignored when
    its truncation or covariance type differs from this fit's.

    Its lower bound is not carried over (it was computed on other data): the first iteration never counts as
    converged, so a warm fit runs at least two. For a jackknife fold, pass the full fit's mixture in this fit's
    standardisation (:func:`rescale_mixture`): its first E-step then gives every row the responsibilities the
    full fit gave it, and the EM starts at the full data's fixed point, one demo away from the fold's.
    """
    X = np.asarray(X, dtype=float)
    n, d = X.shape
    if n == 0:
        return np.zeros(0, dtype=int), None, True
    own = X.var(axis=0)
    if n == 1 or np.all(own <= 1e-12):
        return np.zeros(n, dtype=int), None, True
    spread = own if reference_var is None else np.asarray(reference_var, dtype=float)
    spread = np.where(spread > 1e-12, spread, max(float(spread.max()), 1e-12) * 1e-3)
    k = int(min(settings.truncation, n))
    covariance_type = settings.covariance_type
    if covariance_type == "auto":  # a full covariance needs many more points than dimensions
        covariance_type = "full" if n >= 10 * d else "diag"
    cov_prior = settings.cov_prior_scale**2 * spread
    if covariance_type in ("full", "tied"):
        covariance_prior = np.diag(cov_prior)
    elif covariance_type == "diag":
        covariance_prior = cov_prior
    else:  # spherical
        covariance_prior = float(cov_prior.mean())
    gm = BayesianGaussianMixture(
        n_components=k,
        covariance_type=covariance_type,
        weight_concentration_prior_type="dirichlet_process",
        weight_concentration_prior=settings.alpha,
        degrees_of_freedom_prior=d + settings.dof_extra,
        covariance_prior=covariance_prior,
        mean_precision_prior=settings.mean_precision_prior,
        max_iter=settings.max_iter,
        n_init=settings.n_init,
        tol=settings.tol,
        reg_covar=settings.reg_covar,
        init_params=settings.init_params,
        random_state=random_state,
    )
    if init is not None and init.n_components == k and init.covariance_type == covariance_type \
            and init.means_.shape[1] == d:
        for attr in ("weight_concentration_", "mean_precision_", "means_", "degrees_of_freedom_", "covariances_",
                     "precisions_cholesky_"):
            setattr(gm, attr, copy.deepcopy(getattr(init, attr)))
        gm.converged_, gm.lower_bound_ = False, -np.inf
        gm.warm_start = True
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SkConvergenceWarning)
        labels = gm.fit_predict(X)
    return labels.astype(int), gm, bool(gm.converged_)


def rescale_mixture(gm: BayesianGaussianMixture, scale: np.ndarray, shift: np.ndarray) -> BayesianGaussianMixture:
    """A copy of ``gm`` for data mapped column by column as x' = scale * x + shift (a change of standardisation):
    means move, covariances become D Sigma D and precision Cholesky factors D^-1 L (D = diag(scale)); weights and
    Wishart degrees of freedom stay. Every row then gets the same responsibilities as before the map (the
    Jacobian is common to all components). ``spherical`` cannot hold a per-column scale: returned as it is."""
    out = copy.deepcopy(gm)
    scale = np.asarray(scale, dtype=float)
    shift = np.asarray(shift, dtype=float)
    kind = gm.covariance_type
    if kind == "spherical":
        return out
    out.means_ = gm.means_ * scale + shift
    if kind == "full":
        out.covariances_ = gm.covariances_ * scale[None, :, None] * scale[None, None, :]
        out.precisions_cholesky_ = gm.precisions_cholesky_ / scale[None, :, None]
    elif kind == "tied":
        out.covariances_ = gm.covariances_ * scale[:, None] * scale[None, :]
        out.precisions_cholesky_ = gm.precisions_cholesky_ / scale[:, None]
    else:  # diag
        out.covariances_ = gm.covariances_ * scale**2
        out.precisions_cholesky_ = gm.precisions_cholesky_ / scale
    return out


def relabel_by_order(labels: np.ndarray, key: np.ndarray) -> tuple[np.ndarray, dict[int, int]]:
    """Renumber labels 0..m-1 by increasing mean ``key`` (e.g. relative time), so names read in task order."""
    labels = np.asarray(labels)
    uniq = np.unique(labels)
    means = [float(np.mean(key[labels == u])) for u in uniq]
    order = [u for _, u in sorted(zip(means, uniq))]
    mapping = {int(u): j for j, u in enumerate(order)}
    return np.array([mapping[int(v)] for v in labels], dtype=int), mapping
