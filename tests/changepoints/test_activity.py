"""Activity regimes: context statistics, a minimum-duration chain, exact path draws, joint draws."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tscdl_bayes.changepoints.activity.context import context_features, dominant_period
from tscdl_bayes.changepoints.activity.hsmm import ActivityHSMM
from tscdl_bayes.changepoints.activity.segments import ContextSegments
from tscdl_bayes.changepoints.activity.shared_steps import SharedSteps
from tscdl_bayes.config import load_model
from tscdl_bayes.data.demo import DemoSet, Demonstration
from tscdl_bayes.data.load import load_demos
from tscdl_bayes.metrics import boundary_scores_many
from tscdl_bayes.states import build_states

FIXTURE = Path(__file__).resolve().parent.parent / "fixtures" / "watch"


def periodic_task(n_demos=3, seed=0):
    """Each demo: three activities of 80 frames, each a fast oscillation (period 6, 9, 4 frames) of its own
    amplitude on 3 channels, plus noise: a single-step model splits every one into phases."""
    rng = np.random.default_rng(seed)
    specs = [(6, 1.0, 0.0), (9, 2.5, 1.0), (4, 0.6, -1.0)]
    demos = []
    for i in range(n_demos):
        parts, labels = [], []
        for a, (period, amp, offset) in enumerate(specs):
            n = 80 + int(rng.integers(-10, 11))
            t = np.arange(n)
            phase = rng.uniform(0, 2 * np.pi, size=3)
            x = offset + amp * np.sin(2 * np.pi * t[:, None] / period + phase) + 0.2 * rng.standard_normal((n, 3))
            parts.append(x)
            labels += [f"a{a}"] * n
        demos.append(Demonstration(id=f"d{i}", kinematics=np.concatenate(parts), columns=("x", "y", "z"),
                                   labels=np.array(labels, dtype=object)))
    return DemoSet(demos)


def test_context_features_and_the_period_of_a_repeating_signal():
    t = np.arange(400)
    x = np.stack([np.sin(2 * np.pi * t / 8), np.cos(2 * np.pi * t / 8)], 1)
    assert dominant_period([x]) == pytest.approx(8, abs=1)
    f = context_features(x, 8)
    assert f.shape == (400, 6)
    assert np.all(np.isfinite(f))
    # over whole periods the moving mean is ~0 and the log sd ~log(1/sqrt(2)) in the middle of the signal
    assert np.abs(f[50:350, :2]).max() < 0.05
    np.testing.assert_allclose(f[50:350, 2:4], np.log(np.sqrt(0.5)), atol=0.05)
    assert dominant_period([np.cumsum(np.ones((50, 2)), 0)]) is None  # a ramp does not repeat


@pytest.fixture(scope="module")
def fitted():
    demos = periodic_task()
    space = build_states(demos, "K")
    model = ActivityHSMM(max_regimes=5, random_state=0).fit(space)
    return demos, space, model


def test_recovers_sustained_oscillating_activities_without_splitting_them(fitted):
    demos, space, model = fitted
    assert model.n_regimes_ == 3
    post = model.posterior(space, n_draws=20, seed=0)
    true = [d.label_boundaries() for d in demos]
    for s in range(3):
        pred = [post.change_points(i, s) for i in range(len(demos))]
        assert [len(p) for p in pred] == [2] * len(demos)
        assert boundary_scores_many(true, pred, 3).f1 >= 0.8
    assert model.diagnostics_["context_width"] >= 4  # at least one repetition period
    # p_transition sums (over frames) to the expected number of changes
    for i in range(len(demos)):
        assert post.p_transition[i].sum() == pytest.approx(2.0, abs=0.2)


def test_same_seed_same_draws_and_global_draws_are_the_paths_draws(fitted):
    _, space, model = fitted
    a = model.posterior(space, n_draws=5, seed=3)
    b = model.posterior(space, n_draws=5, seed=3)
    for pa, pb in zip(a.paths, b.paths):
        np.testing.assert_array_equal(pa, pb)
    g1 = model.global_draws(5, seed=3)
    g2 = model.global_draws(3, seed=3)  # draw s is the same draw whatever the number of draws
    np.testing.assert_array_equal(g1["regime_mean"][0][:3], g2["regime_mean"][0])
    assert np.all(g1["dwell_time"][0] >= model.duration_)



def test_gibbs_sampler_recovers_the_activities_and_keeps_draws_joint_and_reproducible(fitted):
    """``sampler = "gibbs"``: the globals come from a blocked Gibbs chain started at q(theta). Its draws are
    the ones behind the paths and the export, the same for the same seed whatever the number of draws, they move
    (not one repeated theta) and they are not q(theta)'s."""
    import copy

    demos, space, vb = fitted
    model = copy.deepcopy(vb)
    model.sampler, model.progress = "gibbs", False
    model.gibbs_burn, model.gibbs_thin = 20, 2
    post = model.posterior(space, n_draws=12, seed=1)
    true = [d.label_boundaries() for d in demos]
    for s in range(0, 12, 4):
        pred = [post.change_points(i, s) for i in range(len(demos))]
        assert boundary_scores_many(true, pred, 3).f1 >= 0.8
    for i in range(len(demos)):
        assert post.p_transition[i].sum() == pytest.approx(2.0, abs=0.3)
    g12, g5 = model.global_draws(12, seed=1), model.global_draws(5, seed=1)
    np.testing.assert_array_equal(g12["regime_mean"][0][:5], g5["regime_mean"][0])
    fresh = copy.deepcopy(vb)
    fresh.sampler, fresh.progress, fresh.gibbs_burn, fresh.gibbs_thin = "gibbs", False, 20, 2
    fresh._gibbs_cache = {}
    np.testing.assert_array_equal(fresh.global_draws(12, seed=1)["stay"][0], g12["stay"][0])  # not a cache effect
    means = g12["regime_mean"][0]
    assert np.ptp(means, axis=0).max() > 0  # the chain moves
    assert not np.allclose(means, vb.global_draws(12, seed=1)["regime_mean"][0])
    again = model.posterior(space, n_draws=12, seed=1)
    for pa, pb in zip(post.paths, again.paths):
        np.testing.assert_array_equal(pa, pb)
    assert model.gibbs_diagnostics_["kept"] == 12 and model.gibbs_diagnostics_["rhat_changes"] < 1.1


