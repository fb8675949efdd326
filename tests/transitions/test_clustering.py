"""Nested transition-state clustering (Algorithm 1, steps 9-13; paper Section III-B)."""

from __future__ import annotations

import numpy as np
import pytest

from tscdl_bayes.errors import InputError
from tscdl_bayes.transitions.clustering import PointNestedClusterer, cluster_name, split_levels

N = 15  # points per group


def _nested(seed=0):
    """2 kinematic groups x 2 visual groups, well separated, with an order key that puts them in time order:
    (kin A, vis C) 0.1, (A, D) 0.3, (B, C) 0.6, (B, D) 0.8. Returns kin, vis, key and the true group (0..3)."""
    rng = np.random.default_rng(seed)
    kin_centres = {0: [0.0, 0.0], 1: [8.0, -8.0]}
    vis_centres = {0: [0.0, 0.0, 0.0], 1: [6.0, 6.0, -6.0]}
    times = {(0, 0): 0.1, (0, 1): 0.3, (1, 0): 0.6, (1, 1): 0.8}
    kin, vis, key, group = [], [], [], []
    for g, (a, b) in enumerate(times):
        kin.append(kin_centres[a] + 0.3 * rng.normal(size=(N, 2)))
        vis.append(vis_centres[b] + 0.3 * rng.normal(size=(N, 3)))
        key.append(times[(a, b)] + 0.01 * rng.normal(size=N))
        group.append(np.full(N, g))
    # shuffle, so that the names cannot come from the input order
    order = rng.permutation(4 * N)
    return (np.vstack(kin)[order], np.vstack(vis)[order], np.concatenate(key)[order], np.concatenate(group)[order])


def _names_by_group(labels, group):
    out = {}
    for g in np.unique(group):
        names = set(labels[group == g].tolist())
        assert len(names) == 1, f"group {g} split over {names}"
        out[int(g)] = names.pop()
    return out


def test_kinematic_first_gives_four_names_in_task_order():
    kin, vis, key, group = _nested()
    cl = PointNestedClusterer().fit(kin, vis, order_key=key)
    labels = cl.assign(kin, vis)
    assert _names_by_group(labels, group) == {0: "K1.Z1", 1: "K1.Z2", 2: "K2.Z1", 3: "K2.Z2"}
    np.testing.assert_array_equal(labels, cl.labels_)
    assert cl.converged_ is True


def test_visual_first():
    kin, vis, key, group = _nested()
    cl = PointNestedClusterer(order="visual-first").fit(kin, vis, order_key=key)
    labels = cl.assign(kin, vis)
    # outer on the visual part: C (mean key 0.35) is Z1, D (0.55) Z2; inside each, A before B
    assert _names_by_group(labels, group) == {0: "Z1.K1", 1: "Z2.K1", 2: "Z1.K2", 3: "Z2.K2"}


def test_order_key_decides_the_names():
    kin, vis, key, group = _nested()
    cl = PointNestedClusterer().fit(kin, vis, order_key=1.0 - key)  # reversed time
    assert _names_by_group(cl.labels_, group) == {0: "K2.Z2", 1: "K2.Z1", 2: "K1.Z2", 3: "K1.Z1"}


@pytest.mark.parametrize("empty_vis", [None, "zero-width"])
def test_single_kinematic_modality_has_one_level(empty_vis):
    kin, vis, key, group = _nested()
    v = None if empty_vis is None else np.zeros((len(kin), 0))
    cl = PointNestedClusterer().fit(kin, v, order_key=key)
    names = _names_by_group(cl.labels_, group)
    assert names == {0: "K1", 1: "K1", 2: "K2", 3: "K2"}
    assert cl.inner_ == {}


def test_single_visual_modality():
    kin, vis, key, group = _nested()
    cl = PointNestedClusterer().fit(np.zeros((len(vis), 0)), vis, order_key=key)
    assert _names_by_group(cl.labels_, group) == {0: "Z1", 1: "Z2", 2: "Z1", 3: "Z2"}


