"""The sticky HDP-HMM AR-HMM: recovery on known switched systems, exactness on a tiny case, the contract's plumbing."""

from __future__ import annotations

import itertools
import math
import pickle
import warnings

import numpy as np
import pyro
import pytest
import torch
from scipy.stats import multivariate_normal
from sklearn.metrics import adjusted_rand_score

from tscdl_bayes.changepoints.base import RegimePosterior
from tscdl_bayes.changepoints.arhmm import ARHMM, Steps, first_step_logits
from tscdl_bayes.data.synthetic_slds import FLICKER_NOISE, make_slds
from tscdl_bayes.inference.svi import ConvergenceWarning
from tscdl_bayes.states import build_states

FAST = dict(restarts=2, min_steps=100, progress=False)


def _boundary_f1(found: dict, truth: dict, tol: int = 2) -> float:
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


def _map_change_points(post: RegimePosterior, ids) -> dict:
    out = {}
    for i, key in enumerate(ids):
        p = post.map_path[i]
        out[key] = post.frames[i][np.flatnonzero(p[:-1] != p[1:])]
    return out


@pytest.fixture(scope="module")
def rotational():
    """3 rotational regimes in 4-d, 8 demos: the first 6 fit the model, the last 2 are new demos."""
    task = make_slds(8, n_regimes=3, dim=4, n_switches=3, noise=0.1, seed=0)
    fit_demos = task.demos[:6]
    space = build_states(fit_demos, "K")
    model = ARHMM(random_state=0, **FAST).fit(space)
    return task, space, model


@pytest.fixture(scope="module")
def flicker():
    task = make_slds(6, n_regimes=3, dim=4, n_switches=3, noise=FLICKER_NOISE, seed=1)
    space = build_states(task.demos, "K")
    model = ARHMM(random_state=0, **FAST).fit(space)
    return task, space, model


def test_generator_is_seeded_and_labels_match_the_truth():
    a, b = make_slds(3, seed=4), make_slds(3, seed=4)
    for da, db in zip(a.demos, b.demos):
        assert np.array_equal(da.kinematics, db.kinematics)
    assert not np.array_equal(make_slds(3, seed=5).demos[0].kinematics, a.demos[0].kinematics)
    for d in a.demos:
        assert np.array_equal(d.label_boundaries(), a.truth[d.id])  # truth = last frame of the old label
        steps = a.step_regimes[d.id]
        assert np.array_equal(a.regimes[d.id][1:], steps)  # frame t >= 1 carries the step (t-1 -> t)
        x = d.kinematics
        resid = x[1:] - np.einsum("tij,tj->ti", a.A[steps], x[:-1]) - a.b[steps]
        assert resid.std() == pytest.approx(a.noise_sd, rel=0.15)


def test_recovers_regimes_and_transition_frames(rotational):
    task, space, model = rotational
    post = model.posterior(space, n_draws=20, seed=0)
    assert isinstance(post, RegimePosterior) and post.n_draws == 20 and post.n_regimes == model.n_regimes
    truth = {k: task.truth[k] for k in space.ids}
    # regimes: the Viterbi path against the true regime of every step
    est = np.concatenate(post.map_path)
    true = np.concatenate([task.step_regimes[k] for k in space.ids])
    assert adjusted_rand_score(true, est) >= 0.9
    # transitions within +-2 frames; with this little noise most land on the exact frame (the convention)
    found = _map_change_points(post, space.ids)
    assert _boundary_f1(found, truth, tol=2) >= 0.9
    assert _boundary_f1(found, truth, tol=0) >= 0.8
    # P(transition) peaks at the true switch times
    for i, key in enumerate(space.ids):
        p = post.frame_p_transition(i, len(space.states[i]))
        for t in truth[key]:
            assert np.nanmax(p[max(t - 2, 0) : t + 3]) > 0.5
        far = np.ones(len(p), dtype=bool)
        for t in truth[key]:
            far[max(t - 2, 0) : t + 3] = False
        assert np.nanmax(p[far]) < 0.5
    # contract details
    for i in range(len(space.ids)):
        T = len(space.states[i])
        assert np.array_equal(post.frames[i], np.arange(1, T))
        assert post.marginals[i].shape == (T - 1, model.n_regimes)
        np.testing.assert_allclose(post.marginals[i].sum(1), 1.0, atol=1e-9)


