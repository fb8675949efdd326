"""The AR-HMM's two-level chain (``substates=M``): the expanded K·M transition matrix, exactness against brute-force
enumeration of every K·M path, M = 1 as today's model, and a regime that alternates quickly between two dynamics."""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pyro
import pytest
import torch
from scipy.stats import norm

from tscdl_bayes.changepoints.arhmm import ARHMM, Steps, first_step_logits
from tscdl_bayes.changepoints.arhmm.substates import expand_chain, expand_initial
from tscdl_bayes.data.demo import Demonstration, DemoSet
from tscdl_bayes.inference.svi import ConvergenceWarning
from tscdl_bayes.states import build_states


def _random_simplex(shape, gen):
    g = torch.rand(shape, generator=gen, dtype=torch.float64) + 0.05
    return g / g.sum(-1, keepdim=True)


# -- the expanded chain -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("K, M", [(2, 2), (3, 2), (4, 3), (3, 1)])
def test_expanded_rows_sum_to_one_and_follow_the_two_levels(K, M):
    gen = torch.Generator().manual_seed(K * 10 + M)
    P, R, e = _random_simplex((2, K, K), gen), _random_simplex((2, K, M, M), gen), _random_simplex((2, K, M), gen)
    T = expand_chain(P, R, e)
    assert T.shape == (2, K * M, K * M)
    torch.testing.assert_close(T.sum(-1), torch.ones(2, K * M, dtype=torch.float64))
    for s in range(2):
        for k, m, k2, m2 in itertools.product(range(K), range(M), range(K), range(M)):
            want = P[s, k, k2] * (R[s, k, m, m2] if k2 == k else e[s, k2, m2])
            assert T[s, k * M + m, k2 * M + m2].item() == pytest.approx(want.item(), rel=1e-12)
        # the regime chain is P whatever the sub-state: each block of T sums over the new sub-states to P[k, k']
        blocks = T[s].reshape(K, M, K, M).sum(-1)
        torch.testing.assert_close(blocks, P[s][:, None, :].expand(K, M, K))
    pi = expand_initial(P[:, 0], e)
    torch.testing.assert_close(pi.sum(-1), torch.ones(2, dtype=torch.float64))
    if M == 1:
        torch.testing.assert_close(T, P)


# -- exactness on a tiny case -------------------------------------------------------------------------------------------
def _tiny_model(K: int = 2, M: int = 2, d: int = 1, seed: int = 0, shared: bool = False) -> ARHMM:
    """A two-level AR-HMM with hand-set variational parameters (no fit). ``shared``: both sub-states of a regime
    have the same dynamics (then the sub-chain is invisible in the data)."""
    g = torch.Generator().manual_seed(seed)
    S = K * M
    m = ARHMM(n_regimes=K, substates=M)
    m.dim_ = d
    A = torch.eye(d) + 0.4 * torch.randn(S, d, d, generator=g)
    b = 0.8 * torch.randn(S, d, generator=g)
    sd = torch.log(0.3 + 0.3 * torch.rand(S, d, generator=g))
    if shared:
        A, b, sd = (v.reshape(K, M, *v.shape[1:])[:, :1].expand(K, M, *v.shape[1:]).reshape(v.shape) for v in (A, b, sd))
    params = {
        "v_c1": torch.rand(K - 1, generator=g) + 0.5,
        "v_c0": torch.rand(K - 1, generator=g) + 0.5,
        "pi0_conc": torch.rand(K, generator=g) * 3 + 0.5,
        "P_conc": torch.rand(K, K, generator=g) * 3 + 0.5 + 4 * torch.eye(K),
        "R_conc": torch.rand(K, M, M, generator=g) * 3 + 0.5,
        "e_conc": torch.rand(K, M, generator=g) * 3 + 0.5,
        "A_loc": A.clone(), "A_scale": torch.full((S, d, d), 0.05),
        "b_loc": b.clone(), "b_scale": torch.full((S, d), 0.05),
        "sd_loc": sd.clone(), "sd_scale": torch.full((S, d), 0.1),
    }
    m.params_ = {k: v.double() for k, v in params.items()}
    m.samples_ = None
    return m