def test_split_rhat_flags_a_chain_that_drifts():
    from tscdl_bayes.changepoints.activity.hsmm_gibbs import _split_rhat

    rng = np.random.default_rng(0)
    assert _split_rhat(rng.normal(size=400)) < 1.05
    assert _split_rhat(np.r_[rng.normal(size=200), 3 + rng.normal(size=200)]) > 1.5
    assert _split_rhat(np.full(50, 2.0)) == 1.0


def test_segments_recover_each_demos_activities_and_draws_are_reproducible():
    demos = periodic_task(seed=1)
    space = build_states(demos, "K")
    model = ContextSegments(random_state=0).fit(space)
    assert model.diagnostics_["context_width"] >= 4
    scale = model.diagnostics_["context_scale"]
    assert scale["rule"] == "frame evidence" and scale["range90"][0] <= scale["width"] <= scale["range90"][1]
    post = model.posterior(space, n_draws=20, seed=0)
    true = [d.label_boundaries() for d in demos]
    assert [int((m[1:] != m[:-1]).sum()) for m in post.map_path] == [2] * len(demos)
    # the width of the frames' evidence (8 here: the middle of the widths 3..24 whose MAPs agree, below 1.5 periods
    # of the slowest activity) lets a few draws add a change: judge the draws on average
    f1 = [boundary_scores_many(true, [post.change_points(i, s) for i in range(len(demos))], 3).f1 for s in range(20)]
    assert np.mean(f1) >= 0.9
    for i in range(len(demos)):
        assert post.p_transition[i].sum() == pytest.approx(2.0, abs=0.3)
    again = model.posterior(space, n_draws=20, seed=0)
    for a, b in zip(post.paths, again.paths):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(model.global_draws(5, 0)["segment_rate"][0][:3],
                                  model.global_draws(3, 0)["segment_rate"][0])