def test_flicker_data_keeps_the_true_number_of_transitions(flicker):
    task, space, model = flicker
    post = model.posterior(space, n_draws=10, seed=0)
    n_true = task.settings["n_switches"]
    for i in range(len(space.ids)):
        p = post.map_path[i]
        assert abs(int((p[:-1] != p[1:]).sum()) - n_true) <= 1
        assert abs(len(post.change_points(i, 0)) - n_true) <= 2  # a joint draw, too
    found = _map_change_points(post, space.ids)
    assert _boundary_f1(found, {k: task.truth[k] for k in space.ids}, tol=2) >= 0.8


def test_flicker_condition_makes_a_window_mixture_flicker(flicker):
    """The data are what they claim to be: the point-estimate DP-GMM over windows finds many spurious changes."""
    from tscdl_bayes.changepoints.point import PointDPGMM

    task, space, _ = flicker
    small = space.transform(task.demos[:3])
    post = PointDPGMM(truncation=10, max_iter=200).fit_posterior(small)
    counts = [len(post.change_points(i, 0)) for i in range(len(small.ids))]
    assert np.mean(counts) > 3 * task.settings["n_switches"]


# -- exactness on a tiny case ---------------------------------------------------------------------------------------
def _tiny_model(noise: str) -> ARHMM:
    """An SLDS with hand-set variational parameters (no fit): K = 3 regimes in 2-d."""
    K, d, r = 3, 2, 1
    g = torch.Generator().manual_seed(0)
    m = ARHMM(n_regimes=K, noise=noise, noise_rank=r)
    m.dim_ = d
    params = {
        "v_c1": torch.rand(K - 1, generator=g) + 0.5,
        "v_c0": torch.rand(K - 1, generator=g) + 0.5,
        "pi0_conc": torch.rand(K, generator=g) * 3 + 0.5,
        "P_conc": torch.rand(K, K, generator=g) * 3 + 0.5 + 4 * torch.eye(K),
        "A_loc": torch.eye(d) + 0.3 * torch.randn(K, d, d, generator=g),
        "A_scale": torch.full((K, d, d), 0.05),
        "b_loc": 0.5 * torch.randn(K, d, generator=g),
        "b_scale": torch.full((K, d), 0.05),
        "sd_loc": torch.log(0.3 + 0.3 * torch.rand(K, d, generator=g)),
        "sd_scale": torch.full((K, d), 0.1),
    }
    if noise == "lowrank":
        params["W_loc"] = 0.3 * torch.randn(K, d, r, generator=g)
        params["W_scale"] = torch.full((K, d, r), 0.05)
    m.params_ = {k: v.double() for k, v in params.items()}
    m.samples_ = None
    return m


def _brute_force(x: np.ndarray, g: dict, floor: float):
    """All K^(T-1) regime paths of one demo: log p(x(1:) | x(0)), smoothing marginals, P(change), best path."""
    K = g["P"].shape[-1]
    n = len(x) - 1
    p0 = torch.exp(first_step_logits(g["pi0"][0], g["P"][0])).numpy()
    P = g["P"][0].numpy()
    A, b, sd = g["A"][0].numpy(), g["b"][0].numpy(), g["sd"][0].numpy()
    W = None if g.get("W") is None else g["W"][0].numpy()
    emit = np.zeros((n, K))
    for t in range(n):
        for k in range(K):
            cov = np.diag(sd[k] ** 2 + floor**2) + (0 if W is None else W[k] @ W[k].T)
            emit[t, k] = multivariate_normal(A[k] @ x[t] + b[k], cov).logpdf(x[t + 1])
    logp = {}
    for path in itertools.product(range(K), repeat=n):
        lp = math.log(p0[path[0]]) + sum(math.log(P[path[t], path[t + 1]]) for t in range(n - 1))
        logp[path] = lp + sum(emit[t, path[t]] for t in range(n))
    logz = np.logaddexp.reduce(list(logp.values()))
    marg = np.zeros((n, K))
    change = np.zeros(n - 1)
    for path, lp in logp.items():
        w = math.exp(lp - logz)
        marg[np.arange(n), list(path)] += w
        change += w * (np.diff(path) != 0)
    return logz, marg, change, max(logp, key=logp.get)