def _brute_force(x: np.ndarray, g: dict, M: int, floor: float):
    """All (K M)^(T-1) sub-state paths of one 1-d demo: log p(x(1:) | x(0)), regime marginals, P(regime change),
    the best sub-state path read as regimes."""
    T = expand_chain(g["P"], g["R"], g["e"])[0].numpy()
    pi = expand_initial(g["pi0"], g["e"])[0]
    p0 = torch.exp(first_step_logits(pi, torch.as_tensor(T))).numpy()
    S = T.shape[0]
    K = S // M
    A, b, sd = g["A"][0].numpy(), g["b"][0].numpy(), g["sd"][0].numpy()
    n = len(x) - 1
    emit = np.array([[norm(A[s, 0, 0] * x[t, 0] + b[s, 0], math.sqrt(sd[s, 0] ** 2 + floor**2)).logpdf(x[t + 1, 0])
                      for s in range(S)] for t in range(n)])
    logp = {}
    for path in itertools.product(range(S), repeat=n):
        lp = math.log(p0[path[0]]) + sum(math.log(T[path[t], path[t + 1]]) for t in range(n - 1))
        logp[path] = lp + sum(emit[t, path[t]] for t in range(n))
    logz = np.logaddexp.reduce(list(logp.values()))
    marg, change = np.zeros((n, K)), np.zeros(n - 1)
    for path, lp in logp.items():
        w = math.exp(lp - logz)
        reg = np.array(path) // M
        marg[np.arange(n), reg] += w
        change += w * (np.diff(reg) != 0)
    return logz, marg, change, np.array(max(logp, key=logp.get)) // M


def test_regime_marginals_match_brute_force_over_all_substate_paths():
    M = 2
    m = _tiny_model(K=2, M=M, d=1)
    rng = np.random.default_rng(1)
    demos = DemoSet([Demonstration(id=f"d{i}", kinematics=rng.normal(size=(T, 1))) for i, T in enumerate([6, 4])])
    space = build_states(demos, "K", standardize=False)
    seed = 3
    post = m.posterior(space, n_draws=1, seed=seed)
    g = m._draw_globals(1, np.random.default_rng(seed))  # the draw posterior() used
    mean = m._mean_globals()
    assert post.n_regimes == 2 and post.marginals[0].shape[1] == 2
    for i, x in enumerate(space.states):
        logz, marg, change, _ = _brute_force(x, g, M, m.noise_floor)
        np.testing.assert_allclose(post.marginals[i], marg, atol=1e-9)
        np.testing.assert_allclose(post.p_transition[i], change, atol=1e-9)
        assert post.diagnostics["log_likelihood"][i] == pytest.approx(logz, abs=1e-8)
        *_, best = _brute_force(x, mean, M, m.noise_floor)
        assert np.array_equal(post.map_path[i], best)
        assert post.paths[i].max() < 2  # draws are regime labels
    # the Pyro model's likelihood (DiscreteHMM over the expanded chain, padding masked) is the same number
    steps = Steps.of(space)
    cond = {k: v[0] for k, v in g.items() if v is not None}
    trace = pyro.poutine.trace(pyro.poutine.condition(m._model, data=cond)).get_trace(
        steps.x_prev, steps.x_next, steps.mask)
    site = trace.nodes["x"]
    per_demo = site["fn"].log_prob(site["value"])
    for i, x in enumerate(space.states):
        assert per_demo[i].item() == pytest.approx(_brute_force(x, g, M, m.noise_floor)[0], abs=1e-8)


def test_substates_with_one_dynamic_are_the_one_level_model():
    """When a regime's sub-states share one dynamic, the sub-chain is invisible: the two-level model's likelihood and
    regime posterior are the one-level model's with the same P, pi0 and dynamics, whatever R and e."""
    K, M = 2, 2
    two = _tiny_model(K=K, M=M, d=1, seed=5, shared=True)
    one = ARHMM(n_regimes=K)
    one.dim_ = 1
    p = two.params_
    one.params_ = {k: v for k, v in p.items() if k[:1] in ("v", "p", "P")} | {
        name: p[name].reshape(K, M, *p[name].shape[1:])[:, 0].clone()
        for name in ("A_loc", "A_scale", "b_loc", "b_scale", "sd_loc", "sd_scale")}
    one.samples_ = None
    rng = np.random.default_rng(2)
    demos = DemoSet([Demonstration(id=f"d{i}", kinematics=rng.normal(size=(T, 1))) for i, T in enumerate([9, 5])])
    space = build_states(demos, "K", standardize=False)
    a, b = two.posterior(space, n_draws=1, seed=0), one.posterior(space, n_draws=1, seed=0)
    # the same draws of the shared globals: compare on the posterior means, which both models read without noise
    ga, gb = two._mean_globals(), one._mean_globals()
    steps = Steps.of(space)
    from tscdl_bayes.changepoints.arhmm.posterior import regime_posterior

    gen = torch.Generator().manual_seed(0)
    pa = regime_posterior(ga, ga, steps, two._loglik, gen, chain=two._chain, substates=M)
    pb = regime_posterior(gb, gb, steps, one._loglik, gen)
    torch.testing.assert_close(pa.log_likelihood, pb.log_likelihood)
    torch.testing.assert_close(pa.smoothed, pb.smoothed)
    torch.testing.assert_close(pa.stay, pb.stay)
    assert torch.equal(pa.viterbi, pb.viterbi)
    assert a.n_regimes == b.n_regimes == K


