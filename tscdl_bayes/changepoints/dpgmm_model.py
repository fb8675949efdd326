"""The DP Gaussian mixture over stacked windows as a Pyro model, and one restart of its SVI fit.

The model is the one :mod:`tscdl_bayes.changepoints.dpgmm` describes (Algorithm 1, steps 4-8): truncated
stick-breaking weights (alpha fixed or ~ Gamma), K components from the priors of
:mod:`tscdl_bayes.inference.mixture_components` (a residual sd per component, or one shared by all with
``noise = "shared"``), the assignments z enumerated, and each row's marginal likelihood raised to the tempering power.
A restart starts the guide from k-means (or the scikit-learn labels) and runs SVI (``inference.svi``).
"""

from __future__ import annotations


import numpy as np
import pyro
import pyro.distributions as dist
import torch
from pyro import poutine
from pyro.infer import config_enumerate
from pyro.infer.autoguide import init_to_median, init_to_value
from pyro.ops.indexing import Vindex

from tscdl_bayes.inference.mixture_components import (
    DTYPE,
    component_log_prob,
    fast_float,
    init_components,
    initial_sticks,
    kmeans_labels,
    noise_prior,
    sample_components,
)
from tscdl_bayes.inference.stickbreaking import stick_breaking_log_weights
from tscdl_bayes.inference.svi import SVIFit, auto_guide, guide_posterior, make_elbo, run_svi

__all__ = ["dpgmm_model", "fit_restart"]


def dpgmm_model(X, K, prior, alpha, alpha_prior, subsample_size, tempering, noise="component", pool_sd=0.3):
    """The generative model (``changepoints/dpgmm.py``, module docstring); z is enumerated (callers apply
    ``config_enumerate``). ``noise``: ``component`` (sigma_k from the prior), ``shared`` (one sigma for all) or
    ``pooled`` (sigma_k ~ LogNormal(log sigma_pool, pool_sd) around a shared level sigma_pool from the prior)."""
    N = X.shape[0]
    if noise == "shared":  # one residual sd per column for every component (outside the component plate)
        sigma = pyro.sample("sigma", noise_prior(prior))
    elif noise == "pooled":
        pool = pyro.sample("sigma_pool", noise_prior(prior))
    if alpha_prior is not None:
        shape, rate = (torch.tensor(float(v), dtype=DTYPE) for v in alpha_prior)
        a = pyro.sample("alpha", dist.Gamma(shape, rate))
    else:
        a = torch.tensor(alpha, dtype=DTYPE)
    if K > 1:
        with pyro.plate("sticks", K - 1):
            beta = pyro.sample("beta", dist.Beta(torch.ones((), dtype=DTYPE), a))
        log_pi = stick_breaking_log_weights(beta)
    else:
        log_pi = torch.zeros(1, dtype=DTYPE)
    with pyro.plate("component", K):
        comps = sample_components(prior, noise=noise == "component")
        if noise == "pooled":
            comps["sigma"] = pyro.sample("sigma", dist.LogNormal(torch.log(pool), pool_sd).to_event(1))
    if noise == "shared":
        comps["sigma"] = sigma.expand(K, prior.dim)
    with pyro.plate("data", N, subsample_size=subsample_size) as idx, poutine.scale(scale=tempering):
        ll = component_log_prob(X[idx], comps, prior)  # (K, B)
        z = pyro.sample("z", dist.Categorical(logits=log_pi))
        pyro.factor("x", Vindex(ll)[z, torch.arange(len(idx))])


_INIT_SHIFTS = [0, 1, -1, 2, -2, 3, -3]  # restart r starts k-means at k0 + _INIT_SHIFTS[r % 7] components


def fit_restart(r: int, seed: int, est, Xs: np.ndarray, K: int, k0: int, sk_labels,
                sub, tau: float, alpha_prior) -> SVIFit:
    """Restart ``r`` of :meth:`BayesDPGMM.fit`, a job of its own (``inference.svi.best_of``): initialise from
    k-means (``k0`` shifted by the restart) or the scikit-learn labels, run SVI, keep a copy of the guide."""
    pyro.set_rng_seed(seed)
    rng = np.random.default_rng(seed)
    if sk_labels is not None:
        labels = sk_labels
    else:
        k = k0 if est.init_components else int(np.clip(k0 + _INIT_SHIFTS[r % len(_INIT_SHIFTS)], 1, K))
        labels = kmeans_labels(Xs, k, seed)
    values, masses, _ = init_components(Xs, labels, K, est.prior_, rng)
    if est.noise in ("shared", "pooled"):  # the mass-weighted rms of the clusters' residual sds
        w = torch.as_tensor(masses / max(masses.sum(), 1e-12), dtype=DTYPE)[:, None]
        level = torch.sqrt((w * values["sigma"] ** 2).sum(0))
        if est.noise == "shared":
            values["sigma"] = level
        else:
            values["sigma_pool"] = level
    if K > 1:
        values["beta"] = initial_sticks(masses)
    if alpha_prior is not None:
        values["alpha"] = torch.tensor(float(est.alpha), dtype=DTYPE)
    model = config_enumerate(
        lambda X: dpgmm_model(X, K, est.prior_, est.alpha, alpha_prior, sub, tau, est.noise, est.pool_sd),
        default="parallel",
    )
    guide = auto_guide(model, ["z"], est.guide, init_to_value(values=values, fallback=init_to_median), est.init_scale)
    with fast_float():
        fit = run_svi(
            model, guide, torch.as_tensor(Xs, dtype=DTYPE), loss=make_elbo(1, jit=est.jit), num_steps=est.num_steps,
            lr=est.lr, lr_final=est.lr_final, min_steps=est.min_steps, rtol=est.tol,
            desc=f"bayes-dpgmm restart {r + 1}", progress=est.progress, warn=False, seed=seed,
        )
    fit.params = {}  # the guide copy is what we keep
    fit.state = guide_posterior(guide)
    return fit
