"""Weighted pruning (paper Section IV-D): C is pruned when sum_i w_hat_i 1(demo i reaches C) <= rho."""

from __future__ import annotations

import numpy as np
import pytest

from tscdl_bayes.data.demo import Demonstration, DemoSet
from tscdl_bayes.errors import InputError
from tscdl_bayes.transitions.pruning import outer_of, prune_draws


def _demos(skills):
    return DemoSet([
        Demonstration(id=f"d{i}", kinematics=np.zeros((4, 1)), skill=s) for i, s in enumerate(skills)
    ])


def _one_draw(reached: dict[str, list[int]]):
    """Candidates of one draw: cluster name -> the demos that have a transition state in it."""
    demo, labels = [], []
    for name, demos in reached.items():
        for i in demos:
            demo.append(i)
            labels.append(name)
    return np.zeros(len(demo), dtype=int), np.array(demo), np.array(labels)


def _survivors(res):
    return {c for c, s in zip(res.clusters, res.survives[0]) if s}


def test_equal_weights():
    draw, demo, labels = _one_draw({"A": [0, 1, 2], "B": [0, 1], "C": [3], "D": [0, 1, 2, 3]})
    w = np.full(4, 0.25)
    res = prune_draws(draw, demo, labels, w, rho=0.5, n_draws=1)
    assert res.clusters == ["A", "B", "C", "D"]
    np.testing.assert_allclose(res.coverage[0], [0.75, 0.5, 0.25, 1.0])
    assert _survivors(res) == {"A", "D"}  # B is exactly rho: pruned
    np.testing.assert_array_equal(res.keep, np.isin(labels, ["A", "D"]))
    np.testing.assert_array_equal(res.p_survives, [1.0, 0.0, 0.0, 1.0])
    assert res.reach.shape == (1, 4, 4) and res.reach[0, 2].tolist() == [False, False, False, True]


def test_several_transitions_of_one_demo_count_once():
    draw, demo, labels = _one_draw({"A": [0, 0, 0, 1], "B": [2, 3]})
    res = prune_draws(draw, demo, labels, np.full(4, 0.25), rho=0.4, n_draws=1)
    np.testing.assert_allclose(res.coverage[0], [0.5, 0.5])
    assert _survivors(res) == {"A", "B"}


def test_skill_weights_flip_survival_as_the_formula_says():
    # expert 5, novice 1, novice 1, intermediate 2: w_hat = (5, 1, 1, 2) / 9
    demos = _demos(["expert", "novice", "novice", "intermediate"])
    w_skill = demos.weights("auto")
    np.testing.assert_allclose(w_skill, np.array([5, 1, 1, 2]) / 9)
    np.testing.assert_allclose(demos.weights("skill"), w_skill)
    w_equal = demos.weights("equal")
    np.testing.assert_allclose(w_equal, 0.25)
    # X: only the expert (equal 0.25 -> pruned; skill 5/9 = 0.556 -> survives)
    # Y: the three others (equal 0.75 -> survives; skill 4/9 = 0.444 -> pruned)
    # Z: expert + a novice (equal 0.5 -> pruned at the boundary; skill 6/9 -> survives)
    draw, demo, labels = _one_draw({"X": [0], "Y": [1, 2, 3], "Z": [0, 1]})
    eq = prune_draws(draw, demo, labels, w_equal, 0.5, 1)
    sk = prune_draws(draw, demo, labels, w_skill, 0.5, 1)
    np.testing.assert_allclose(eq.coverage[0], [0.25, 0.75, 0.5])
    np.testing.assert_allclose(sk.coverage[0], [5 / 9, 4 / 9, 6 / 9])
    assert _survivors(eq) == {"Y"}
    assert _survivors(sk) == {"X", "Z"}


def test_explicit_weight_overrides_skill():
    demos = DemoSet([
        Demonstration(id="a", kinematics=np.zeros((4, 1)), skill="expert", weight=1.0),
        Demonstration(id="b", kinematics=np.zeros((4, 1)), skill="novice", weight=3.0),
    ])
    np.testing.assert_allclose(demos.weights("auto"), [0.25, 0.75])
    np.testing.assert_allclose(demos.weights("skill"), [5 / 6, 1 / 6])


def test_coverage_equal_to_rho_is_pruned():
    # expert 5 of total 10: coverage exactly 0.5
    demos = _demos(["expert", "intermediate", "novice", "novice", "novice"])
    w = demos.weights("auto")
    draw, demo, labels = _one_draw({"E": [0], "rest": [1, 2, 3, 4]})
    res = prune_draws(draw, demo, labels, w, rho=0.5, n_draws=1)
    np.testing.assert_allclose(res.coverage[0], [0.5, 0.5])
    assert _survivors(res) == set()
    assert _survivors(prune_draws(draw, demo, labels, w, rho=0.49, n_draws=1)) == {"E", "rest"}
    # rho = 0 keeps anything reached at all; rho = 1 prunes everything
    assert _survivors(prune_draws(draw, demo, labels, w, rho=0.0, n_draws=1)) == {"E", "rest"}
    assert _survivors(prune_draws(draw, demo, labels, np.full(5, 0.2), rho=1.0, n_draws=1)) == set()


