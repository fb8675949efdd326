"""The latent-state SLDS: its switching Kalman filters against brute force over every regime path, funsor and the
AR-HMM limit; the model's plumbing (posterior contract, pickling, determinism, a small recovery)."""

from __future__ import annotations

import itertools
import math
import pickle
import warnings

import numpy as np
import pytest
import torch

from tscdl_bayes.changepoints.arhmm import ARHMM, Steps, first_step_logits, slds_emission
from tscdl_bayes.changepoints.slds import SLDS
from tscdl_bayes.changepoints.slds.inference import gpb2_filter, imm_filter, pairwise_chain
from tscdl_bayes.changepoints.slds.kalman import kalman_log_likelihood, kalman_update
from tscdl_bayes.data.synthetic_slds import make_slds
from tscdl_bayes.inference.hmm import hmm_smoother
from tscdl_bayes.states import build_states

DT = torch.float64


def _problem(K: int, r: float, seed: int, m: int = 2):
    """Rotational regimes (|eig| = 0.95) with offsets, sticky chain, sensor noise sd r."""
    g = torch.Generator().manual_seed(seed)
    angles = torch.rand(K, generator=g, dtype=DT)
    A = torch.stack([0.95 * torch.tensor([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]], dtype=DT)
                     for a in angles])
    b = 0.5 * torch.randn(K, m, generator=g, dtype=DT)
    Q = torch.diag_embed(0.1 * torch.rand(K, m, generator=g, dtype=DT) + 0.02)
    R = torch.full((m,), r**2, dtype=DT)
    P = torch.full((K, K), 0.2 / (K - 1), dtype=DT)
    P.fill_diagonal_(0.8)
    pi0 = torch.full((K,), 1.0 / K, dtype=DT)
    return pi0, P, A, b, Q, R


