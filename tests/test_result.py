"""SegmentationResult: the one result type, its tables and its JSON round trip."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tscdl_bayes.result import (
    TRANSITION_COLUMNS,
    JackknifeWindow,
    SegmentationResult,
    Transition,
    TransitionCluster,
)

NAN = math.nan


def _bayes_result() -> SegmentationResult:
    return SegmentationResult(
        model="bayes-dpgmm",
        settings={"rho": 0.5, "interval": 0.9, "nested": {"class": "X", "alpha": 1.0}, "tuple": (1, 2)},
        seed=3,
        demo_ids=["b", "a"],  # demo order is the result's order, not alphabetical
        n_frames=[10, 8],
        transitions=[
            Transition("a", 5, "K2", p_exists=0.7, t_mean=5.2, t_lo=4.0, t_hi=6.0),
            Transition("b", 7, "K2", p_exists=0.3, t_mean=6.8, t_lo=6.0, t_hi=8.0),
            Transition("b", 2, "K1", p_exists=0.5, t_mean=2.0, t_lo=2.0, t_hi=2.0, jk_mean=2.0, jk_sd=0.5,
                       jk_hit=1.0),
            Transition("a", 1, "K1", p_exists=0.99, t_mean=1.0, t_lo=1.0, t_hi=1.0),
        ],
        clusters=[
            TransitionCluster("K1", None, True, 0.9, 0.8, 0.5, 1.0, 2.0, {"a": 1.0, "b": 0.6}, [0.1, -0.2]),
            TransitionCluster("K2", None, False, 0.2, 0.4, 0.0, 0.5, 1.5, {"a": 0.4, "b": 0.4}, [1.0, 2.0]),
        ],
        p_transition={"b": np.r_[NAN, np.linspace(0, 1, 8), NAN], "a": np.r_[NAN, np.full(6, 0.25), NAN]},
        regimes={"b": np.r_[-1, [0] * 4, [1] * 4, -1], "a": np.r_[-1, [2] * 6, -1]},
        n_draws=50,
        jackknife=[JackknifeWindow("b", 2.0, 0.5, 1.5, 2.5, 1.0, 1)],
        diagnostics={"elbo": [1.0, np.float64(2.0)], "converged": np.bool_(True), "n": np.int64(3)},
        timings={"total": 1.5},
    )


def _point_result() -> SegmentationResult:
    return SegmentationResult(
        model="tscdl-point", settings={}, seed=0, demo_ids=["x"], n_frames=[6],
        transitions=[Transition("x", 3, "K1"), Transition("x", 0, "K2")],
        clusters=[], p_transition={"x": np.zeros(6)}, regimes={"x": np.zeros(6, int)},
    )


def test_to_frame_columns_order_and_one_based_frames():
    frame = _bayes_result().to_frame()
    assert list(frame.columns) == TRANSITION_COLUMNS == [
        "demo", "frame", "cluster", "p_exists", "t_mean", "t_lo", "t_hi", "jk_mean", "jk_sd", "jk_hit"]
    # sorted by the result's demo order, then frame
    assert list(zip(frame["demo"], frame["frame"])) == [("b", 3), ("b", 8), ("a", 2), ("a", 6)]
    assert frame["frame"].dtype.kind == "i"
    row = frame.iloc[0]  # b, 0-based frame 2
    assert (row.t_mean, row.t_lo, row.t_hi, row.jk_mean) == (3.0, 3.0, 3.0, 3.0)  # times shifted to 1-based ...
    assert row.jk_sd == 0.5 and row.jk_hit == 1.0 and row.p_exists == 0.5  # ... spreads and probabilities not
    assert math.isnan(frame.iloc[1].jk_mean)
    assert frame.iloc[3].t_mean == pytest.approx(6.2)


def test_point_estimate_frame_leaves_probabilities_unknown():
    res = _point_result()
    frame = res.to_frame()
    assert frame["frame"].tolist() == [1, 4]
    assert frame[["p_exists", "t_mean", "jk_hit"]].isna().all().all()
    assert not res.is_bayesian and _bayes_result().is_bayesian


def test_predicted_frames_with_min_p():
    res = _bayes_result()
    assert {k: v.tolist() for k, v in res.predicted_frames().items()} == {"b": [], "a": [1, 5]}  # p > 0.5 strictly
    assert res.predicted_frames(0.25)["b"].tolist() == [2, 7]
    assert res.predicted_frames(None)["b"].tolist() == [2, 7]
    assert res.predicted_frames(0.9)["a"].tolist() == [1]
    # a point estimate's transitions (p unknown) always pass
    assert _point_result().predicted_frames(0.99)["x"].tolist() == [0, 3]
    assert [t.frame for t in res.transitions_for("b")] == [2, 7]


def test_clusters_frame_and_survivors():
    res = _bayes_result()
    frame = res.clusters_frame()
    assert list(frame.columns) == ["id", "parent", "survives", "p_survives", "coverage", "coverage_lo",
                                   "coverage_hi", "members"]
    assert frame["id"].tolist() == ["K1", "K2"] and frame["survives"].tolist() == [True, False]
    assert frame["p_survives"].tolist() == [0.9, 0.2]
    assert [c.id for c in res.surviving_clusters()] == ["K1"]
    assert list(_point_result().clusters_frame().columns)[0] == "id"  # empty but with its columns


def test_jackknife_frame_is_one_based():
    frame = _bayes_result().jackknife_frame()
    assert frame.iloc[0].to_dict() == {"demo": "b", "mean": 3.0, "sd": 0.5, "lo": 2.5, "hi": 3.5, "hit": 1.0,
                                       "n_runs": 1}
    assert _point_result().jackknife_frame().empty


def test_save_load_round_trip(tmp_path):
    res = _bayes_result()
    path = res.save(tmp_path / "sub" / "result.json")
    assert path.exists() and not list((tmp_path / "sub").glob(".*tmp"))
    data = json.loads(path.read_text())  # valid JSON: NaN written as null, numpy scalars as numbers
    assert data["p_transition"]["b"][0] is None and data["diagnostics"]["converged"] is True
    back = SegmentationResult.load(path)
    assert back.to_dict() == res.to_dict()
    assert back.demo_ids == ["b", "a"] and back.n_draws == 50 and back.seed == 3
    # transitions (NaN-aware), clusters, arrays and jackknife windows come back as they were
    for t0, t1 in zip(res.transitions, back.transitions):
        for k in TRANSITION_COLUMNS:
            a, b = getattr(t0, k), getattr(t1, k)
            assert (isinstance(a, float) and math.isnan(a) and math.isnan(b)) or a == b, k
    assert back.clusters == res.clusters
    assert back.jackknife == res.jackknife
    for d in res.demo_ids:
        np.testing.assert_array_equal(back.p_transition[d], res.p_transition[d])
        np.testing.assert_array_equal(back.regimes[d], res.regimes[d])
        assert back.regimes[d].dtype.kind == "i"
    assert back.to_frame().equals(res.to_frame())


def test_point_result_round_trip(tmp_path):
    res = _point_result()
    back = SegmentationResult.load(res.save(tmp_path / "r.json"))
    assert back.to_dict() == res.to_dict() and back.jackknife is None
    assert back.to_frame().equals(res.to_frame())
