"""SVI plumbing: restarts keep the best finite ELBO, warn once, leave no parameters behind; a real fit converges."""

from __future__ import annotations

import warnings

import numpy as np
import pyro
import pyro.distributions as dist
import pytest
import torch
from pyro.infer.autoguide import init_to_median

from tscdl_bayes.inference.svi import ConvergenceWarning, SVIFit, auto_guide, best_of, make_elbo, run_svi


def _fake(r, seed, losses, converged=True):
    assert len(pyro.get_param_store()) == 0  # every restart starts from an empty store
    pyro.param("left_behind", torch.tensor(1.0))
    return SVIFit([losses[r]] * 30, converged, 30, 0.0, seed=seed, state=("restart", r))


def test_best_of_keeps_the_best_finite_restart_and_clears_the_store():
    best, fits = best_of(_fake, 4, seed=0, args=([5.0, float("nan"), 2.0, 3.0],))
    assert len(fits) == 4 and best.final_loss == 2.0
    assert best is fits[2] and best.state == ("restart", 2) and [f.restart for f in fits] == [0, 1, 2, 3]
    assert len(pyro.get_param_store()) == 0


def test_best_of_seeds_are_reproducible_and_distinct():
    _, a = best_of(_fake, 3, seed=7, args=([1.0, 2.0, 3.0],))
    _, b = best_of(_fake, 3, seed=7, args=([1.0, 2.0, 3.0],))
    assert [f.seed for f in a] == [f.seed for f in b]
    assert len({f.seed for f in a}) == 3


def test_best_of_warns_once_with_the_hint_when_the_best_did_not_converge():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        best_of(_fake, 2, seed=0, desc="toy", hint="raise num_steps", args=([4.0, 3.0], False))
    msgs = [str(w.message) for w in caught if issubclass(w.category, ConvergenceWarning)]
    assert len(msgs) == 1
    assert msgs[0].startswith("toy: the best of 2 restart(s) did not converge") and "raise num_steps" in msgs[0]


def _normal_model(x):
    mu = pyro.sample("mu", dist.Normal(0.0, 10.0))
    with pyro.plate("data", len(x)):
        pyro.sample("obs", dist.Normal(mu, 1.0), obs=x)


@pytest.mark.parametrize("kind", ["normal", "map"])
def test_run_svi_recovers_a_mean_and_says_it_converged(kind):
    x = torch.as_tensor(np.random.default_rng(0).normal(3.0, 1.0, size=200))
    pyro.clear_param_store()
    pyro.set_rng_seed(0)
    guide = auto_guide(_normal_model, [], kind, init_to_median)
    fit = run_svi(_normal_model, guide, x, loss=make_elbo(1, enumerated=False), num_steps=2000, lr=0.1,
                  lr_final=0.01, progress=False)
    assert fit.converged and fit.steps < 2000
    mu = guide.median()["mu"] if kind == "normal" else guide()["mu"]
    assert float(mu.detach()) == pytest.approx(float(x.mean()), abs=0.1)
    pyro.clear_param_store()