@pytest.mark.parametrize("noise", ["diag", "lowrank"])
def test_marginals_match_brute_force(noise):
    from tscdl_bayes.data.demo import Demonstration, DemoSet

    m = _tiny_model(noise)
    rng = np.random.default_rng(1)
    demos = DemoSet([Demonstration(id=f"d{i}", kinematics=rng.normal(size=(T, 2))) for i, T in enumerate([6, 4])])
    space = build_states(demos, "K", standardize=False)
    seed = 3
    post = m.posterior(space, n_draws=1, seed=seed)
    # the same draw of the globals that posterior() used (its seed stream: the draws first, as global_draws)
    g = m._draw_globals(1, np.random.default_rng(seed))
    mean = m._mean_globals()
    steps = Steps.of(space)
    for i, x in enumerate(space.states):
        logz, marg, change, _ = _brute_force(x, g, m.noise_floor)
        np.testing.assert_allclose(post.marginals[i], marg, atol=1e-9)
        np.testing.assert_allclose(post.p_transition[i], change, atol=1e-9)
        assert post.diagnostics["log_likelihood"][i] == pytest.approx(logz, abs=1e-8)
        *_, best = _brute_force(x, mean, m.noise_floor)
        assert tuple(post.map_path[i]) == best
    # the Pyro model's likelihood (DiscreteHMM with padding masked) is the same number
    cond = {k: v[0] for k, v in g.items() if v is not None}
    trace = pyro.poutine.trace(pyro.poutine.condition(m._model, data=cond)).get_trace(
        steps.x_prev, steps.x_next, steps.mask
    )
    site = trace.nodes["x"]
    per_demo = site["fn"].log_prob(site["value"])
    for i, x in enumerate(space.states):
        assert per_demo[i].item() == pytest.approx(_brute_force(x, g, m.noise_floor)[0], abs=1e-8)


# -- reproducibility, pickling, new demos ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_space():
    task = make_slds(3, n_regimes=2, dim=2, n_switches=1, segment_steps=(12, 16), noise=0.3, seed=0)
    return task, build_states(task.demos, "K")


@pytest.mark.parametrize("noise", ["diag", "lowrank"])
def test_same_seed_same_output(tiny_space, noise):
    _, space = tiny_space
    kw = dict(n_regimes=4, noise=noise, restarts=1, num_steps=120, min_steps=100, progress=False, random_state=7)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # a short run; only reproducibility is tested here
        a = ARHMM(**kw).fit(space)
        b = ARHMM(**kw).fit(space)
    for k in a.params_:
        assert torch.equal(a.params_[k], b.params_[k]), k
    pa, pb = a.posterior(space, n_draws=5, seed=1), b.posterior(space, n_draws=5, seed=1)
    for i in range(len(space.ids)):
        assert np.array_equal(pa.paths[i], pb.paths[i])
        assert np.array_equal(pa.p_transition[i], pb.p_transition[i])
    pc = a.posterior(space, n_draws=5, seed=2)
    assert any(not np.array_equal(pa.marginals[i], pc.marginals[i]) for i in range(len(space.ids)))


