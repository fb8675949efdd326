"""Candidate transition states: the change points of every draw (Algorithm 1, step 8)."""

from __future__ import annotations

import numpy as np
import pytest

from tscdl_bayes.changepoints.base import RegimePosterior
from tscdl_bayes.states import StateSpace
from tscdl_bayes.transitions.candidates import collect_candidates


@pytest.mark.parametrize(
    "frames, min_gap, expected",
    [
        ([10, 11, 12, 20, 30, 31], 3, [12, 20, 31]),  # the last of every run of close frames
        ([10, 12, 14, 20], 3, [14, 20]),  # runs chain through consecutive gaps < min_gap
        ([10, 13, 16], 3, [10, 13, 16]),  # a gap of exactly min_gap separates
        ([10, 12], 3, [12]),
        ([10, 11, 12], 0, [10, 11, 12]),  # 0 (and 1) keep the paper's raw rule
        ([10, 11, 12], 1, [10, 11, 12]),
        ([5], 3, [5]),
        ([], 3, []),
    ],
)
def test_close_change_points_merge_into_the_last(frames, min_gap, expected):
    T = 40
    path = np.zeros(T, int)
    for f in frames:  # a change point at f: the regime changes after frame f
        path[f + 1:] += 1
    post = RegimePosterior.from_point_paths([np.arange(T)], [path], n_regimes=len(frames) + 1)
    space = StateSpace([np.arange(float(T))[:, None]], ["a"], "K", 1, 0, ["x"], np.zeros(1), np.ones(1))
    assert collect_candidates(post, space, min_gap).frame.tolist() == expected


def _space():
    rng = np.random.default_rng(0)
    states = [rng.normal(size=(21, 3)), rng.normal(size=(11, 3))]
    return StateSpace(states, ["a", "b"], "K+Z", 2, 1, ["x", "y", "z1"], np.zeros(3), np.ones(3))


def _posterior():
    # demo a: frames 1..19 (19 steps); demo b: frames 1..9. Two draws.
    fa, fb = np.arange(1, 20), np.arange(1, 10)
    a0 = np.repeat([0, 1, 2, 3], [5, 1, 1, 12])  # changes after positions 4, 5, 6 -> frames 5, 6, 7 (one event)
    a1 = np.repeat([0, 1], [12, 7])  # frame 12
    b0 = np.repeat([0, 2], [4, 5])  # frame 4
    b1 = np.repeat([0, 2, 0], [2, 4, 3])  # frames 2, 6
    return RegimePosterior(
        frames=[fa, fb],
        paths=[np.stack([a0, a1]), np.stack([b0, b1])],
        p_transition=[np.zeros(18), np.zeros(8)],
        map_path=[a0, b0],
        n_regimes=4,
    )


def test_collect_candidates_raw_rule():
    space = _space()
    cand = collect_candidates(_posterior(), space, min_gap=0)
    assert cand.n_draws == 2 and len(cand) == 7
    # sorted by draw, then demo, then frame
    assert list(zip(cand.draw, cand.demo, cand.frame)) == [
        (0, 0, 5), (0, 0, 6), (0, 0, 7), (0, 1, 4), (1, 0, 12), (1, 1, 2), (1, 1, 6)
    ]
    np.testing.assert_allclose(cand.weight, 0.5)  # 1 / S: the pooled set weighs as much as one demo set
    # the state at the transition frame, split into its kinematic and visual parts
    for r in range(len(cand)):
        x = space.states[cand.demo[r]][cand.frame[r]]
        np.testing.assert_array_equal(cand.kin[r], x[:2])
        np.testing.assert_array_equal(cand.vis[r], x[2:])
    np.testing.assert_allclose(cand.rel_time, [5 / 20, 6 / 20, 7 / 20, 4 / 10, 12 / 20, 2 / 10, 6 / 10])


def test_collect_candidates_merges_within_min_gap_per_draw_and_demo():
    cand = collect_candidates(_posterior(), _space(), min_gap=3)
    # 5, 6, 7 of draw 0 are one transition (the last); draw 1's 2 and 6 in demo b are 4 apart
    assert list(zip(cand.draw, cand.demo, cand.frame)) == [(0, 0, 7), (0, 1, 4), (1, 0, 12), (1, 1, 2), (1, 1, 6)]
    cand5 = collect_candidates(_posterior(), _space(), min_gap=5)
    assert list(zip(cand5.draw, cand5.demo, cand5.frame)) == [(0, 0, 7), (0, 1, 4), (1, 0, 12), (1, 1, 6)]


def test_merging_never_crosses_draws():
    frames = [np.arange(1, 20)]
    p0 = np.repeat([0, 1], [10, 9])  # frame 10
    p1 = np.repeat([0, 1], [11, 8])  # frame 11
    post = RegimePosterior(frames, [np.stack([p0, p1])], [np.zeros(18)], [p0], 2)
    space = StateSpace([np.zeros((21, 1))], ["a"], "K", 1, 0, ["x"], np.zeros(1), np.ones(1))
    cand = collect_candidates(post, space, min_gap=3)
    assert list(zip(cand.draw, cand.frame)) == [(0, 10), (1, 11)]
    assert cand.vis.shape == (2, 0)  # modality K: an empty visual part


def test_point_estimate_candidates_weigh_one():
    post = RegimePosterior.from_point_paths([np.arange(1, 10)], [np.repeat([0, 1, 2], 3)], n_regimes=3)
    space = StateSpace([np.arange(11.0)[:, None]], ["a"], "K", 1, 0, ["x"], np.zeros(1), np.ones(1))
    cand = collect_candidates(post, space)
    assert cand.frame.tolist() == [3, 6] and cand.weight.tolist() == [1.0, 1.0]
    np.testing.assert_array_equal(cand.kin[:, 0], [3.0, 6.0])
    assert cand.n_draws == 1


def test_no_change_points():
    post = RegimePosterior.from_point_paths([np.arange(1, 5)], [np.zeros(4, int)], n_regimes=1)
    space = StateSpace([np.zeros((6, 2))], ["a"], "K", 2, 0, ["x", "y"], np.zeros(2), np.ones(2))
    cand = collect_candidates(post, space, min_gap=3)
    assert len(cand) == 0 and cand.kin.shape == (0, 2)