def _simulate(pi0, P, A, b, Q, R, T: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    first = first_step_logits(pi0, P).exp()
    z = int(torch.multinomial(first, 1, generator=g))
    s = torch.randn(A.shape[-1], generator=g, dtype=DT)
    ys = [s + R.sqrt() * torch.randn(len(R), generator=g, dtype=DT)]
    for t in range(T - 1):
        if t > 0:
            z = int(torch.multinomial(P[z], 1, generator=g))
        s = A[z] @ s + b[z] + torch.linalg.cholesky(Q[z]) @ torch.randn(len(s), generator=g, dtype=DT)
        ys.append(s + R.sqrt() * torch.randn(len(R), generator=g, dtype=DT))
    return torch.stack(ys)[None]  # (1, T, m)


def _brute_force(y, pi0, P, A, b, Q, R):
    """Exact log p(y) and p(z_t = k | y) by a Kalman filter on each of the K^(T-1) regime paths."""
    K, T = A.shape[0], y.shape[1]
    paths = torch.tensor(list(itertools.product(range(K), repeat=T - 1)))
    lf, lP = first_step_logits(pi0, P), P.log()
    log_prior = lf[paths[:, 0]] + lP[paths[:, :-1], paths[:, 1:]].sum(-1)
    log_joint = log_prior + kalman_log_likelihood(y[0], paths, A, b, Q, R)
    log_marginal = log_joint.logsumexp(0)
    w = (log_joint - log_marginal).exp()
    marginals = torch.stack([torch.stack([w[paths[:, t] == k].sum() for k in range(K)]) for t in range(T - 1)])
    return log_marginal, marginals


def _gpb2_posterior(y, pi0, P, A, b, Q, R):
    f = gpb2_filter(y, None, first_step_logits(pi0, P), P.log(), A, b, Q, R)
    init, trans, ll = pairwise_chain(first_step_logits(pi0, P), P.log(), f.first, f.pairwise)
    return f.log_marginal[0], hmm_smoother(init, trans, ll).smoothed[0]


def _imm_posterior(y, pi0, P, A, b, Q, R):
    f = imm_filter(y, None, first_step_logits(pi0, P), P.log(), A, b, Q, R)
    return f.log_marginal[0], hmm_smoother(first_step_logits(pi0, P), P.log(), f.emissions).smoothed[0]


CASES = [(K, r, seed) for K, r in ((2, 0.3), (3, 0.3), (2, 1.0), (3, 0.1)) for seed in range(4)]


def test_kalman_log_likelihood_is_the_joint_gaussian_density():
    """The brute-force reference itself: log p(y | z) equals the density of y under its joint Gaussian law."""
    pi0, P, A, b, Q, R = _problem(2, 0.3, 0)
    T, m = 5, 2
    path = torch.tensor([0, 1, 1, 0])
    y = _simulate(pi0, P, A, b, Q, R, T, 1)[0]
    # s = (s(0), w_0, ..., w_{T-2}) mapped linearly, plus offsets; y = s + v
    M = torch.zeros(T * m, T * m, dtype=DT)
    M[:m, :m] = torch.eye(m, dtype=DT)
    mu = torch.zeros(T * m, dtype=DT)
    for t in range(T - 1):
        k, now, nxt = path[t], slice(t * m, (t + 1) * m), slice((t + 1) * m, (t + 2) * m)
        M[nxt] = A[k] @ M[now]
        M[nxt, nxt] += torch.linalg.cholesky(Q[k])
        mu[nxt] = A[k] @ mu[now] + b[k]
    cov = M @ M.T + torch.diag(R.repeat(T))
    exact = torch.distributions.MultivariateNormal(mu, cov).log_prob(y.reshape(-1))
    assert float(kalman_log_likelihood(y, path, A, b, Q, R)) == pytest.approx(float(exact), abs=1e-9)


def test_sequential_and_joint_kalman_updates_agree():
    from tscdl_bayes.changepoints.slds.kalman import _kalman_update_joint

    g = torch.Generator().manual_seed(0)
    m, n = 3, 4
    L = torch.randn(m, m, generator=g, dtype=DT)
    mean, cov = torch.randn(m, generator=g, dtype=DT), L @ L.T + 0.1 * torch.eye(m, dtype=DT)
    C, d = torch.randn(n, m, generator=g, dtype=DT), torch.randn(n, generator=g, dtype=DT)
    y, R = torch.randn(n, generator=g, dtype=DT), torch.rand(n, generator=g, dtype=DT) + 0.1
    for a, b in zip(kalman_update(mean, cov, y, C, d, R), _kalman_update_joint(mean, cov, y, C, d, R)):
        assert torch.allclose(a, b, atol=1e-10)


def test_the_fast_imm_filter_is_the_direct_one_to_round_off():
    """imm_filter (moment vectors, batch last, mixing by one shared K x K product) against the per-regime
    _imm_filter_direct it replaced in the SVI: same emissions, log marginals and gradients, with padding, time blocks
    (count_from, one start distribution per block), a batch of globals and a learned emission C, d."""
    from tscdl_bayes.changepoints.slds.inference import _imm_filter_direct

    g = torch.Generator().manual_seed(3)
    D, T, K, m = 7, 9, 3, 2
    for n, lead in ((2, ()), (2, (2,)), (3, ())):
        A = (torch.eye(m, dtype=DT) + 0.1 * torch.randn(lead + (K, m, m), generator=g, dtype=DT)).requires_grad_()
        b = (0.3 * torch.randn(lead + (K, m), generator=g, dtype=DT)).requires_grad_()
        L = 0.3 * torch.randn(lead + (K, m, m), generator=g, dtype=DT)
        Q = (L @ L.transpose(-1, -2) + 0.05 * torch.eye(m, dtype=DT)).requires_grad_()
        R = (0.05 + 0.1 * torch.rand(lead + (n,), generator=g, dtype=DT)).requires_grad_()
        C = d = None
        if n != m:
            C = torch.randn(n, m, generator=g, dtype=DT).requires_grad_()
            d = torch.randn(n, generator=g, dtype=DT).requires_grad_()
        log_first = torch.randn(lead + (D, K), generator=g, dtype=DT)
        P = torch.rand(K, K, generator=g, dtype=DT) + 3.0 * torch.eye(K, dtype=DT)
        y = torch.cumsum(0.3 * torch.randn(D, T, n, generator=g, dtype=DT), 1)
        mask = torch.ones(D, T, dtype=torch.bool)
        mask[1, 5:] = False
        mask[4, 2:] = False
        count_from = torch.tensor([0, 2, 0, 3, 1, 0, 2])
        leaves = [A, b, Q, R] + ([] if C is None else [C, d])
        out = []
        for fn in (imm_filter, _imm_filter_direct):
            f = fn(y, mask, log_first, P.log(), A, b, Q, R, C, d, first_per_demo=True, count_from=count_from)
            grads = list(torch.autograd.grad(f.log_marginal.sum() + (f.emissions * 0.1).sum(), leaves))
            out.append((f, grads))
        (fast, g_fast), (direct, g_direct) = out
        assert torch.allclose(fast.emissions, direct.emissions, atol=1e-11)
        assert torch.allclose(fast.log_marginal, direct.log_marginal, atol=1e-11)
        g_fast[2], g_direct[2] = [0.5 * (q + q.transpose(-1, -2)) for q in (g_fast[2], g_direct[2])]  # Q is symmetric:
        for a, c in zip(g_fast, g_direct):  # only its gradient's symmetric part reaches the parameters
            assert torch.allclose(a, c, atol=1e-9, rtol=1e-9)


def test_gpb2_and_imm_against_brute_force_on_tiny_problems():
    """K = 2-3, T = 8, data from the model: the moment-matched filters' log p(y) and regime marginals against the
    exact sums over all K^(T-1) paths. Stated tolerances (measured: GPB2 log p(y) within 0.012 nats, mean max-abs
    marginal error 0.05; IMM 0.09 nats and 0.09)."""
    errs = []
    for K, r, seed in CASES:
        prob = _problem(K, r, seed)
        y = _simulate(*prob, T=8, seed=100 + seed)
        exact_lm, exact_marg = _brute_force(y, *prob)
        g_lm, g_marg = _gpb2_posterior(y, *prob)
        i_lm, i_marg = _imm_posterior(y, *prob)
        errs.append([abs(float(g_lm - exact_lm)), float((g_marg - exact_marg).abs().max()),
                     abs(float(i_lm - exact_lm)), float((i_marg - exact_marg).abs().max())])
    errs = np.array(errs)
    assert errs[:, 0].max() < 0.03, errs[:, 0]
    assert errs[:, 2].max() < 0.15, errs[:, 2]
    assert errs[:, 1].mean() < 0.08 and errs[:, 1].max() < 0.35, errs[:, 1]
    assert errs[:, 3].mean() < 0.15, errs[:, 3]
    assert errs[:, 0].mean() < errs[:, 2].mean() and errs[:, 1].mean() < errs[:, 3].mean()  # why GPB2 smooths


def test_without_sensor_noise_the_slds_is_the_arhmm():
    """R -> 0: every Gaussian collapses onto y(t), and both filters' evidence tables become the AR-HMM's
    log N(y(t+1); A_k y(t) + b_k, Q_k), whatever the regime before the step; marginals are then exact."""
    pi0, P, A, b, Q, _ = _problem(3, 0.0, 2)
    R = torch.full((2,), 1e-12, dtype=DT)
    y = _simulate(pi0, P, A, b, Q, R, 7, 5)
    sd = Q.diagonal(dim1=-2, dim2=-1).sqrt()
    ar = slds_emission(y[:, :-1], A, b, sd, None, floor=0.0).log_prob(y[:, 1:].unsqueeze(-2))  # (1, T-1, K)
    f = imm_filter(y, None, first_step_logits(pi0, P), P.log(), A, b, Q, R)
    assert torch.allclose(f.emissions, ar, atol=1e-5)
    g = gpb2_filter(y, None, first_step_logits(pi0, P), P.log(), A, b, Q, R)
    assert torch.allclose(g.first, ar[:, 0], atol=1e-5)
    assert torch.allclose(g.pairwise, ar[:, 1:].unsqueeze(-2).expand_as(g.pairwise), atol=1e-5)
    exact_lm, exact_marg = _brute_force(y, pi0, P, A, b, Q, R)
    g_lm, g_marg = _gpb2_posterior(y, pi0, P, A, b, Q, R)
    assert float(g_lm) == pytest.approx(float(exact_lm), abs=1e-5)
    assert torch.allclose(g_marg, exact_marg, atol=1e-6)


def test_padding_leaves_each_demo_unchanged():
    prob = _problem(2, 0.3, 1)
    y_long = _simulate(*prob, T=8, seed=3)
    y_short = _simulate(*prob, T=5, seed=4)
    y = torch.cat([y_long, torch.cat([y_short, torch.zeros(1, 3, 2, dtype=DT)], 1)], 0)
    mask = torch.tensor([[True] * 8, [True] * 5 + [False] * 3])
    lf, lP = first_step_logits(prob[0], prob[1]), prob[1].log()
    for fn in (gpb2_filter, imm_filter):
        both = fn(y, mask, lf, lP, *prob[2:])
        alone = fn(y_short, None, lf, lP, *prob[2:])
        assert float(both.log_marginal[1]) == pytest.approx(float(alone.log_marginal[0]), abs=1e-10)
        assert float(both.log_marginal[0]) == pytest.approx(float(fn(y_long, None, lf, lP, *prob[2:]).log_marginal[0]),
                                                            abs=1e-10)


def _funsor_log_prob(y, pi0, P, A, b, Q, R, exact: bool):
    """log p(y) by funsor's SwitchingLinearHMM. Its class[0] is the regime before the first step (pi0, as in
    DiscreteHMM), class[t+1] drives step t, states are row vectors (y @ A'), and the first frame is not observed:
    it enters as the Kalman posterior of s(0) given y(0), whose evidence is added."""
    from funsor.pyro.hmm import SwitchingLinearHMM
    from pyro.distributions import MultivariateNormal as MVN

    K, m = A.shape[0], A.shape[-1]
    n = y.shape[1] - 1
    mean, cov, log_y0 = kalman_update(torch.zeros(m, dtype=DT), torch.eye(m, dtype=DT), y[0, 0], None, None, R)
    hmm = SwitchingLinearHMM(
        pi0.log(), MVN(mean.expand(K, m), cov.expand(K, m, m)),
        P.log().expand(n, K, K), A.transpose(-1, -2).expand(n, K, m, m), MVN(b.expand(n, K, m), Q.expand(n, K, m, m)),
        torch.eye(m, dtype=DT).expand(n, K, m, m), MVN(torch.zeros(n, K, m, dtype=DT), torch.diag_embed(R.expand(n, K, m))),
        exact=exact,
    )
    return hmm.log_prob(y[0, 1:]) + log_y0


def test_funsor_exact_is_the_brute_force_and_its_moment_matching_is_no_closer_than_gpb2():
    funsor = pytest.importorskip("funsor")
    funsor.set_backend("torch")
    mm_errs, g_errs = [], []
    default = torch.get_default_dtype()
    torch.set_default_dtype(DT)  # funsor builds some identity matrices in the default dtype
    try:
        _compare_with_funsor(mm_errs, g_errs)
    finally:
        torch.set_default_dtype(default)
    assert max(g_errs) < 0.03 and np.mean(g_errs) <= np.mean(mm_errs) + 1e-3, (g_errs, mm_errs)


def _compare_with_funsor(mm_errs, g_errs):
    for K, r, seed in CASES[:6]:
        prob = _problem(K, r, seed)
        y = _simulate(*prob, T=6, seed=100 + seed)
        exact_lm, _ = _brute_force(y, *prob)
        assert float(_funsor_log_prob(y, *prob, exact=True)) == pytest.approx(float(exact_lm), abs=1e-6)
        mm_errs.append(abs(float(_funsor_log_prob(y, *prob, exact=False) - exact_lm)))
        g_errs.append(abs(float(_gpb2_posterior(y, *prob)[0] - exact_lm)))


# -- the model ------------------------------------------------------------------------------------------------------
def _noisy_task(n_demos=3, seed=0):
    """The paper's synthetic task under its sensor-noise condition (variance 0.25 on every recorded coordinate)."""
    from tscdl_bayes.data.synthetic import synthesize

    return synthesize(n_demos, seed=seed, sensor_noise=0.25)


FAST = dict(n_regimes=6, a_scale=0.01, filter="imm", restarts=1, num_steps=150, min_steps=60, progress=False)


@pytest.fixture(scope="module")
def fitted():
    task = _noisy_task()
    space = build_states(task.demos, "K")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = SLDS(random_state=0, **FAST).fit(space)
    return task, space, model


def test_posterior_keeps_the_contract_and_finds_the_switch(fitted):
    task, space, model = fitted
    post = model.posterior(space, n_draws=8, seed=0)
    assert post.n_draws == 8 and post.n_regimes == FAST["n_regimes"]
    for i, x in enumerate(space.states):
        n = len(x) - 1
        assert list(post.frames[i]) == list(range(1, n + 1))
        assert post.paths[i].shape == (8, n) and post.marginals[i].shape == (n, FAST["n_regimes"])
        assert np.allclose(post.marginals[i].sum(1), 1.0)
        assert np.all((post.p_transition[i] >= 0) & (post.p_transition[i] <= 1))
        # every true transition carries P(transition) mass within +-3 frames; few transitions elsewhere
        truth = task.truth[task.demos.ids[i]]
        near = [post.p_transition[i][np.abs(post.frames[i][:-1] - t) <= 3].sum() for t in truth]
        assert min(near) >= 0.6, (truth, near)
        assert 3.0 <= post.p_transition[i].sum() <= 6.0
    g = model.global_draws(5, seed=0)
    assert g["obs_noise_sd"][0].shape == (5, 2) and g["obs_noise_sd"][1] == ("observed",)
    assert np.all(g["obs_noise_sd"][0] > 0)
    assert model.diagnostics_["inference"] == "svi" and np.isfinite(model.diagnostics_["final_elbo"][0])


def test_sensor_noise_is_learned_near_its_true_size(fitted):
    task, space, model = fitted
    r = np.exp(model.params_["r_loc"].numpy())
    # the recorded coordinates carry noise of sd 0.5 (variance 0.25), in standardised units 0.5 / sd(coordinate)
    raw = np.concatenate([d.kinematics for d in task.demos])
    true = 0.5 / raw.std(0)
    assert np.all(np.abs(np.log(r / true)) < np.log(1.5)), (r, true)


def test_pickles_and_is_deterministic(fitted):
    _, space, model = fitted
    clone = pickle.loads(pickle.dumps(model))
    a = model.posterior(space, n_draws=4, seed=3)
    b = clone.posterior(space, n_draws=4, seed=3)
    for pa, pb in zip(a.paths, b.paths):
        assert np.array_equal(pa, pb)
    assert type(clone).__module__ == "tscdl_bayes.changepoints.slds.model"


def test_the_shared_keywords_and_their_defaults_are_the_arhmms():
    """The SLDS declares only its own keywords; the rest, with their defaults, are the AR-HMM's (less its
    AR-HMM-only options), and get_params / clone round-trip them."""
    ours, theirs = SLDS.param_defaults(), ARHMM.param_defaults()
    shared = set(theirs) - set(SLDS._ARHMM_ONLY)
    assert shared <= set(ours) and not set(SLDS._ARHMM_ONLY) & set(ours)
    assert {k: ours[k] for k in shared - {"dtype"}} == {k: theirs[k] for k in shared - {"dtype"}}
    assert ours["dtype"] == "float64" and ours["filter"] == "imm"
    model = SLDS(n_regimes=4, rest=1.0, latent_dim=1, init_start="mixed")
    assert model.clone().get_params() == model.get_params() == SLDS(**model.get_params()).get_params()
    assert model.kappa_spread == 0.0 and model.substates == 1  # the AR-HMM-only options at their defaults
    for key in (*SLDS._ARHMM_ONLY, "bogus"):
        with pytest.raises(TypeError, match=key):
            SLDS(**{key: 1})


def test_new_demos_of_other_width_are_refused(fitted):
    _, _, model = fitted
    with pytest.raises(ValueError, match="2-d"):
        model.posterior(build_states(make_slds(2, dim=3, seed=0).demos, "K"), n_draws=1)


def test_bad_filter_name_is_an_error():
    with pytest.raises(ValueError, match="filter"):
        SLDS(**{**FAST, "filter": "kalman"}).fit(build_states(_noisy_task(2).demos, "K"))


def test_nuts_runs_on_a_small_problem():
    space = build_states(_noisy_task(1, seed=1).demos, "K")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        nuts = SLDS(n_regimes=2, inference="nuts", nuts_samples=6, nuts_warmup=6, nuts_max_tree_depth=2,
                    random_state=0).fit(space)
    assert nuts.samples_["r_sd"].shape == (6, 2)
    post = nuts.posterior(space, n_draws=4, seed=0)
    assert post.n_draws == 4
    assert "obs_noise_sd" in nuts.global_draws(3)


def test_filters_with_a_learned_emission_against_brute_force():
    """y = C s + d + v with 3 observed and 2 latent dimensions: the filters against the exact sum over paths."""
    for seed in range(3):
        pi0, P, A, b, Q, R_lat = _problem(2, 0.3, seed)
        g = torch.Generator().manual_seed(seed)
        C, d = torch.randn(3, 2, generator=g, dtype=DT), torch.randn(3, generator=g, dtype=DT)
        R = torch.full((3,), 0.09, dtype=DT)
        s = _simulate(pi0, P, A, b, Q, torch.zeros(2, dtype=DT), 7, seed)[0]
        y = (s @ C.T + d + 0.3 * torch.randn(7, 3, generator=g, dtype=DT))[None]
        paths = torch.tensor(list(itertools.product(range(2), repeat=6)))
        lf, lP = first_step_logits(pi0, P), P.log()
        lj = lf[paths[:, 0]] + lP[paths[:, :-1], paths[:, 1:]].sum(-1) + kalman_log_likelihood(y[0], paths, A, b, Q, R, C, d)
        exact = float(lj.logsumexp(0))
        assert float(gpb2_filter(y, None, lf, lP, A, b, Q, R, C, d).log_marginal[0]) == pytest.approx(exact, abs=0.03)
        assert float(imm_filter(y, None, lf, lP, A, b, Q, R, C, d).log_marginal[0]) == pytest.approx(exact, abs=0.1)


def test_a_low_dimensional_latent_state_for_wide_observations():
    """latent_dim = 2 under 4 recorded columns (the task's x, y and two noisy mixtures of them)."""
    task = _noisy_task(2, seed=2)
    rng = np.random.default_rng(0)
    for demo in task.demos:
        k = demo.kinematics
        extra = np.c_[k[:, 0] + k[:, 1], k[:, 0] - 2 * k[:, 1]] + 0.5 * rng.standard_normal((len(k), 2))
        demo.kinematics = np.c_[k, extra]
        demo.columns = tuple(demo.columns) + ("u", "v")
    space = build_states(task.demos, "K")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = SLDS(random_state=0, latent_dim=2, **{**FAST, "n_regimes": 3, "num_steps": 25, "min_steps": 20}).fit(space)
    assert model.params_["A_loc"].shape == (3, 2, 2) and model.params_["C_loc"].shape == (4, 2)
    post = model.posterior(space, n_draws=4, seed=0)
    assert post.n_draws == 4 and all(np.isfinite(p).all() for p in post.p_transition)
    g = model.global_draws(3)
    assert g["emission"][0].shape == (3, 4, 2) and g["obs_noise_sd"][0].shape == (3, 4)
    with pytest.raises(ValueError, match="latent_dim"):
        SLDS(latent_dim=5, **FAST).fit(space)


def test_exported_globals_are_the_draws_behind_the_paths(fitted):
    """Joint draws: draw s of global_draws (dynamics, transitions, process and sensor noise) is the draw
    posterior() sampled path s from. The GPB2 chain rebuilt from the exported globals alone, sampled with the
    posterior's own generator protocol, gives every draw's path, and so its transitions, back exactly."""
    from tscdl_bayes.changepoints.slds.model import frames_of
    from tscdl_bayes.inference.hmm import hmm_sample_paths

    _, space, model = fitted
    S, seed = 6, 3
    post = model.posterior(space, n_draws=S, seed=seed)
    g = model.global_draws(S, seed=seed)
    exported = {"A": g["A"][0], "b": g["b"][0], "sd": g["noise_sd"][0], "P": g["transition"][0], "pi0": g["pi0"][0],
                "r_sd": g["obs_noise_sd"][0]}
    exported = {k: torch.as_tensor(v) for k, v in exported.items()}
    rng = np.random.default_rng(seed)
    model._draw_globals(S, rng)  # posterior() draws the globals first, then seeds its path generator
    gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
    steps = Steps.of(space, torch.float64)
    y, frame_mask = frames_of(steps.x_prev, steps.x_next, steps.mask)
    init, trans, ll, _ = model._chain(exported, y, frame_mask)
    paths = hmm_sample_paths(init, trans, ll, 1, steps.mask, generator=gen).paths[0]
    for i, n in enumerate(steps.lengths):
        np.testing.assert_array_equal(paths[:, i, :n].numpy(), post.paths[i])
        for s in range(S):
            mine = np.flatnonzero(paths[s, i, : n - 1].numpy() != paths[s, i, 1:n].numpy())
            assert list(post.change_points(i, s)) == list(post.frames[i][mine])
    # the draws differ from one another (the check is not about one repeated draw), and so do their paths' inputs
    assert not np.allclose(g["A"][0][0], g["A"][0][1])
    assert not np.allclose(g["obs_noise_sd"][0][0], g["obs_noise_sd"][0][1])


def test_the_rest_regime_is_a_cheap_pause_with_fixed_dynamics():
    """``rest`` > 0: the last regime is a pause (A = I, b = 0 in every draw, the posterior mean and the export), every
    other row puts ``rest`` pseudo-counts on it, and its own stay gets ``rest`` instead of the sticky kappa."""
    m = SLDS(n_regimes=4, kappa=50.0, rest=2.0)
    extra = m._stickiness(4)
    np.testing.assert_array_equal(np.diag(extra), [50.0, 50.0, 50.0, 2.0])
    np.testing.assert_array_equal(extra[:3, 3], [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(SLDS(n_regimes=4, kappa=50.0)._stickiness(4), 50.0 * np.eye(4))
    task = _noisy_task(2)
    space = build_states(task.demos, "K")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = SLDS(random_state=0, rest=2.0, **FAST).fit(space)
    assert not model.init_.used[-1] and model.init_.A.shape[0] == FAST["n_regimes"]
    g = model.global_draws(4, seed=1)
    np.testing.assert_array_equal(g["A"][0][:, -1], np.broadcast_to(np.eye(2), (4, 2, 2)))
    np.testing.assert_array_equal(g["b"][0][:, -1], np.zeros((4, 2)))
    assert not np.allclose(g["A"][0][:, 0], np.eye(2))  # the motions' dynamics are still drawn
    mean = model._mean_globals()
    np.testing.assert_array_equal(mean["A"][0, -1].numpy(), np.eye(2))
    # the model's draws put some mass on pauses (the dwell frames), and the posterior keeps its contract
    post = model.posterior(space, n_draws=8, seed=0)
    assert post.paths[0].shape == (8, len(space.states[0]) - 1)
    assert any((p == FAST["n_regimes"] - 1).any() for p in post.paths)
    clone = pickle.loads(pickle.dumps(model))
    assert clone.rest == 2.0
    again = clone.posterior(space, n_draws=4, seed=3).paths[0]
    assert np.array_equal(again, model.posterior(space, n_draws=4, seed=3).paths[0])


def test_restarts_start_the_sensor_noise_below_its_second_difference_bound():
    """The second differences hold the process noise too, so their sensor-noise estimate is an upper bound: restart
    k starts r at (1, 0.3, 0.1)[k % 3] times it (floored), the rest of the start unchanged by the scale."""
    space = build_states(_noisy_task(2).demos, "K")
    m = SLDS(n_regimes=4, init_start="kmeans", obs_noise_floor=1e-3)
    starts = [m._initial(space, seed=0, restart=k) for k in range(4)]
    bound = starts[0].r
    assert np.all(bound > 0.1)  # sensor-noise variance 0.25 on the recorded states: well above the floor
    for k, init in enumerate(starts):
        np.testing.assert_allclose(init.r, bound * (1.0, 0.3, 0.1)[k % 3])
    np.testing.assert_allclose(starts[3].sd, starts[0].sd)  # (k-means from the same seed: the same regimes)
    tiny = SLDS(n_regimes=4, obs_noise_floor=0.2)._initial(space, seed=0, restart=2)
    assert np.all(tiny.r >= 0.2)