def test_pickle_round_trip_and_new_demos(rotational):
    task, space, model = rotational
    blob = pickle.dumps(model)
    pyro.clear_param_store()
    again = pickle.loads(blob)
    assert len(pyro.get_param_store().keys()) == 0
    new_demos = task.demos[6:]
    new_space = space.transform(new_demos)  # the fitted standardisation, as `tscdl segment` does
    post = again.posterior(new_space, n_draws=10, seed=0)
    assert len(pyro.get_param_store().keys()) == 0  # posterior() never touches the param store
    ref = model.posterior(new_space, n_draws=10, seed=0)
    for i in range(len(new_space.ids)):
        assert np.array_equal(post.paths[i], ref.paths[i])
        np.testing.assert_allclose(post.p_transition[i], ref.p_transition[i])
    truth = {k: task.truth[k] for k in new_space.ids}
    assert _boundary_f1(_map_change_points(post, new_space.ids), truth, tol=2) >= 0.9
    clone = model.clone()
    assert clone.get_params() == model.get_params() and not hasattr(clone, "params_")
    with pytest.raises(ValueError, match="4-d"):
        model.posterior(build_states(make_slds(2, dim=2, seed=0).demos, "K"), n_draws=1)


def test_global_draws_and_diagnostics(rotational):
    _, _, model = rotational
    g = model.global_draws(n_draws=30, seed=0)
    K, d = model.n_regimes, 4
    shapes = {
        "A": ((30, K, d, d), ("regime", "state", "state_in")),
        "b": ((30, K, d), ("regime", "state")),
        "noise_sd": ((30, K, d), ("regime", "state")),
        "transition": ((30, K, K), ("regime", "regime_to")),
        "pi0": ((30, K), ("regime",)),
        "stick_weights": ((30, K), ("regime",)),
        "spectral_radius": ((30, K), ("regime",)),
        "dwell_time": ((30, K), ("regime",)),
    }
    for name, (shape, dims) in shapes.items():
        arr, got_dims = g[name]
        assert arr.shape == shape and got_dims == dims, name
        assert np.isfinite(arr).all(), name
    np.testing.assert_allclose(g["transition"][0].sum(-1), 1.0)
    np.testing.assert_allclose(g["stick_weights"][0].sum(-1), 1.0)
    # the three used regimes: slowly contracting rotations (true spectral radius 0.99), long dwell times
    used = np.flatnonzero(model.init_.used)
    assert len(used) == 3
    rho = g["spectral_radius"][0][:, used].mean(0)
    assert np.all(np.abs(rho - 0.99) < 0.02)
    assert np.all(g["dwell_time"][0][:, used].mean(0) > 10)
    diag = model.diagnostics_
    assert len(diag["elbo"]) == 2 and all(len(e) > 0 for e in diag["elbo"])
    assert diag["converged"] and diag["steps"] <= model.num_steps and diag["ms_per_step"] > 0
    assert diag["final_elbo"][diag["best_restart"]] == max(diag["final_elbo"])


def test_nuts_smoke_agrees_with_svi(tiny_space):
    task, space = tiny_space
    small = space.transform(task.demos[:2])
    nuts = ARHMM(n_regimes=2, inference="nuts", nuts_samples=25, nuts_warmup=25, nuts_max_tree_depth=4, random_state=0)
    nuts.fit(small)
    assert nuts.params_ is None and nuts.samples_["A"].shape == (25, 2, 2, 2)
    post = nuts.posterior(small, n_draws=8, seed=0)
    assert post.n_draws == 8
    found = _map_change_points(post, small.ids)
    assert _boundary_f1(found, {k: task.truth[k] for k in small.ids}, tol=2) == 1.0
    g = nuts.global_draws(n_draws=20, seed=0)
    assert g["A"][0].shape == (20, 2, 2, 2)
    svi = ARHMM(n_regimes=2, restarts=1, progress=False, random_state=0).fit(small)
    gs = svi.global_draws(200, seed=0)
    # the two posteriors agree within their spread (regimes carry the same labels: both start from one init)
    for name in ("A", "b", "noise_sd"):
        a, b = g[name][0], gs[name][0]
        z = np.abs(a.mean(0) - b.mean(0)) / np.sqrt(a.var(0) + b.var(0) + 1e-12)
        assert z.max() < 4.0, name
    assert nuts.diagnostics_["inference"] == "nuts" and nuts.diagnostics_["nuts_seconds"] > 0


