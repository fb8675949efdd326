"""The nested transition-state mixture in Pyro: recovery of known nested clusters, names, weights, joint draws."""

from __future__ import annotations

import pickle
import warnings

import numpy as np
import pyro
import pyro.distributions as dist
import pytest
import torch
from pyro.infer import Trace_ELBO, TraceEnum_ELBO, config_enumerate
from sklearn.metrics import adjusted_rand_score

from tscdl_bayes.inference.mixture_components import ComponentPrior
from tscdl_bayes.inference.svi import ConvergenceWarning
from tscdl_bayes.transitions.bayes_clustering import BayesNestedClusterer
from tscdl_bayes.transitions.nested_mixture import nested_model
from tscdl_bayes.transitions.clustering import PointNestedClusterer, TransitionClusterer

FAST = dict(num_steps=150, restarts=1, random_state=0)


def nested_data(n=12, seed=0):
    """2 kinematic groups x 2 visual subgroups; order_key = the group's 'time' (group 0 first, subgroup 0 first)."""
    rng = np.random.default_rng(seed)
    kc = np.array([[0.0, 0.0], [6.0, 6.0]])
    vc = np.array([[[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]], [[0.0, 5.0, 0.0], [0.0, 0.0, 5.0]]])
    kin, vis, truth, key = [], [], [], []
    for a in range(2):
        for b in range(2):
            for _ in range(n):
                kin.append(kc[a] + 0.3 * rng.normal(size=2))
                vis.append(vc[a, b] + 0.3 * rng.normal(size=3))
                truth.append(2 * a + b)
                key.append(a + 0.3 * b + 0.05 * rng.random())
    return np.array(kin), np.array(vis), np.array(truth), np.array(key)


@pytest.fixture(scope="module")
def data():
    return nested_data()


@pytest.fixture(scope="module")
def fitted(data):
    kin, vis, _, key = data
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return BayesNestedClusterer(**FAST).fit(kin, vis, order_key=key)


def test_interchangeable_with_the_point_clusterer():
    assert issubclass(BayesNestedClusterer, TransitionClusterer)
    assert issubclass(PointNestedClusterer, TransitionClusterer)


def test_recovers_nested_clusters_named_in_task_order(fitted, data):
    _, _, truth, _ = data
    names = fitted.labels_
    assert adjusted_rand_score(truth, names) == pytest.approx(1.0)
    # K1 holds the earliest group, and inside each outer cluster Z1 the earlier subgroup
    expected = {0: "K1.Z1", 1: "K1.Z2", 2: "K2.Z1", 3: "K2.Z2"}
    assert [expected[t] for t in truth] == list(names)
    assert fitted.diagnostics_["n_outer_used"] == 2