def test_one_substate_is_todays_model():
    """substates=1 builds exactly today's guide (no sub-state sites, per-regime dynamics) and fit."""
    m = ARHMM()
    assert m.substates == 1 and [s for s, *_ in m._guide_sites()] == ["v", "pi0", "P", "A", "b", "sd"]
    assert [s for s, *_ in ARHMM(substates=2)._guide_sites()] == ["v", "pi0", "P", "R", "e", "A", "b", "sd"]
    rng = np.random.default_rng(0)
    demos = DemoSet([Demonstration(id=f"d{i}", kinematics=np.cumsum(rng.normal(size=(40, 2)), 0)) for i in range(2)])
    space = build_states(demos, "K")
    kw = dict(n_regimes=3, restarts=1, num_steps=30, min_steps=0, progress=False, random_state=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        a, b = ARHMM(**kw).fit(space), ARHMM(substates=1, **kw).fit(space)
    assert set(a.params_) == set(b.params_)
    for k in a.params_:
        assert torch.equal(a.params_[k], b.params_[k]), k


# -- a regime whose motion repeats quickly --------------------------------------------------------------------------------
def _zigzag_task(n_demos: int = 4, seed: int = 0):
    """2-d demos of three activities of 50-70 steps (A, B, A again). Within an activity the point is drawn towards
    one of two targets, x(t+1) = x(t) + 0.5 (c - x(t)) + noise, and switches target every 6-10 steps: each activity
    alternates quickly between two linear dynamics, as a stride or a stroke does. A: targets (+-3, 0); B: (0, +-3).
    Returns the demos and each demo's true boundary frames."""
    rng = np.random.default_rng(seed)
    targets = {0: np.array([[3.0, 0.0], [-3.0, 0.0]]), 1: np.array([[0.0, 3.0], [0.0, -3.0]])}
    demos, truth = [], {}
    for i in range(n_demos):
        x = [np.zeros(2)]
        bounds = []
        for activity in (0, 1, 0):
            n = int(rng.integers(50, 71))
            phase, left = int(rng.integers(2)), int(rng.integers(6, 11))
            for _ in range(n):
                c = targets[activity][phase]
                x.append(x[-1] + 0.5 * (c - x[-1]) + 0.05 * rng.normal(size=2))
                left -= 1
                if left == 0:
                    phase, left = 1 - phase, int(rng.integers(6, 11))
            bounds.append(len(x) - 1)  # the last frame the activity produced
        demos.append(Demonstration(id=f"z{i}", kinematics=np.array(x)))
        truth[f"z{i}"] = np.array(bounds[:-1])
    return DemoSet(demos), truth


def _f1(found: dict, truth: dict, tol: int = 3) -> float:
    tp = fp = fn = 0
    for key, true in truth.items():
        left = list(true)
        for c in found[key]:
            near = [t for t in left if abs(int(t) - int(c)) <= tol]
            if near:
                left.remove(near[0])
                tp += 1
            else:
                fp += 1
        fn += len(left)
    return 2 * tp / max(2 * tp + fp + fn, 1)


def test_substates_hold_a_quickly_alternating_regime_where_one_level_over_segments():
    demos, truth = _zigzag_task()
    space = build_states(demos, "K")
    kw = dict(n_regimes=6, restarts=1, num_steps=300, min_steps=100, progress=False, random_state=0)
    found, counts = {}, {}
    for M in (1, 2):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            model = ARHMM(substates=M, **kw).fit(space)
        post = model.posterior(space, n_draws=1, seed=0)
        found[M] = {key: post.frames[i][np.flatnonzero(np.diff(post.map_path[i]) != 0)] for i, key in enumerate(space.ids)}
        counts[M] = sum(len(v) for v in found[M].values())
    n_true = sum(len(v) for v in truth.values())
    assert counts[1] > 3 * n_true, counts  # one dynamic a regime: the phases become regimes
    assert _f1(found[2], truth) >= 0.8, (counts, found[2], truth)
    assert counts[2] <= 1.5 * n_true, counts