@pytest.mark.slow
def test_paper_synthetic_task_control_noise():
    """The paper's point robot with control noise (Fig. 4): a change point near each of the 4 true transitions."""
    from tscdl_bayes.data.synthetic import synthesize

    task = synthesize(5, control_noise=0.25, seed=1)
    space = build_states(task.demos, "K")
    model = ARHMM(random_state=1, progress=False).fit(space)
    post = model.posterior(space, n_draws=20, seed=0)
    found = _map_change_points(post, space.ids)
    hits = total = far = n_found = 0
    for key in space.ids:
        true, cps = task.truth[key], found[key]
        hits += sum(bool(np.any(np.abs(cps - t) <= 2)) for t in true)
        total += len(true)
        far += sum(not np.any(np.abs(true - c) <= 2) for c in cps)
        n_found += len(cps)
    assert hits / total >= 0.9
    assert far / max(n_found, 1) <= 0.2


def test_exported_globals_are_the_draws_behind_the_paths(tiny_space):
    """Draw s of global_draws is the draw posterior() sampled path s from: FFBS rerun on the exported globals, with
    the posterior's own generator protocol, gives every draw's path (and so its transitions) back exactly."""
    from tscdl_bayes.changepoints.arhmm import _safe_log
    from tscdl_bayes.inference.hmm import hmm_sample_paths

    _, space = tiny_space
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        model = ARHMM(n_regimes=3, restarts=1, num_steps=120, min_steps=100, progress=False, random_state=0,
                     dtype="float64").fit(space)
    S, seed = 6, 3
    post = model.posterior(space, n_draws=S, seed=seed)
    g = model.global_draws(S, seed=seed)
    exported = {"A": g["A"][0], "b": g["b"][0], "sd": g["noise_sd"][0], "P": g["transition"][0],
                "pi0": g["pi0"][0], "W": None}
    exported = {k: (None if v is None else torch.as_tensor(v)) for k, v in exported.items()}
    rng = np.random.default_rng(seed)
    model._draw_globals(S, rng)  # posterior() draws the globals first, then seeds its path generator
    gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
    steps = Steps.of(space, torch.float64)
    ll = model._loglik(exported, steps)
    init = first_step_logits(exported["pi0"], exported["P"])[:, None, :]
    paths = hmm_sample_paths(init, _safe_log(exported["P"])[:, None, None], ll, 1, steps.mask, generator=gen).paths[0]
    for i, n in enumerate(steps.lengths):
        np.testing.assert_array_equal(paths[:, i, :n].numpy(), post.paths[i])
    # and the draws differ from one another (the check above is not about one repeated draw)
    assert not np.allclose(g["A"][0][0], g["A"][0][1])


def _short_first_regime(seed=0):
    """60 steps of a 2-d switching drift: 3 steps of a drift (1.5, -1) first, then (−0.5, 0.8) for the rest."""
    rng = np.random.default_rng(seed)
    b = np.array([[1.5, -1.0], [-0.5, 0.8]])
    z = np.r_[np.zeros(3, int), np.ones(57, int)]
    x = np.zeros((61, 2))
    for t, k in enumerate(z):
        x[t + 1] = x[t] + b[k] + rng.normal(0.0, 0.05, size=2)
    return x, z