def test_assign_new_points_to_the_fitted_clusters():
    kin, vis, key, group = _nested()
    cl = PointNestedClusterer().fit(kin, vis, order_key=key)
    fitted = _names_by_group(cl.labels_, group)
    nk, nv, _, ng = _nested(seed=9)  # fresh points around the same centres
    labels = cl.assign(nk, nv, draw=np.zeros(len(nk), int), seed=3)
    assert _names_by_group(labels, ng) == fitted


def test_identical_candidates_are_one_cluster():
    kin = np.ones((5, 2))
    cl = PointNestedClusterer().fit(kin, None)
    assert cl.labels_.tolist() == ["K1"] * 5
    assert cl.assign(np.array([[3.0, 4.0]]), None).tolist() == ["K1"]


def test_get_params():
    cl = PointNestedClusterer(alpha1=2.0, order="visual-first")
    p = cl.get_params()
    assert p["alpha1"] == 2.0 and p["order"] == "visual-first" and "truncation2" in p
    assert PointNestedClusterer(**p).get_params() == p


def test_split_levels():
    k, z = np.ones((3, 2)), np.ones((3, 1))
    (a, la), (b, lb) = split_levels(k, z, "kinematic-first")
    assert (la, lb) == ("K", "Z") and a is k and b is z
    (a, la), (b, lb) = split_levels(k, z, "visual-first")
    assert (la, lb) == ("Z", "K") and a is z
    (a, la), (b, lb) = split_levels(None, z, "kinematic-first")
    assert (la, lb, b) == ("Z", None, None)
    with pytest.raises(InputError, match="diagonal"):
        split_levels(k, z, "diagonal")
    with pytest.raises(ValueError, match="neither"):
        split_levels(None, np.zeros((3, 0)), "kinematic-first")


def test_cluster_name():
    assert cluster_name("K", 0) == "K1"
    assert cluster_name("K", 1, "Z", 0) == "K2.Z1"
    assert cluster_name("Z", 2, "K", 3) == "Z3.K4"


def test_typical_draw_rows():
    from tscdl_bayes.transitions.clustering import typical_draw_rows

    assert typical_draw_rows(None, 10) is None
    assert typical_draw_rows(np.zeros(10, int), 10) is None  # one draw: the point estimate
    draw = np.array([0, 0, 0, 1, 1, 2, 2, 2, 2, 3, 3, 3])  # counts 3, 2, 4, 3: median 3, first such draw is 0
    np.testing.assert_array_equal(typical_draw_rows(draw, 12), [0, 1, 2])
    np.testing.assert_array_equal(typical_draw_rows(np.array([5, 5, 7, 7, 7]), 5), [0, 1])


def test_pooled_near_copies_are_clustered_as_one_set():
    """25 near-copies of a set (candidates of 25 posterior draws) are one set's evidence: read as data the mixtures
    would see 25x the points and split; fitted on one draw, every copy gets the single set's cluster."""
    kin, vis, key, group = _nested()
    S = 25
    rng = np.random.default_rng(3)
    K = np.tile(kin, (S, 1)) + 0.05 * rng.normal(size=(S * len(kin), kin.shape[1]))
    V = np.tile(vis, (S, 1)) + 0.05 * rng.normal(size=(S * len(vis), vis.shape[1]))
    K[: len(kin)], V[: len(vis)] = kin, vis  # draw 0 is the set itself
    draw = np.repeat(np.arange(S), len(kin))
    single = PointNestedClusterer(random_state=0).fit(kin, vis, order_key=key)
    pooled = PointNestedClusterer(random_state=0).fit(K, V, sample_weight=np.full(len(K), 1 / S),
                                                      order_key=np.tile(key, S), draw=draw)
    assert len(pooled.labels_) == len(K)
    assert len(np.unique(single.labels_)) == 4
    for s in range(S):  # every draw's copy is clustered as the set
        np.testing.assert_array_equal(pooled.labels_[draw == s], single.labels_)
    np.testing.assert_array_equal(pooled.assign(K, V), pooled.labels_)
