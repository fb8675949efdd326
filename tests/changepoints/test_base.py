"""The change-point contract: RegimePosterior, scikit-learn style parameters."""

from __future__ import annotations

import numpy as np
import pytest

from tscdl_bayes.changepoints.base import RegimePosterior
from tscdl_bayes.changepoints.point import PointDPGMM
from tscdl_bayes.errors import InputError


def _posterior(**over):
    kw = dict(
        frames=[np.arange(5, 11), np.arange(1, 5)],
        paths=[np.array([[0, 0, 1, 1, 2, 2], [0, 1, 1, 1, 2, 2]]), np.array([[3, 3, 3, 3], [3, 3, 0, 0]])],
        p_transition=[np.array([0.0, 0.5, 0.0, 1.0, 0.0]), np.array([0.0, 0.5, 0.0])],
        map_path=[np.array([0, 0, 1, 1, 2, 2]), np.array([3, 3, 3, 3])],
        n_regimes=4,
    )
    kw.update(over)
    return RegimePosterior(**kw)


# -- RegimePosterior ---------------------------------------------------------------------------------------------------
def test_posterior_shapes_and_counts():
    post = _posterior()
    assert post.n_demos == 2 and post.n_draws == 2
    assert post.paths[0].dtype == np.int64


@pytest.mark.parametrize(
    "over, message",
    [
        ({"paths": [np.zeros((1, 6), int)]}, "paths has 1 demos"),
        ({"map_path": [np.zeros(6, int)]}, "map_path has 1 demos"),
        ({"p_transition": [np.zeros(5)]}, "p_transition has 1 demos"),
        ({"paths": [np.zeros((2, 5), int), np.zeros((2, 4), int)]}, "paths have 5 steps"),
        ({"p_transition": [np.zeros(6), np.zeros(3)]}, "p_transition has shape"),
        ({"paths": [np.zeros((2, 6), int), np.zeros((3, 4), int)]}, "same number of path draws"),
    ],
)
def test_posterior_validation(over, message):
    with pytest.raises(ValueError, match=message):
        _posterior(**over)


def test_p_transition_is_clipped_to_unit_interval():
    post = _posterior(p_transition=[np.array([-0.1, 0.5, 1.2, 1.0, 0.0]), np.array([0.0, 0.5, 0.0])])
    np.testing.assert_allclose(post.p_transition[0], [0.0, 0.5, 1.0, 1.0, 0.0])


def test_a_single_path_is_one_draw():
    post = _posterior(paths=[np.array([0, 0, 1, 1, 2, 2]), np.array([3, 3, 3, 3])])
    assert post.n_draws == 1 and post.paths[0].shape == (1, 6)


def test_change_points_are_the_last_frame_before_the_change():
    post = _posterior()
    # demo 0, frames 5..10: draw 0 changes after positions 1 and 3 -> frames 6 and 8
    assert post.change_points(0, 0).tolist() == [6, 8]
    assert post.change_points(0, 1).tolist() == [5, 8]
    assert post.change_points(1, 0).tolist() == []
    assert post.change_points(1, 1).tolist() == [2]


def test_frame_views_on_the_full_axis():
    post = _posterior()
    p = post.frame_p_transition(0, 12)
    assert np.isnan(p[:5]).all() and np.isnan(p[10:]).all()  # frame 10 is the last labelled: no "after" step
    np.testing.assert_allclose(p[5:10], [0.0, 0.5, 0.0, 1.0, 0.0])
    reg = post.frame_regimes(0, 12)
    assert reg.tolist() == [-1] * 5 + [0, 0, 1, 1, 2, 2] + [-1]
    assert post.frame_regimes(1, 6).tolist() == [-1, 3, 3, 3, 3, -1]


def test_from_point_paths():
    frames = [np.arange(1, 7), np.arange(1, 4)]
    post = RegimePosterior.from_point_paths(frames, [[0, 0, 1, 1, 1, 0], [2, 2, 2]], n_regimes=3,
                                            diagnostics={"x": 1})
    assert post.n_draws == 1 and post.n_regimes == 3 and post.diagnostics == {"x": 1}
    np.testing.assert_array_equal(post.p_transition[0], [0, 1, 0, 0, 1])
    np.testing.assert_array_equal(post.p_transition[1], [0, 0])
    np.testing.assert_array_equal(post.map_path[0], [0, 0, 1, 1, 1, 0])
    assert post.change_points(0, 0).tolist() == [2, 5]
    assert post.marginals is None


# -- parameters --------------------------------------------------------------------------------------------------------
def test_get_set_params_and_clone_round_trip():
    model = PointDPGMM(window=4, alpha=2.5, covariance_type="diag", random_state=7)
    params = model.get_params()
    assert set(params) == {
        "window", "window_mode", "basis", "truncation", "alpha", "covariance_type", "dof_extra", "cov_prior_scale",
        "mean_precision_prior", "reg_covar", "max_iter", "n_init", "random_state",
    }
    assert params["window"] == 4 and params["alpha"] == 2.5 and params["random_state"] == 7
    assert PointDPGMM(**params).get_params() == params
    assert model.set_params(truncation=3, basis="raw") is model
    assert model.truncation == 3 and model.basis == "raw"
    with pytest.raises(InputError, match="no parameter .bogus."):
        model.set_params(bogus=1)
    twin = model.clone()
    assert twin is not model and type(twin) is PointDPGMM and twin.get_params() == model.get_params()
    twin.set_params(alpha=9.0)
    assert model.alpha == 2.5
    assert "PointDPGMM(" in repr(model) and "alpha=2.5" in repr(model)


def test_clone_of_a_fitted_model_is_unfitted():
    from tscdl_bayes.states import StateSpace

    x = np.concatenate([np.zeros((10, 1)), np.arange(10.0)[:, None]])
    space = StateSpace([x], ["a"], "K", 1, 0, ["x"], np.zeros(1), np.ones(1))
    model = PointDPGMM(truncation=3).fit(space)
    assert hasattr(model, "labels_")
    twin = model.clone()
    assert not hasattr(twin, "labels_") and not hasattr(twin, "mixture_")