def test_temporal_start_keeps_a_short_distinct_first_regime():
    """The bottom-up start in time (arhmm.init.temporal_labels), from single steps, gives the three first steps
    their own regime and the rest one regime."""
    from tscdl_bayes.changepoints.arhmm.init import temporal_labels

    x, z = _short_first_regime()
    X, Y = np.c_[x[:-1], np.ones(60)], x[1:]
    lab = temporal_labels(X, Y, [(0, 60)], 4, chunk=1, a_scale=0.01, b_scale=1.0, noise_floor=1e-3)
    assert adjusted_rand_score(z, lab) == pytest.approx(1.0)
    assert lab.max() < 4 and lab[0] == 0  # regimes numbered in order of first appearance


def _demos_of(x):
    from tscdl_bayes.data.demo import DemoSet, Demonstration

    return DemoSet([Demonstration(id="d1", kinematics=x, columns=("x", "y"))])


def test_mixed_start_cycles_the_starts_and_bad_start_is_a_named_error():
    from tscdl_bayes.errors import OptionError

    m = ARHMM(init_start="mixed")
    assert [m._start_of(r) for r in range(4)] == [("kmeans", 1), ("temporal", 1), ("temporal", 2), ("kmeans", 1)]
    assert ARHMM()._start_of(5) == ("kmeans", 1)
    x, _ = _short_first_regime()
    space = build_states(_demos_of(x), "K", standardize=False)
    with pytest.raises(OptionError, match="init_start"):
        ARHMM(init_start="random", num_steps=5, progress=False).fit(space)
    fit = ARHMM(n_regimes=4, init_start="mixed", restarts=3, num_steps=300, min_steps=50, progress=False,
                random_state=0).fit(space)
    post = fit.posterior(space, 20, seed=0)
    first = [int(np.flatnonzero(p[1:] != p[:-1])[0]) + 1 for p in post.paths[0]]
    assert np.mean(np.abs(np.array(first) - 3) <= 1) >= 0.9


