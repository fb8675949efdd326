"""A jackknife fold of the AR-HMM warm-started from the full fit: the parameters map exactly into the fold's
standardisation, and the fold runs one restart from them (``warm_start = false``: every restart, cold)."""

from __future__ import annotations

import numpy as np
import pytest

from tscdl_bayes.changepoints.arhmm import ARHMM
from tscdl_bayes.data.demo import DemoSet
from tscdl_bayes.data.synthetic_slds import make_slds
from tscdl_bayes.states import build_states

KW = {"n_regimes": 4, "restarts": 2, "num_steps": 120, "min_steps": 100, "progress": False, "random_state": 0}


@pytest.fixture(scope="module")
def fitted():
    task = make_slds(5, n_regimes=3, dim=3, n_switches=2, noise=0.1, seed=1)
    demos = DemoSet(list(task.demos))
    full_space = build_states(demos, "K")
    full = ARHMM(**KW).fit(full_space)
    fold_space = build_states(demos.without(0), "K")
    assert not np.allclose(fold_space.mean, full_space.mean)  # the fold standardises on its own demos
    return full, full_space, fold_space


def test_the_full_fit_maps_exactly_into_the_folds_units(fitted):
    full, full_space, fold_space = fitted
    values, init = ARHMM(**KW).warm_start_from(full)._warm_values(fold_space)
    assert init is full.init_
    p = {k: v.numpy() for k, v in full.params_.items()}
    rng = np.random.default_rng(0)
    raw = rng.normal(size=(20, full_space.dim)) * full_space.scale + full_space.mean
    x_full = (raw - full_space.mean) / full_space.scale
    x_fold = (raw - fold_space.mean) / fold_space.scale
    for k in range(p["A_loc"].shape[0]):  # every regime predicts the same raw next step and the same raw noise
        want = full_space.mean + full_space.scale * (x_full @ p["A_loc"][k].T + p["b_loc"][k])
        got = fold_space.mean + fold_space.scale * (x_fold @ values["A_loc"][k].T + values["b_loc"][k])
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(fold_space.scale * np.exp(values["sd_loc"][k]),
                                   full_space.scale * np.exp(p["sd_loc"][k]), rtol=1e-9)
    np.testing.assert_allclose(values["P_conc"], p["P_conc"])  # the chain has no units


def test_a_fold_runs_one_restart_from_the_full_fit(fitted):
    full, _, fold_space = fitted
    warm = ARHMM(**KW).warm_start_from(full).fit(fold_space)
    assert warm.diagnostics_["warm_started"] and len(warm.diagnostics_["final_elbo"]) == 1
    assert not hasattr(warm, "_warm")  # used once: a refit of the same object starts cold
    cold = ARHMM(**{**KW, "warm_start": False}).warm_start_from(full).fit(fold_space)
    assert not cold.diagnostics_["warm_started"] and len(cold.diagnostics_["final_elbo"]) == KW["restarts"]
    # started at the full fit's optimum, the fold's ELBO is as good as the best cold restart's, within SVI's noise
    best = max(cold.diagnostics_["final_elbo"])
    assert warm.diagnostics_["final_elbo"][0] >= best - 1e-3 * abs(best)
