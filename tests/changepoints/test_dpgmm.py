"""The Pyro DP mixture over stacked windows: likelihood blocks against torch/Pyro, the enumerated model against a
brute-force marginal, and the posterior's behaviour on the paper's synthetic task."""

from __future__ import annotations

import dataclasses
import pickle
import warnings

import numpy as np
import pyro
import pyro.distributions as dist
import pytest
import torch
from pyro.infer import TraceEnum_ELBO, config_enumerate

from tscdl_bayes.changepoints.dpgmm import BayesDPGMM
from tscdl_bayes.changepoints.dpgmm_model import dpgmm_model
from tscdl_bayes.inference.mixture_components import ComponentPrior, component_log_prob, lowrank_log_prob
from tscdl_bayes.data.synthetic import synthesize
from tscdl_bayes.inference.stickbreaking import stick_breaking_log_weights
from tscdl_bayes.inference.svi import ConvergenceWarning
from tscdl_bayes.states import StateSpace, build_states

FAST = dict(num_steps=200, restarts=1, random_state=0)


def merge_close(frames: np.ndarray, min_gap: int) -> np.ndarray:
    """Keep the last of every run of sorted frames whose gaps are < ``min_gap`` (collect_candidates' rule)."""
    frames = np.asarray(frames)
    if min_gap <= 1 or len(frames) < 2:
        return frames
    return frames[np.append(np.diff(frames) >= min_gap, True)]


@pytest.fixture(scope="module")
def task():
    return synthesize(4, seed=0)


@pytest.fixture(scope="module")
def space(task):
    return build_states(task.demos, "K")


@pytest.fixture(scope="module")
def fitted(space):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return BayesDPGMM(truncation=12, **FAST).fit(space)


# -- likelihood blocks -------------------------------------------------------------------------------------------------
def test_lowrank_log_prob_matches_torch():
    g = torch.Generator().manual_seed(0)
    X = torch.randn(7, 5, generator=g, dtype=torch.float64)
    loc = torch.randn(3, 5, generator=g, dtype=torch.float64)
    W = torch.randn(3, 5, 2, generator=g, dtype=torch.float64)
    D = torch.rand(3, 5, generator=g, dtype=torch.float64) + 0.1
    ref = dist.LowRankMultivariateNormal(loc, W, D).log_prob(X[:, None, :])
    np.testing.assert_allclose(lowrank_log_prob(X, loc, W, D).numpy(), ref.numpy(), rtol=1e-10)


@pytest.mark.parametrize("covariance", ["diagonal", "full", "lowrank"])
def test_component_log_prob_matches_torch_for_batched_components(covariance):
    g = torch.Generator().manual_seed(1)
    d = 4
    prior = ComponentPrior(dim=d, covariance=covariance, rank=2, jitter=0.0)
    comps = {"mu": torch.randn(2, 3, d, generator=g, dtype=torch.float64),
             "sigma": torch.rand(2, 3, d, generator=g, dtype=torch.float64) + 0.2}
    if covariance == "lowrank":
        comps["W"] = torch.randn(2, 3, d, 2, generator=g, dtype=torch.float64)
        cov = comps["W"] @ comps["W"].transpose(-1, -2) + torch.diag_embed(comps["sigma"] ** 2)
    elif covariance == "full":
        comps["L"] = dist.LKJCholesky(d, 1.0).sample((2, 3)).double()
        s = comps["sigma"]
        tril = s[..., :, None] * comps["L"]
        cov = tril @ tril.transpose(-1, -2)
    else:
        cov = torch.diag_embed(comps["sigma"] ** 2)
    X = torch.randn(6, d, generator=g, dtype=torch.float64)
    ref = dist.MultivariateNormal(comps["mu"], covariance_matrix=cov).log_prob(X[:, None, None, :])  # (6, 2, 3)
    out = component_log_prob(X, comps, prior)  # (2, 3, 6)
    np.testing.assert_allclose(out.numpy(), ref.permute(1, 2, 0).numpy(), rtol=1e-9)


