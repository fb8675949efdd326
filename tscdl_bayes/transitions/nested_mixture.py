"""The nested transition-state mixture as a Pyro model, and one restart of its SVI fit.

The model is the one :mod:`tscdl_bayes.transitions.bayes_clustering` describes (Algorithm 1, steps 9-13): an outer
truncated DP mixture over one part of the candidates and, in each outer component, an inner one over the other part,
both assignments enumerated (equal candidate weights, under one ``poutine.scale``) or summed out in closed form
(unequal weights). A restart starts the guide from the point clustering's labels or k-means and runs SVI
(``inference.svi``).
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

from tscdl_bayes.inference.mixture_components import DTYPE, component_log_prob, fast_float, sample_components
from tscdl_bayes.inference.stickbreaking import stick_breaking_log_weights
from tscdl_bayes.inference.svi import SVIFit, auto_guide, guide_posterior, make_elbo, run_svi

__all__ = ["INIT_SHIFTS", "fit_restart", "log_pi", "nested_model"]


def log_pi(beta: torch.Tensor | None, K: int, batch: tuple[int, ...] = ()) -> torch.Tensor:
    """Log mixture weights from the sticks ``beta`` (stick-breaking); one weight, log 1, when K = 1."""
    if K == 1 or beta is None:
        return torch.zeros(batch + (1,), dtype=DTYPE)
    return stick_breaking_log_weights(beta)


def nested_model(A, B, K1, K2, prior_a, prior_b, alpha1, alpha2, scale, weight):
    """The model of ``transitions/bayes_clustering.py``'s module docstring. ``scale`` (float): equal weights,
    enumerated; ``weight`` (M,) tensor: unequal weights, the sums over assignments written out."""
    M = A.shape[0]
    beta1 = None
    if K1 > 1:
        with pyro.plate("outer_sticks", K1 - 1):
            beta1 = pyro.sample("outer_beta", dist.Beta(torch.ones((), dtype=DTYPE), torch.tensor(alpha1, dtype=DTYPE)))
    with pyro.plate("outer_component", K1):
        outer = sample_components(prior_a, "outer_")
    log_pi1 = log_pi(beta1, K1)
    ll_a = component_log_prob(A, outer, prior_a)  # (K1, M)
    if B is not None:
        beta2 = None
        with pyro.plate("inner_outer", K1, dim=-2):
            if K2 > 1:
                with pyro.plate("inner_sticks", K2 - 1, dim=-1):
                    beta2 = pyro.sample(
                        "inner_beta", dist.Beta(torch.ones((), dtype=DTYPE), torch.tensor(alpha2, dtype=DTYPE))
                    )
            with pyro.plate("inner_component", K2, dim=-1):
                inner = sample_components(prior_b, "inner_")
        log_pi2 = log_pi(beta2, K2, (K1,))  # (K1, K2)
        ll_b = component_log_prob(B, inner, prior_b)  # (K1, K2, M)
    if weight is not None:  # unequal weights: the exact marginal, written out
        joint = log_pi1[:, None] + ll_a
        if B is not None:
            joint = (joint[:, None, :] + log_pi2[..., None] + ll_b).reshape(-1, M)
        pyro.factor("obs", (weight * torch.logsumexp(joint, dim=0)).sum())
        return
    with pyro.plate("data", M), poutine.scale(scale=scale):
        ar = torch.arange(M)
        a = pyro.sample("outer_z", dist.Categorical(logits=log_pi1))
        pyro.factor("outer_obs", Vindex(ll_a)[a, ar])
        if B is not None:
            b = pyro.sample("inner_z", dist.Categorical(logits=Vindex(log_pi2)[a]))
            pyro.factor("inner_obs", Vindex(ll_b)[a, b, ar])


INIT_SHIFTS = [0, 1, -1, 2, -2]  # a k-means restart r starts at the DP's expected count + INIT_SHIFTS[r % 5]


def fit_restart(r: int, seed: int, est, As, Bs, w, n_eff: float, point_labels,
                equal: bool, scale: float, wt) -> SVIFit:
    """Restart ``r`` of :meth:`BayesNestedClusterer.fit`, a job of its own (``inference.svi.best_of``): the start
    (the point clustering's labels, or k-means at a shifted count), SVI, and a copy of the guide in ``state``."""
    K1, K2 = est.K1_, est.K2_
    model = config_enumerate(
        lambda A_, *B_: nested_model(
            A_, B_[0] if B_ else None, K1, K2, est.prior_a_, est.prior_b_, est.alpha1, est.alpha2, scale, wt
        ),
        default="parallel",
    )
    At = torch.as_tensor(As, dtype=DTYPE)
    data = (At,) if Bs is None else (At, torch.as_tensor(Bs, dtype=DTYPE))
    pyro.set_rng_seed(seed)
    rng = np.random.default_rng(seed)
    use_point = est.init == "point" or (est.init == "auto" and r == 0)
    values = est._init_values(As, Bs, w, n_eff, r - (est.init == "auto"), INIT_SHIFTS, seed, rng,
                              point_labels if use_point else None)
    guide = auto_guide(model, ["outer_z", "inner_z"], est.guide,
                       init_to_value(values=values, fallback=init_to_median), est.init_scale)
    # equal weights: assignments enumerated; unequal: summed out in closed form, no discrete site left
    loss = make_elbo(2, enumerated=equal, jit=est.jit)
    with fast_float():
        fit = run_svi(
            model, guide, *data, loss=loss, num_steps=est.num_steps,
            lr=est.lr, lr_final=est.lr_final, min_steps=est.min_steps, rtol=est.tol,
            desc=f"nested clustering restart {r + 1}", progress=est.progress, warn=False, seed=seed,
        )
    fit.params = {}
    fit.state = guide_posterior(guide)
    return fit