def test_segment_score_with_drift_is_the_gaussian_marginal():
    """The drift term of ``_segment_table``: seg(a, b) - seg(c, d) equals the difference of the exact Gaussian
    marginals, y_j ~ N(0, v I + s_j^2 1 1' + g^2 u u'), u(t) = (t - t_mid) / n, of the two segments' frames (the
    terms it drops are the same for every segment of that length: -n/2 log(2 pi v) - y'y / (2 v))."""
    from scipy.stats import multivariate_normal

    rng = np.random.default_rng(3)
    T, p = 40, 2
    y = rng.normal(size=(T, p)) + np.linspace(0, 2, T)[:, None]  # a drifting mean
    m = ContextSegments(drift=1.5, block=1)
    m.power_, m.between_, m.duration_, m.width_ = 0.5, np.array([2.0, 0.7]), 1, 4
    seg = m._segment_table(y)

    def exact(a, b):
        n = b - a + 1
        u = (np.arange(n) - (n - 1) / 2.0) / n
        out = 0.0
        for j in range(p):
            cov = 2.0 * np.eye(n) + m.between_[j] * np.ones((n, n)) + 1.5**2 * np.outer(u, u)
            yj = y[a : b + 1, j]
            out += multivariate_normal(np.zeros(n), cov).logpdf(yj) + 0.5 * n * np.log(2 * np.pi * 2.0) \
                + yj @ yj / (2 * 2.0)
        return out

    for a, b in ((0, 9), (5, 30), (12, 39), (7, 7)):
        assert float(seg(np.array(a), np.array(b))) == pytest.approx(exact(a, b), rel=1e-9, abs=1e-9)
    flat = ContextSegments(block=1)
    flat.power_, flat.between_, flat.duration_, flat.width_ = 0.5, m.between_, 1, 4
    # the drift raises the evidence for one segment over a drifting stretch against the constant mean
    assert float(seg(np.array(0), np.array(39))) > float(flat._segment_table(y)(np.array(0), np.array(39)))


def test_segments_pruned_recursion_gives_the_exact_posterior_on_a_task():
    """The default pruning (1e-12 of the best candidate) against the exact recursion: same rate posterior, same
    draws, same P(change) to 1e-8."""
    demos = periodic_task(seed=2)
    space = build_states(demos, "K")
    pruned = ContextSegments(random_state=0).fit(space)
    exact = ContextSegments(random_state=0, prune=0.0).fit(space)
    np.testing.assert_allclose(pruned.rate_weights_, exact.rate_weights_, atol=1e-8)
    a, b = pruned.posterior(space, n_draws=10, seed=0), exact.posterior(space, n_draws=10, seed=0)
    for i in range(len(demos)):
        np.testing.assert_array_equal(a.paths[i], b.paths[i])
        np.testing.assert_array_equal(a.map_path[i], b.map_path[i])
        np.testing.assert_allclose(a.p_transition[i], b.p_transition[i], atol=1e-8)


def test_bad_regime_range_is_a_named_error():
    from tscdl_bayes.errors import InputError

    demos = periodic_task(n_demos=2)
    with pytest.raises(InputError, match="min_regimes"):
        ActivityHSMM(min_regimes=5, max_regimes=3).fit(build_states(demos, "K"))


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["activity", "activity-steps"])
def test_real_recording_fixture_count_within_twice_the_truth(preset):
    """Benchmark-style check on real smartwatch recordings (tests/fixtures/watch/README.md): the Bayesian presets
    for such data, not told the count, predict between half and twice the true number of transitions (the other
    presets predict 10-20 times too many on such data)."""
    demos = load_demos(FIXTURE)
    seg = load_model(preset).build(random_state=0, progress=False, n_draws=40)
    seg.fit(demos)
    pred = seg.result_.predicted_frames(0.5)
    n_pred = sum(len(pred[d]) for d in demos.ids)
    n_true = sum(len(d.label_boundaries()) for d in demos)
    assert n_true / 2 <= n_pred <= 2 * n_true


