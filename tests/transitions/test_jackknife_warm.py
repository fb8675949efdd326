"""The jackknife's warm start: each leave-one-out fit of the point estimate starts from the full fit's mixture."""

from __future__ import annotations

from tscdl_bayes.data.synthetic import synthesize
from tscdl_bayes.segmenter import TSCDL


def test_folds_start_from_the_full_fit_and_segment_as_well_as_cold_folds():
    from tscdl_bayes.metrics import boundary_scores_many

    task = synthesize(5, seed=0, control_noise=0.05)
    demos = task.demos
    seg = TSCDL(random_state=0)
    seg.fit(demos)
    fold = demos.without(2)
    cold, cold_fit = seg._fit_core(fold)
    warm, warm_fit = seg._fit_core(fold, warm=seg.changepoints_)
    assert warm_fit["changepoints"].diagnostics_["warm_started"] is True
    assert cold_fit["changepoints"].diagnostics_["warm_started"] is False
    truth = [task.truth[d] for d in fold.ids]

    def f1(res):
        return boundary_scores_many(truth, [res.predicted_frames()[d] for d in fold.ids], tol=3).f1

    assert f1(warm) >= f1(cold) - 0.1 and f1(warm) > 0.7
    # the warm start is used once: the next fit of the same model object starts cold again
    assert warm_fit["changepoints"]._warm is None


def test_warm_start_can_be_switched_off():
    demos = synthesize(4, seed=0).demos
    seg = TSCDL(random_state=0)
    seg.changepoints.warm_start = False
    seg.fit(demos)
    _, fitted = seg._fit_core(demos.without(0), warm=seg.changepoints_)
    assert fitted["changepoints"].diagnostics_["warm_started"] is False


def test_a_mixture_moved_to_a_new_standardisation_starts_at_its_fixed_point():
    """rescale_mixture maps a fitted mixture through x' = a x + b: every row keeps its responsibilities, and a
    warm fit from it on the mapped data stops after the two iterations a warm start takes, with the same labels
    (a cold fit on the same data needs many)."""
    import numpy as np

    from tscdl_bayes.inference.point_dpgmm import DPGMMSettings, fit_dpgmm, rescale_mixture

    rng = np.random.default_rng(0)
    X = np.concatenate([rng.normal(m, 0.3, size=(150, 3)) for m in (-3.0, 0.0, 3.0)])
    a, b = np.array([2.0, 0.5, 1.3]), np.array([1.0, -2.0, 0.1])
    settings = DPGMMSettings(truncation=6, covariance_type="full")
    labels, gm, converged = fit_dpgmm(X, settings, 0)
    moved = rescale_mixture(gm, a, b)
    np.testing.assert_allclose(moved.predict_proba(X * a + b), gm.predict_proba(X), atol=1e-9)
    cold_labels, cold, _ = fit_dpgmm(X * a + b, settings, 0)
    warm_labels, warm, converged = fit_dpgmm(X * a + b, settings, 0, init=moved)
    assert converged and np.array_equal(warm_labels, labels)
    assert warm.n_iter_ == 2 < cold.n_iter_
    diag = DPGMMSettings(truncation=6, covariance_type="diag")
    _, gd, _ = fit_dpgmm(X, diag, 0)
    np.testing.assert_allclose(rescale_mixture(gd, a, b).predict_proba(X * a + b), gd.predict_proba(X), atol=1e-9)
