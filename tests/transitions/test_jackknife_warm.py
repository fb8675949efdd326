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