def _stop_and_go(n_demos: int = 4, seed: int = 0):
    """Demos of 2-d states that move, stop for 8 frames (x(t+1) = x(t) + noise), and move on in another direction."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_demos):
        steps = np.concatenate([np.tile([0.5, 0.0], (10, 1)), np.zeros((8, 2)), np.tile([0.0, 0.5], (10, 1))])
        x = np.concatenate([np.zeros((1, 2)), np.cumsum(steps + rng.normal(0.0, 0.03, steps.shape), axis=0)])
        out.append(x)
    return out


def test_the_pause_regime_is_pinned_and_cheap_to_enter():
    """``rest`` > 0 (as for the SLDS): the last regime is a pause, A = I and b = 0 in every draw, the posterior mean
    and the export; every other row puts ``rest`` pseudo-counts on it and its own stay gets ``rest`` instead of
    kappa; the start leaves it unused; the stop frames go to it; with sub-states it is a named error."""
    from tscdl_bayes.errors import OptionError

    m = ARHMM(n_regimes=4, kappa=50.0, rest=2.0)
    extra = m._stickiness(4)
    np.testing.assert_array_equal(np.diag(extra), [50.0, 50.0, 50.0, 2.0])
    np.testing.assert_array_equal(extra[:3, 3], [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(ARHMM(n_regimes=4, kappa=50.0)._stickiness(4), 50.0 * np.eye(4))
    from tscdl_bayes.data.demo import DemoSet, Demonstration

    demos = DemoSet([Demonstration(id=f"d{i}", kinematics=x, columns=("x", "y")) for i, x in enumerate(_stop_and_go())])
    space = build_states(demos, "K", standardize=False)
    K = 5
    model = ARHMM(n_regimes=K, rest=1.0, init_start="mixed", restarts=3, num_steps=400, min_steps=100,
                  progress=False, random_state=0).fit(space)
    assert model.init_.used[-1] and model.init_.A.shape[0] == K  # the start gave the stops to the pause
    g = model.global_draws(6, seed=1)
    np.testing.assert_array_equal(g["A"][0][:, -1], np.broadcast_to(np.eye(2), (6, 2, 2)))
    np.testing.assert_array_equal(g["b"][0][:, -1], np.zeros((6, 2)))
    assert not np.allclose(g["b"][0][:, 0], 0.0)  # the motions' dynamics are still drawn
    np.testing.assert_array_equal(model._mean_globals()["A"][0, -1].numpy(), np.eye(2))
    post = model.posterior(space, n_draws=10, seed=0)
    stop = slice(11, 18)  # the steps x(10..17) -> x(11..18) of every demo are stops
    assert np.mean([(p[:, stop] == K - 1).mean() for p in post.paths]) >= 0.8
    clone = pickle.loads(pickle.dumps(model))
    assert clone.rest == 1.0
    np.testing.assert_array_equal(clone.posterior(space, 4, seed=3).paths[0], model.posterior(space, 4, seed=3).paths[0])
    with pytest.raises(OptionError, match="rest"):
        ARHMM(rest=1.0, substates=2, num_steps=5, progress=False).fit(space)


# -- learned stickiness and Student-t steps --------------------------------------------------------------------------
def test_learned_kappa_has_a_posterior_that_the_data_move_and_the_export_holds(rotational):
    """kappa ~ LogNormal(log 5, 1): with 3 switches in 130-170 steps per demo the rows are far stickier than a median
    of 5 says, and the posterior over kappa moves up; its draws are exported as ``kappa``."""
    _, space, fixed = rotational
    model = ARHMM(random_state=0, kappa=5.0, kappa_spread=1.0, **FAST).fit(space)
    g = model.global_draws(n_draws=100, seed=0)
    kappa, dims = g["kappa"]
    assert kappa.shape == (100,) and dims == () and np.all(kappa > 0)
    assert np.median(kappa) > 10.0, np.median(kappa)  # the prior's median is 5
    assert "kappa" not in fixed.global_draws(n_draws=5)  # the fixture's fit: kappa fixed, nothing to export
    again = ARHMM(random_state=0, kappa=5.0, kappa_spread=1.0, **FAST).fit(space).global_draws(n_draws=100, seed=0)
    np.testing.assert_array_equal(again["kappa"][0], kappa)  # same seed, same result


def test_student_t_steps_match_the_t_density_and_are_refused_where_they_cannot_apply(tiny_space):
    from scipy.stats import t as student_t

    from tscdl_bayes.changepoints.arhmm import slds_emission
    from tscdl_bayes.changepoints.slds import SLDS
    from tscdl_bayes.errors import OptionError

    rng = np.random.default_rng(0)
    x_prev = torch.as_tensor(rng.normal(size=(1, 5, 2)))
    x_next = torch.as_tensor(rng.normal(size=(1, 5, 2)))
    A = torch.eye(2, dtype=torch.float64).expand(3, 2, 2) * 0.9
    b = torch.as_tensor(rng.normal(size=(3, 2)))
    sd = torch.full((3, 2), 0.7, dtype=torch.float64)
    got = slds_emission(x_prev, A, b, sd, floor=0.0, df=4.0).log_prob(x_next.unsqueeze(-2)).numpy()
    loc = np.einsum("kij,ntj->ntki", A.numpy(), x_prev.numpy()) + b.numpy()
    want = student_t.logpdf(x_next.numpy()[:, :, None, :], 4.0, loc=loc, scale=0.7).sum(-1)
    np.testing.assert_allclose(got, want, rtol=1e-10)
    with pytest.raises(ValueError, match="diagonal"):
        slds_emission(x_prev, A, b, sd, W=torch.zeros(3, 2, 1, dtype=torch.float64), df=4.0)
    _, space = tiny_space
    with pytest.raises(OptionError, match="emission_df"):
        ARHMM(noise="lowrank", emission_df=4.0, **FAST).fit(space)
    for key in ("emission_df", "kappa_spread"):  # the latent-state filters need Gaussian steps and a fixed kappa
        model = SLDS(**FAST)
        setattr(model, key, 1.0)
        with pytest.raises(OptionError, match=key):
            model.fit(space)