def test_enumerated_elbo_equals_the_brute_force_marginal():
    """With a point guide, TraceEnum_ELBO's loss is -(log prior + sum_n log sum_k pi_k N(x_n | k))."""
    g = torch.Generator().manual_seed(2)
    X = torch.randn(9, 3, generator=g, dtype=torch.float64)
    K = 3
    prior = ComponentPrior(dim=3, covariance="lowrank", rank=1)
    values = {
        "beta": torch.tensor([0.4, 0.7], dtype=torch.float64),
        "mu": torch.randn(K, 3, generator=g, dtype=torch.float64),
        "sigma": torch.rand(K, 3, generator=g, dtype=torch.float64) + 0.5,
        "W": torch.randn(K, 3, 1, generator=g, dtype=torch.float64),
    }
    model = config_enumerate(lambda X: dpgmm_model(X, K, prior, 1.0, None, None, 0.5), default="parallel")

    def guide(X):
        with pyro.plate("sticks", K - 1):
            pyro.sample("beta", dist.Delta(values["beta"]))
        with pyro.plate("component", K):
            for name, event in (("mu", 1), ("sigma", 1), ("W", 2)):
                pyro.sample(name, dist.Delta(values[name], event_dim=event))

    loss = TraceEnum_ELBO(max_plate_nesting=1).loss(model, guide, X)
    comps = {k: values[k] for k in ("mu", "sigma", "W")}
    ll = component_log_prob(X, comps, prior).T + stick_breaking_log_weights(values["beta"])
    log_prior = (
        dist.Beta(1.0, 1.0).log_prob(values["beta"]).sum()
        + dist.Normal(0.0, prior.mean_scale).log_prob(values["mu"]).sum()
        + dist.LogNormal(np.log(prior.noise_scale), prior.noise_sd).log_prob(values["sigma"]).sum()
        + dist.Normal(0.0, prior.factor_scale).log_prob(values["W"]).sum()
    )
    expected = -(log_prior + 0.5 * torch.logsumexp(ll, -1).sum())  # tempering 0.5 scales the data term
    assert loss == pytest.approx(float(expected), rel=1e-7)


# -- the synthetic task ------------------------------------------------------------------------------------------------
def test_change_points_sit_on_the_true_transitions(fitted, space, task):
    post = fitted.posterior(space, n_draws=40, seed=0)
    assert post.n_draws == 40 and post.n_regimes == 12
    for i, demo_id in enumerate(space.ids):
        truth = task.truth[demo_id]
        frames, path = post.frames[i], post.map_path[i]
        assert np.array_equal(frames, np.arange(1, len(space.states[i]) - 1))  # Windows.t of the centred window
        # a window straddles a boundary for w - 1 rows and may get a short regime of its own: change points of
        # one path closer than w + 1 frames are one transition (candidates.merge_close)
        cps = merge_close(frames[np.flatnonzero(path[:-1] != path[1:])], fitted.window + 1)
        assert len(cps) == len(truth), (demo_id, cps, truth)
        assert np.all(np.abs(cps - truth) <= 2), (demo_id, cps, truth)
        p = post.p_transition[i]
        assert p.shape == (len(frames) - 1,) and np.all((p >= 0) & (p <= 1))
        for t in truth:  # p_transition peaks at each true transition ...
            near = (frames[:-1] >= t - 3) & (frames[:-1] <= t + 1)
            assert p[near].max() > 0.9
        far = np.min(np.abs(frames[:-1, None] - truth[None, :]), axis=1) > 3
        assert p[far].max() < 0.1  # ... and stays low inside the segments


def test_unused_truncation_keeps_no_weight(fitted):
    w = np.sort(fitted.weights_)
    assert fitted.n_components_used_ < fitted.truncation_ - 2
    assert w[:3].sum() < 0.02  # at least three of the twelve components are left empty