def test_per_draw_survival_probability():
    # 4 draws, 4 equally weighted demos. Cluster A is reached by 3 demos in draws 0-2 and by 1 in draw 3;
    # B by 2 demos in every draw (exactly rho: always pruned); C by all 4 in draw 1 only.
    rows = []  # (draw, demo, label)
    for s in range(3):
        rows += [(s, 0, "A"), (s, 1, "A"), (s, 2, "A")]
    rows += [(3, 3, "A")]
    for s in range(4):
        rows += [(s, 0, "B"), (s, 3, "B")]
    rows += [(1, i, "C") for i in range(4)]
    draw, demo, labels = (np.array(x) for x in zip(*rows))
    res = prune_draws(draw, demo, labels, np.full(4, 0.25), rho=0.5, n_draws=4)
    assert res.clusters == ["A", "B", "C"]
    np.testing.assert_allclose(res.p_survives, [0.75, 0.0, 0.25])
    np.testing.assert_allclose(res.coverage[:, 0], [0.75, 0.75, 0.75, 0.25])
    np.testing.assert_allclose(res.coverage[:, 2], [0.0, 1.0, 0.0, 0.0])  # absent from a draw: coverage 0
    # each candidate is kept when its cluster survived in its own draw
    expected = np.array([(lab == "A" and d < 3) or (lab == "C") for d, lab in zip(draw, labels)])
    np.testing.assert_array_equal(res.keep, expected)


def test_draws_without_any_candidate_count_as_not_surviving():
    draw, demo, labels = np.array([0, 0]), np.array([0, 1]), np.array(["A", "A"])
    res = prune_draws(draw, demo, labels, np.full(2, 0.5), rho=0.5, n_draws=4)
    assert res.survives.shape == (4, 1)
    np.testing.assert_allclose(res.p_survives, [0.25])


def test_inner_versus_outer_level():
    # K1 is reached by every demo, but its inner clusters by half of them each; K2.Z1 by one demo.
    draw, demo, labels = _one_draw({"K1.Z1": [0, 1], "K1.Z2": [2, 3], "K2.Z1": [0]})
    w = np.full(4, 0.25)
    inner = prune_draws(draw, demo, labels, w, 0.5, 1, level="inner")
    outer = prune_draws(draw, demo, labels, w, 0.5, 1, level="outer")
    assert inner.level == "inner" and outer.level == "outer"
    assert _survivors(inner) == set()
    assert _survivors(outer) == {"K1.Z1", "K1.Z2"}  # judged as K1 (coverage 1), kept with their parent
    np.testing.assert_array_equal(outer.keep, [True, True, True, True, False])
    # the reported coverage stays that of each inner cluster
    np.testing.assert_allclose(outer.coverage[0], [0.5, 0.5, 0.25])


def test_outer_level_with_unnested_names():
    draw, demo, labels = _one_draw({"K1": [0, 1, 2], "K2": [3]})
    res = prune_draws(draw, demo, labels, np.full(4, 0.25), 0.5, 1, level="outer")
    assert _survivors(res) == {"K1"}


def test_outer_of():
    assert outer_of("K2.Z1") == "K2" and outer_of("K3") == "K3"


def test_clusters_sort_in_natural_order():
    draw, demo, labels = _one_draw({"K10": [0], "K2": [1], "K1.Z10": [2], "K1.Z2": [3]})
    res = prune_draws(draw, demo, labels, np.full(4, 0.25), 0.5, 1)
    assert list(res.clusters) == ["K1.Z2", "K1.Z10", "K2", "K10"]


def test_no_candidates():
    res = prune_draws(np.zeros(0, int), np.zeros(0, int), np.zeros(0, str), np.full(3, 1 / 3), 0.5, 1)
    assert res.clusters == [] and res.keep.shape == (0,) and res.survives.shape == (1, 0)


@pytest.mark.parametrize("rho", [-0.1, 1.5])
def test_rho_outside_unit_interval(rho):
    with pytest.raises(InputError, match="rho"):
        prune_draws(np.zeros(1, int), np.zeros(1, int), np.array(["A"]), np.ones(1), rho, 1)


def test_unknown_level():
    with pytest.raises(InputError, match="middle"):
        prune_draws(np.zeros(1, int), np.zeros(1, int), np.array(["A"]), np.ones(1), 0.5, 1, level="middle")


def test_boundary_is_robust_to_float_round_off():
    # 0.1 + 0.1 + 0.1 = 0.30000000000000004 > 0.3 in floating point; the rule still calls it coverage == rho
    draw, demo, labels = _one_draw({"A": [0, 1, 2], "B": [0, 1, 2, 3]})
    w = np.full(10, 0.1)
    res = prune_draws(draw, demo, labels, w, rho=0.3, n_draws=1)
    assert _survivors(res) == {"B"}