def test_shared_steps_recover_the_count_and_draw_one_count_per_draw():
    """SharedSteps: one number of segments for all demos, with a posterior (module docstring of
    changepoints.activity.shared_steps): it finds the three activities of every demo; every draw has one count for
    every demo, the count the joint global draw of the same index exports; same seed, same draws."""
    demos = periodic_task(n_demos=4, seed=1)
    space = build_states(demos, "K")
    shared = SharedSteps(random_state=0).fit(space)
    assert max(shared.diagnostics_["steps_posterior"], key=shared.diagnostics_["steps_posterior"].get) == 3
    true = [d.label_boundaries() for d in demos]
    ps = shared.posterior(space, n_draws=20, seed=0)
    assert [len(ps.change_points(i, 0)) for i in range(4)] == [2] * 4
    assert boundary_scores_many(true, [ps.change_points(i, 0) for i in range(4)], 5).f1 >= 0.85
    counts = shared.global_draws(20, 0)["n_segments"][0]
    for s in range(20):
        assert {int(p[s].max()) + 1 for p in ps.paths} == {int(counts[s])}
    again = shared.posterior(space, n_draws=20, seed=0)
    for a, b in zip(ps.paths, again.paths):
        np.testing.assert_array_equal(a, b)


def test_shared_steps_preset_loads_and_the_per_demo_model_takes_no_shared_count():
    """The activity-steps preset builds the shared-count model with its drift; the per-demo model has no count
    options, and setting one is a named error."""
    from tscdl_bayes.errors import InputError

    seg = load_model("activity-steps").build(random_state=0, progress=False)
    assert type(seg.changepoints) is SharedSteps and seg.changepoints.drift == 1.0
    assert type(load_model("activity").build(random_state=0, progress=False).changepoints) is ContextSegments
    with pytest.raises(InputError, match="max_steps"):
        load_model("activity").with_overrides({"changepoints.max_steps": 3})


@pytest.mark.parametrize("model", [ContextSegments, SharedSteps, ActivityHSMM])
def test_demos_too_short_for_the_minimum_duration_are_flagged(model):
    """On demos that hold fewer than four minimum durations (the paper's synthetic task: 45 frames, no repetition,
    so the fallback context width) the activity models say so in one line, as a UserWarning and in their
    diagnostics, which the run's printout shows; on the periodic task, long enough, they stay quiet."""
    import warnings

    from tscdl_bayes.data.synthetic import synthesize
    from tscdl_bayes.report.outputs import describe_run

    space = build_states(synthesize(4, seed=0).demos, "K")
    with pytest.warns(UserWarning, match=r"holds at most 2 segments .* pick --model slds or arhmm"):
        fit = model(random_state=0).fit(space)
    assert "holds at most 2 segments" in fit.diagnostics_["warning"]
    summary = {"model": "activity", "n_demos": 4, "n_transitions": 0, "n_surviving_clusters": 0, "n_clusters": 0,
               "files": [], "diagnostics": {"changepoints": fit.diagnostics_}}
    assert "warning: " + fit.diagnostics_["warning"] in describe_run(summary, Path("out"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        quiet = model(random_state=0).fit(build_states(periodic_task(), "K"))
    assert "warning" not in quiet.diagnostics_


def test_repeating_steps_shorter_than_the_minimum_point_to_the_minimum():
    """The real-recording fixture's 10 s exercises (100 frames): the width of the frames' evidence leaves room for
    them and recovers every change; a set context of 1.5 periods (36 frames, the rule before 2026-12-24) against
    the preset's minimum of 3 context widths (108 frames) warns, naming ``min_widths`` (not another model, as for
    short demos without repetition), and following it recovers every change."""
    demos = load_demos(FIXTURE)
    true = [d.label_boundaries() for d in demos]
    auto = load_model("activity").build(random_state=0, progress=False, n_draws=20)
    auto.fit(demos)
    assert "warning" not in auto.result_.diagnostics["changepoints"]
    assert auto.result_.diagnostics["changepoints"]["context_scale"]["width"] * 3 <= 100
    pred = auto.result_.predicted_frames(0.5)
    assert boundary_scores_many(true, [pred[d] for d in demos.ids], 3).f1 >= 0.95
    with pytest.warns(UserWarning, match=r"at least 108 frames .* lower changepoints.min_widths"):
        seg = load_model("activity").with_overrides({"changepoints.context": 36}).build(
            random_state=0, progress=False, n_draws=20)
        seg.fit(demos)
    fixed = load_model("activity").with_overrides({"changepoints.min_widths": 2.0, "changepoints.context": 36}).build(
        random_state=0, progress=False, n_draws=20)
    fixed.fit(demos)
    assert "warning" not in fixed.result_.diagnostics["changepoints"]
    pred = fixed.result_.predicted_frames(0.5)
    assert boundary_scores_many(true, [pred[d] for d in demos.ids], 3).f1 >= 0.95