def test_same_seed_gives_the_same_posterior(fitted, space):
    a = fitted.posterior(space, n_draws=10, seed=3)
    b = fitted.posterior(space, n_draws=10, seed=3)
    for i in range(a.n_demos):
        assert np.array_equal(a.paths[i], b.paths[i])
        np.testing.assert_array_equal(a.p_transition[i], b.p_transition[i])
        np.testing.assert_array_equal(a.marginals[i], b.marginals[i])


def test_fit_is_reproducible(space):
    kw = dict(truncation=6, num_steps=30, min_steps=100, restarts=1, random_state=5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        a = BayesDPGMM(**kw).fit(space)
        b = BayesDPGMM(**kw).fit(space)
    assert a.diagnostics_["elbo"] == b.diagnostics_["elbo"]


def test_pickled_model_decodes_new_demos_without_the_param_store(fitted, space):
    new = synthesize(2, seed=7, target_noise=True)
    new_space = space.transform(new.demos)
    blob = pickle.dumps(fitted)
    pyro.clear_param_store()
    loaded = pickle.loads(blob)
    a = loaded.posterior(new_space, n_draws=5, seed=1)
    b = fitted.posterior(new_space, n_draws=5, seed=1)
    assert a.n_demos == 2
    for i in range(2):
        assert np.array_equal(a.paths[i], b.paths[i])
        assert a.marginals[i].shape == (len(new_space.states[i]) - 2, 12)
        np.testing.assert_allclose(a.marginals[i].sum(1), 1.0)


def test_global_draws_and_diagnostics(fitted):
    g = fitted.global_draws(n_draws=7, seed=0)
    w, dims = g["weights"]
    assert w.shape == (7, 12) and dims == ("component",)
    np.testing.assert_allclose(w.sum(1), 1.0)
    assert g["mu"][0].shape[:2] == (7, 12) and g["mu"][1] == ("component", "feature")
    assert g["W"][0].shape[-1] == fitted.rank and g["W"][1] == ("component", "feature", "rank")
    assert "alpha" not in g
    d = fitted.diagnostics_
    assert len(d["elbo"]) == 1 and len(d["elbo"][0]) == d["steps"] and isinstance(d["converged"], bool)
    assert d["seconds"] > 0 and d["restart"] == 0


def test_options_run(space):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        for kw in (
            dict(covariance="diagonal", guide="map", subsample_size=64),
            dict(covariance="full", alpha_prior=(2.0, 2.0), init="sklearn", tempering=None, jit=False),
        ):
            m = BayesDPGMM(truncation=5, num_steps=20, min_steps=100, restarts=2, **kw).fit(space)
            post = m.posterior(space, n_draws=3, seed=0)
            assert all(np.all(np.isfinite(p)) for p in post.p_transition)
            assert len(m.diagnostics_["elbo"]) == 2
            if kw.get("alpha_prior"):
                assert m.global_draws(3)["alpha"][0].shape == (3,)


def test_shared_noise_is_one_residual_sd_per_column_for_every_component(space):
    """``noise="shared"``: sigma is one site of shape (d,), outside the component plate; the posterior, the
    exported globals and the joint-draw protocol work on it as on the per-component sigma."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        m = BayesDPGMM(truncation=5, num_steps=30, min_steps=100, restarts=2, noise="shared").fit(space)
    d = m.n_features_
    assert tuple(m.guide_.median()["sigma"].shape) == (d,)
    g = m.global_draws(4, seed=1)
    assert g["sigma"][0].shape == (4, d) and g["sigma"][1] == ("feature",)
    assert g["mu"][0].shape == (4, 5, d)
    post = m.posterior(space, n_draws=4, seed=1)
    assert all(np.all(np.isfinite(p)) for p in post.p_transition)
    win, X = m._rows(space)
    Xt = torch.as_tensor(m.scaler_.transform(X), dtype=torch.float64)
    gen = torch.Generator().manual_seed(int(np.random.SeedSequence(1).generate_state(1)[0]))
    m.guide_.sample(4, generator=gen)
    for s in range(4):  # draw s of the exported globals gives path s back
        p = torch.exp(m._log_resp(Xt, {k: torch.as_tensor(g[k][0][s]) for k in ("beta", "mu", "sigma", "W")}))
        path = torch.multinomial(p, 1, replacement=True, generator=gen)[:, 0].numpy()
        for i in range(len(space.ids)):
            np.testing.assert_array_equal(path[win.rows(i)], post.paths[i][s])


def test_scale_rows_false_fits_the_rows_in_their_own_units(space):
    """``scale_rows=False`` (simulation-based calibration's data are in the priors' units): the scaler is the
    identity, and the same rows stretched tenfold are fitted with other components, where z-scoring hides it."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        m = BayesDPGMM(truncation=5, num_steps=30, min_steps=100, restarts=1, scale_rows=False).fit(space)
        _, X = m._rows(space)
        np.testing.assert_array_equal(m.scaler_.transform(X), X)
        wide = dataclasses.replace(space, states=[x * 10.0 for x in space.states])
        mus = {}
        for scale in (True, False):
            for name, sp in (("as is", space), ("wide", wide)):
                fit = BayesDPGMM(truncation=5, num_steps=30, min_steps=100, restarts=1, scale_rows=scale).fit(sp)
                mus[scale, name] = fit.guide_.median()["mu"].numpy()
    np.testing.assert_allclose(mus[True, "as is"], mus[True, "wide"], atol=1e-6)
    assert not np.allclose(mus[False, "as is"], mus[False, "wide"], atol=1e-2)


def test_convergence_warning_when_the_step_limit_is_hit(space):
    with pytest.warns(ConvergenceWarning, match="step count is a budget"):
        m = BayesDPGMM(truncation=4, num_steps=5, min_steps=100, restarts=1).fit(space)
    # the reader of report.html gets the model's own reading of it, not the generic "raise num_steps"
    from tscdl_bayes.report.inspect import run_warnings
    from tscdl_bayes.result import SegmentationResult

    assert m.diagnostics_["converged"] is False and "budget" in m.diagnostics_["convergence_note"]
    res = SegmentationResult(model="bayes-dpgmm", settings={}, seed=0, demo_ids=["a"], n_frames=[3], transitions=[],
                             clusters=[], p_transition={}, regimes={"a": np.zeros(3, int)}, n_draws=1,
                             diagnostics={"changepoints": m.diagnostics_})
    assert any("did not converge: for bayes-dpgmm the step count is a budget" in w for w in run_warnings(res))


def test_constant_and_huge_columns_stay_finite():
    rng = np.random.default_rng(0)
    states = []
    for _ in range(3):
        t = np.arange(30.0)
        x = np.where(t < 15, t, 30 - t)[:, None] * np.array([[1.0, 0.0]]) + 0.01 * rng.normal(size=(30, 2))
        x[:, 1] = 4.0  # a constant column
        x = np.hstack([x, 1e9 * x[:, :1]])  # a column at a huge scale
        states.append(x)
    space = StateSpace(states, ["a", "b", "c"], "K", 3, 0, ["x", "c", "big"], np.zeros(3), np.ones(3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        m = BayesDPGMM(truncation=4, num_steps=40, min_steps=100, restarts=1, basis="raw").fit(space)
    assert all(np.isfinite(v) for v in m.diagnostics_["elbo"][0])
    post = m.posterior(space, n_draws=4, seed=0)
    for i in range(3):
        assert np.all(np.isfinite(post.marginals[i])) and np.all(np.isfinite(post.p_transition[i]))


def test_bad_parameters_are_input_errors(space):
    from tscdl_bayes.errors import InputError

    for kw in (dict(guide="laplace"), dict(init="random"), dict(covariance="banded"), dict(tempering=2.0),
               dict(noise="tied"), dict(noise_floor=-0.1)):
        with pytest.raises(InputError):
            BayesDPGMM(num_steps=2, restarts=1, **kw).fit(space)


def test_exported_globals_are_the_draws_behind_the_paths(fitted, space):
    """Draw s of global_draws is the draw posterior() sampled path s from: the responsibilities recomputed from the
    exported globals of each draw, sampled with the posterior's generator protocol, give every path back."""
    S, seed = 5, 4
    post = fitted.posterior(space, n_draws=S, seed=seed)
    g = fitted.global_draws(S, seed=seed)
    win, X = fitted._rows(space)
    Xt = torch.as_tensor(fitted.scaler_.transform(X), dtype=torch.float64)
    gen = torch.Generator().manual_seed(int(np.random.SeedSequence(seed).generate_state(1)[0]))
    fitted.guide_.sample(S, generator=gen)  # posterior() draws the globals first, from this generator
    for s in range(S):
        draw = {k: torch.as_tensor(g[k][0][s]) for k in ("beta", "mu", "sigma", "W")}
        p = torch.exp(fitted._log_resp(Xt, draw))
        path = torch.multinomial(p, 1, replacement=True, generator=gen)[:, 0].numpy()
        for i in range(len(space.ids)):
            np.testing.assert_array_equal(path[win.rows(i)], post.paths[i][s])
    assert post.straddle == (0, 1)  # the centred window of 3: a change at c is one at frame c or c + 1


def test_noise_floor_bounds_a_shrinking_component():
    """With noise_floor f a component's variance is sigma^2 + f^2 (+ jitter): as sigma -> 0 its log-density at
    its own mean stays at that of N(0, f^2), where without the floor it grows like -log sigma."""
    X = torch.zeros(4, 3, dtype=torch.float64)
    out = {}
    for floor in (0.0, 0.1):
        prior = ComponentPrior(dim=3, covariance="diagonal", noise_floor=floor, jitter=0.0)
        out[floor] = [float(component_log_prob(X, {"mu": torch.zeros(1, 3, dtype=torch.float64),
                                                   "sigma": torch.full((1, 3), s, dtype=torch.float64)}, prior)[0, 0])
                      for s in (1e-2, 1e-4, 1e-6)]
    assert out[0.0][2] > out[0.0][1] + 10 > out[0.0][0] + 20  # unbounded as sigma shrinks
    bound = float(dist.Normal(0.0, 0.1).log_prob(torch.tensor(0.0))) * 3
    np.testing.assert_allclose(out[0.1][1:], bound, rtol=1e-6)
    assert out[0.1][0] < bound


def test_pooled_noise_fits_and_exports_its_level(space):
    m = BayesDPGMM(truncation=5, num_steps=30, min_steps=100, restarts=1, noise="pooled", noise_floor=0.1).fit(space)
    g = m.global_draws(3, seed=0)
    assert g["sigma_pool"][0].shape == (3, m.n_features_) and g["sigma_pool"][1] == ("feature",)
    assert g["sigma"][0].shape == (3, 5, m.n_features_)
    post = m.posterior(space, n_draws=4, seed=0)
    assert all(np.all(np.isfinite(p)) for p in post.marginals)


def test_noise_floor_stops_sigma_shrinking_on_noise_free_rows(space):
    """Noise-free rows on a line: without the floor the regimes' sigma_k shrink towards the jitter (the likelihood
    grows without bound, the ELBO keeps climbing); with it the likelihood stops rewarding sigma_k below the floor
    and the prior holds it up."""
    low = {}
    for floor in (0.0, 0.1):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            m = BayesDPGMM(num_steps=400, restarts=1, noise_floor=floor).fit(space)
        sigma = m.guide_.median()["sigma"].numpy()
        low[floor] = float(sigma[m.weights_ > 0.05].min())
    assert low[0.0] < 0.01 < low[0.1], low