def test_assign_uses_one_joint_draw_per_draw_id(fitted, data):
    kin, vis, truth, _ = data
    draw = np.tile([0, 1, 2], len(kin) // 3 + 1)[: len(kin)]
    a = fitted.assign(kin, vis, draw=draw, seed=4)
    b = fitted.assign(kin, vis, draw=draw, seed=4)
    assert np.array_equal(a, b)  # same seed, same draws
    assert adjusted_rand_score(truth, a) == pytest.approx(1.0)  # clear clusters: every draw agrees
    # the globals of draw id d do not depend on which other ids are present, nor on the candidates
    g1, _ = fitted._draw_globals(2, seed=4)
    g2, _ = fitted._draw_globals(2, seed=4)
    g3, _ = fitted._draw_globals(1, seed=4)
    assert all(torch.equal(g1[k], g2[k]) for k in g1)
    assert any(not torch.equal(g1[k], g3[k]) for k in g1)
    sub = fitted.assign(kin[draw == 2], vis[draw == 2], draw=draw[draw == 2], seed=4)
    assert np.array_equal(sub, a[draw == 2])


def test_visual_first_and_single_modality_names(data):
    kin, vis, truth, key = data
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        vf = BayesNestedClusterer(order="visual-first", **FAST).fit(kin, vis, order_key=key)
        assert all(n.startswith("Z") and ".K" in n for n in vf.labels_)
        one = BayesNestedClusterer(**FAST).fit(kin, None, order_key=key)
        zero = BayesNestedClusterer(**FAST).fit(kin, np.zeros((len(kin), 0)), order_key=key)
    assert set(one.labels_) == {"K1", "K2"} and list(one.labels_) == list(zero.labels_)
    assert adjusted_rand_score(truth // 2, one.labels_) == pytest.approx(1.0)
    assert set(one.assign(kin, None, draw=np.zeros(len(kin), int))) == {"K1", "K2"}


def _delta_guide(values, K1, K2):
    def guide(A, B):
        with pyro.plate("outer_sticks", K1 - 1):
            pyro.sample("outer_beta", dist.Delta(values["outer_beta"]))
        with pyro.plate("outer_component", K1):
            for k in ("mu", "sigma"):
                pyro.sample(f"outer_{k}", dist.Delta(values[f"outer_{k}"], event_dim=1))
        with pyro.plate("inner_outer", K1, dim=-2):
            with pyro.plate("inner_sticks", K2 - 1, dim=-1):
                pyro.sample("inner_beta", dist.Delta(values["inner_beta"]))
            with pyro.plate("inner_component", K2, dim=-1):
                for k in ("mu", "sigma"):
                    pyro.sample(f"inner_{k}", dist.Delta(values[f"inner_{k}"], event_dim=1))

    return guide


def test_weighted_closed_form_equals_the_enumerated_model():
    """Equal weights run the enumerated model under poutine.scale, unequal ones the written-out marginal: they agree,
    and S copies of a candidate at weight 1/S count as the candidate once."""
    g = torch.Generator().manual_seed(0)
    A = torch.randn(5, 2, generator=g, dtype=torch.float64)
    B = torch.randn(5, 3, generator=g, dtype=torch.float64)
    K1, K2 = 3, 2
    pa, pb = ComponentPrior(dim=2, covariance="diagonal"), ComponentPrior(dim=3, covariance="diagonal")
    values = {
        "outer_beta": torch.tensor([0.3, 0.6], dtype=torch.float64),
        "outer_mu": torch.randn(K1, 2, generator=g, dtype=torch.float64),
        "outer_sigma": torch.rand(K1, 2, generator=g, dtype=torch.float64) + 0.5,
        "inner_beta": torch.rand(K1, K2 - 1, generator=g, dtype=torch.float64) * 0.8 + 0.1,
        "inner_mu": torch.randn(K1, K2, 3, generator=g, dtype=torch.float64),
        "inner_sigma": torch.rand(K1, K2, 3, generator=g, dtype=torch.float64) + 0.5,
    }
    guide = _delta_guide(values, K1, K2)
    def loss(A_, B_, scale, weight):
        model = config_enumerate(lambda A, B: nested_model(A, B, K1, K2, pa, pb, 1.0, 1.0, scale, weight), "parallel")
        elbo = TraceEnum_ELBO(max_plate_nesting=2) if weight is None else Trace_ELBO(max_plate_nesting=2)
        return elbo.loss(model, guide, A_, B_)

    enumerated = loss(A, B, 0.25, None)
    closed = loss(A, B, 1.0, torch.full((5,), 0.25, dtype=torch.float64))
    assert enumerated == pytest.approx(closed, rel=1e-10)
    once = loss(A, B, 1.0, None)
    copies = loss(A.repeat(4, 1), B.repeat(4, 1), 0.25, None)
    assert copies == pytest.approx(once, rel=1e-10)


def test_unequal_weights_fit(data):
    kin, vis, truth, key = data
    w = np.where(truth == 3, 0.2, 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        c = BayesNestedClusterer(**FAST).fit(kin, vis, sample_weight=w, order_key=key)
    assert "closed-form" in c.diagnostics_["weights"]
    assert adjusted_rand_score(truth, c.labels_) == pytest.approx(1.0)


def test_edge_cases():
    c = BayesNestedClusterer(**FAST)
    assert len(c.fit(np.zeros((0, 2)), None).labels_) == 0
    assert len(c.assign(np.zeros((0, 2)), None)) == 0
    assert list(c.fit(np.ones((1, 2)), np.ones((1, 3))).labels_) == ["K1.Z1"]
    same = c.fit(np.ones((6, 2)), np.ones((6, 3)))
    assert set(same.labels_) == {"K1.Z1"}
    assert set(same.assign(np.ones((2, 2)), np.ones((2, 3)), draw=[0, 1])) == {"K1.Z1"}
    assert same.global_draws(3) == {}


def test_global_draws_diagnostics_and_pickle(fitted, data):
    kin, vis, _, _ = data
    g = fitted.global_draws(n_draws=4, seed=0)
    assert g["outer_weights"][0].shape == (4, fitted.K1_) and g["outer_weights"][1] == ("outer_component",)
    assert g["inner_weights"][0].shape == (4, fitted.K1_, fitted.K2_)
    np.testing.assert_allclose(g["inner_weights"][0].sum(-1), 1.0)
    assert g["inner_mu"][1] == ("outer_component", "inner_component", "inner_feature")
    d = fitted.diagnostics_
    assert len(d["elbo"]) == 1 and isinstance(d["converged"], bool) and d["seconds"] > 0
    loaded = pickle.loads(pickle.dumps(fitted))
    pyro.clear_param_store()
    assert np.array_equal(loaded.assign(kin, vis, draw=np.zeros(len(kin), int), seed=2),
                          fitted.assign(kin, vis, draw=np.zeros(len(kin), int), seed=2))


def _wide_correlated(n_demos=16, seed=0):
    """3 transitions per demo whose 40-d kinematic and 100-d visual parts are linear lifts of a 2-d state, with
    per-demo offsets and tiny noise (as stacked robot/CNN features are): one cluster per transition."""
    rng = np.random.default_rng(seed)
    lift_k, lift_z = rng.normal(size=(2, 40)), rng.normal(size=(2, 100))
    centres = np.array([[-6.0, 0.0], [0.0, 6.0], [6.0, 0.0]])
    kin, vis, truth = [], [], []
    for _ in range(n_demos):
        for c, centre in enumerate(centres):
            x = centre + rng.uniform(-1, 1, size=2)
            kin.append(x @ lift_k + 0.01 * rng.normal(size=40))
            vis.append(x @ lift_z + 0.01 * rng.normal(size=100))
            truth.append(c)
    return np.array(kin), np.array(vis), np.array(truth)


def test_wide_correlated_parts_are_not_split_by_demo():
    """Without the principal axes a diagonal mixture counts 100 correlated dimensions as 100 pieces of evidence and
    splits each transition's cluster by demo; with them every transition is one cluster reached by every demo."""
    kin, vis, truth = _wide_correlated()
    # pooled like 25 posterior draws of the same set: weights sum to one set's worth of candidates
    S = 25
    kin, vis, truth = np.tile(kin, (S, 1)), np.tile(vis, (S, 1)), np.tile(truth, S)
    kin = kin + 0.01 * np.random.default_rng(1).normal(size=kin.shape)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        c = BayesNestedClusterer(num_steps=300, restarts=1, random_state=0).fit(
            kin, vis, sample_weight=np.full(len(truth), 1.0 / S), draw=np.repeat(np.arange(S), len(truth) // S))
    assert c.scaler_a_.projection.axes.shape == (4, 40)  # 48 candidates' worth -> 4 axes
    assert c.scaler_b_.projection.axes.shape == (4, 100)
    names = np.asarray(c.labels_)
    assert len(np.unique(names)) == 3
    assert adjusted_rand_score(truth, names) == 1.0


def test_exported_globals_are_the_draws_assign_used(fitted):
    """Draw s of the export is the joint draw of the globals that ``assign`` uses for regime-path draw s."""
    g = fitted.global_draws(n_draws=4, seed=5)
    for s in range(4):
        used, _ = fitted._draw_globals(s, 5)
        for name, value in used.items():
            if name in g:
                np.testing.assert_array_equal(g[name][0][s], value.numpy())
