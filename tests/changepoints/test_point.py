"""PointDPGMM: the paper's DP-GMM change points over stacked windows (Algorithm 1, steps 4-8)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from tscdl_bayes.changepoints.point import PointDPGMM
from tscdl_bayes.data.synthetic import synthesize
from tscdl_bayes.metrics import boundary_scores
from tscdl_bayes.states import StateSpace, build_states

TOL = 3


def merge_close(frames: np.ndarray, min_gap: int) -> np.ndarray:
    """Keep the last of every run of sorted frames whose gaps are < ``min_gap`` (collect_candidates' rule)."""
    frames = np.asarray(frames)
    if min_gap <= 1 or len(frames) < 2:
        return frames
    return frames[np.append(np.diff(frames) >= min_gap, True)]


@pytest.fixture(scope="module")
def task():
    return synthesize(6, seed=0)


@pytest.fixture(scope="module")
def fitted(task):
    space = build_states(task.demos, "K")
    model = PointDPGMM().fit(space)
    return model, space


def test_fit_records_diagnostics(fitted):
    model, space = fitted
    d = model.diagnostics_
    assert d["converged"] is True and model.converged_ is True
    assert 2 <= d["n_components_used"] <= model.truncation == d["truncation"]
    assert d["n_components_used"] == model.n_used_ == len(np.unique(model.labels_))
    assert len(model.labels_) == sum(T - 2 for T in space.lengths)  # one label per window


def test_change_points_near_truth(fitted, task):
    model, space = fitted
    post = model.posterior(space)
    assert post.n_draws == 1 and post.n_demos == 6
    for i, demo_id in enumerate(space.ids):
        T = space.lengths[i]
        assert post.frames[i].tolist() == list(range(1, T - 1))  # the centred window loses one frame per edge
        assert set(np.unique(post.p_transition[i])) <= {0.0, 1.0}
        raw = post.change_points(i, 0)
        truth = task.truth[demo_id]
        # every true transition has a raw change point within the tolerance ...
        assert all(np.min(np.abs(raw - t)) <= TOL for t in truth), (demo_id, raw, truth)
        # ... and once straddling windows are merged (min_gap = window), they match one to one
        merged = merge_close(raw, 3)
        assert boundary_scores(truth, merged, TOL).f1 == 1.0, (demo_id, merged, truth)


def test_posterior_on_new_demos_after_pickling(fitted, task):
    model, space = fitted
    clone = pickle.loads(pickle.dumps(model))
    assert clone._fit_windows is None  # the training windows are not saved with the model
    new = synthesize(3, seed=1, control_noise=0.001)  # other trajectories: the mixture must predict
    new_space = space.transform(new.demos)
    post = clone.posterior(new_space)
    assert post.n_demos == 3
    for i, demo_id in enumerate(new_space.ids):
        merged = merge_close(post.change_points(i, 0), 3)
        assert boundary_scores(new.truth[demo_id], merged, TOL).f1 == 1.0, (demo_id, merged)
    # predicting the fitted demos reproduces the fitted labels
    again = clone.posterior(space)
    rows = np.concatenate([p for p in again.map_path])
    np.testing.assert_array_equal(rows, model.labels_)


@pytest.mark.parametrize("basis", ["raw", "difference"])
def test_bases_and_forward_window_run(task, basis):
    space = build_states(task.demos[:3], "K")
    model = PointDPGMM(basis=basis, window_mode="forward", truncation=6).fit(space)
    post = model.posterior(space)
    assert post.n_demos == 3 and post.frames[0].tolist() == list(range(0, space.lengths[0] - 2))
    assert 1 <= model.n_used_ <= 6
    assert sum(len(post.change_points(i, 0)) for i in range(3)) > 0  # it does cut the trajectories


def test_constant_states_give_one_regime():
    space = StateSpace([np.ones((8, 2)), np.ones((6, 2))], ["a", "b"], "K", 2, 0, ["x", "y"], np.zeros(2), np.ones(2))
    model = PointDPGMM().fit(space)
    assert model.mixture_ is None and model.n_used_ == 1
    post = model.posterior(space)
    assert all(len(post.change_points(i, 0)) == 0 for i in range(2))
    other = StateSpace([np.arange(10.0).reshape(5, 2)], ["c"], "K", 2, 0, ["x", "y"], np.zeros(2), np.ones(2))
    assert model.posterior(other).paths[0].tolist() == [[0, 0, 0]]
