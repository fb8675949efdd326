"""Posterior inspection: regimes from the path, clusters, diagnostics — all from the result (and posterior.nc)."""

from __future__ import annotations

import numpy as np
import pytest

from tscdl_bayes.report.inspect import cluster_table, fit_diagnostics, regime_table, run_warnings
from tscdl_bayes.result import SegmentationResult, Transition, TransitionCluster


def _result(**kw):
    base = dict(model="m", settings={}, seed=0, demo_ids=["a", "b"], n_frames=[6, 4], transitions=[], clusters=[],
                p_transition={}, regimes={"a": np.array([-1, 0, 0, 1, 1, 1]), "b": np.array([1, 1, 0, 0])},
                n_draws=1)
    base.update(kw)
    return SegmentationResult(**base)


def test_regimes_cover_the_frames_of_the_path():
    rows = {r["regime"]: r for r in regime_table(_result(), {"dwell_time": [{"mean": 3.0, "lo": 2, "hi": 4}]})}
    assert rows[0]["demos"] == {"a": [[2, 3]], "b": [[3, 4]]}  # 1-based runs
    assert rows[1]["demos"] == {"a": [[4, 6]], "b": [[1, 2]]}
    assert rows[0]["n_frames"] == 4 and rows[1]["n_frames"] == 5
    assert rows[0]["share"] == pytest.approx(4 / 9) and rows[1]["mean_run"] == pytest.approx(2.5)
    assert rows[0]["dwell_time"]["mean"] == 3.0 and "dwell_time" not in rows[1]  # exported for regime 0 only


def test_cluster_times_and_members():
    ts = [Transition("a", 4, "K1", t_mean=4.0), Transition("b", 6, "K1", t_mean=7.0), Transition("a", 9, "K2")]
    cl = [TransitionCluster("K1", None, True, 1.0, 1.0, 1.0, 1.0, 2.0), TransitionCluster("K2", None, False, 0.0,
                                                                                          0.5, 0.5, 0.5, 1.0)]
    rows = {r["id"]: r for r in cluster_table(_result(transitions=ts, clusters=cl, n_frames=[10, 10]))}
    assert rows["K1"]["time_mean"] == pytest.approx(6.5)  # 1-based mean of 5 and 8
    assert rows["K1"]["time_sd"] == pytest.approx(np.std([5, 8], ddof=1))
    assert rows["K1"]["demos"] == ["a", "b"] and rows["K2"]["survives"] is False


def test_diagnostics_read_elbo_traces_and_flag_disagreement():
    res = _result(diagnostics={"changepoints": {"elbo": [[-10, -5, -1], [-10, -8, -6]], "converged": True}})
    diag = fit_diagnostics(res)
    assert diag["final_elbo"] == [-1, -6] and diag["inference"] == "svi"
    assert any("final ELBOs differ" in w for w in run_warnings(res, diag))
    res.diagnostics["changepoints"]["elbo"] = [[-10, -5, -1.0], [-10, -8, -1.001]]
    assert not any("Restarts" in w for w in run_warnings(res))


def test_posterior_regime_draws_come_from_posterior_nc(tmp_path):
    import arviz as az
    import xarray as xr

    from tscdl_bayes.report.inspect import inspect_result

    rng = np.random.default_rng(0)
    post = xr.Dataset({"spectral_radius": (("chain", "draw", "regime"), rng.uniform(0.5, 0.9, (1, 50, 2))),
                       "stick_weights": (("chain", "draw", "regime"), rng.dirichlet([1, 1], (1, 50)))})
    path = tmp_path / "posterior.nc"
    az.InferenceData(posterior=post).to_netcdf(str(path), engine="h5netcdf")
    info = inspect_result(_result(posterior_path=str(path)))
    r0 = info["regimes"][0]
    assert r0["spectral_radius"]["mean"] == pytest.approx(post["spectral_radius"].values[0, :, 0].mean())
    assert r0["weight"]["lo"] <= r0["weight"]["mean"] <= r0["weight"]["hi"]


def test_random_feature_weights_are_a_warning():
    res = _result(settings={"visual_features": "vgg16 conv5; weights RANDOM weights (weights=none)"})
    assert any("randomly initialised" in w for w in run_warnings(res))
    assert any("randomly initialised" in w for w in run_warnings(_result(), summary={
        "data": {"features": {"random_weights": True}}}))
    assert not any("randomly" in w for w in run_warnings(_result()))


def test_nuts_fits_get_arviz_rhat_and_ess_and_a_warning_when_not_mixed(tmp_path):
    import arviz as az
    import xarray as xr

    rng = np.random.default_rng(0)
    mixed = rng.normal(0.8, 0.01, (1, 200, 2))
    drifting = mixed + np.linspace(0, 1, 200)[None, :, None]  # a chain still moving: split R-hat >> 1
    for draws, bad in ((mixed, False), (drifting, True)):
        path = tmp_path / f"posterior-{bad}.nc"
        az.InferenceData(posterior=xr.Dataset({"spectral_radius": (("chain", "draw", "regime"), draws)})).to_netcdf(
            str(path), engine="h5netcdf")
        res = _result(posterior_path=str(path), diagnostics={"changepoints": {"inference": "nuts", "converged": True}})
        from tscdl_bayes.report.inspect import inspect_result

        info = inspect_result(res)
        rows = info["diagnostics"]["nuts"]
        assert [r["variable"] for r in rows] == ["spectral_radius[0]", "spectral_radius[1]"]
        assert all(r["ess_bulk"] > 0 for r in rows)
        assert any("NUTS has not mixed" in w for w in info["warnings"]) is bad


def test_the_models_domain_warning_and_over_segmentation_reach_the_read_first_box():
    short = "demos of median length 45 frames hold fewer than four minimum durations (24 frames): use slds or arhmm"
    res = _result(diagnostics={"changepoints": {"warning": short}})
    assert short in run_warnings(res)
    counts = {"a": {"mean": 12.0, "lo": 11, "hi": 13}, "b": {"mean": 10.0, "lo": 9, "hi": 11}}
    cl = [TransitionCluster("K1", None, True, 1.0, 1.0, 1.0, 1.0, 2.0)]
    over = run_warnings(_result(clusters=cl, diagnostics={"transitions": {"transition_counts": counts}}))
    assert any("11.0 transitions per demo but only 1 surviving" in w for w in over)
    few = {"a": {"mean": 2.0, "lo": 2, "hi": 2}, "b": {"mean": 3.0, "lo": 3, "hi": 3}}
    assert not any("over-segmentation" in w for w in run_warnings(
        _result(clusters=cl, diagnostics={"transitions": {"transition_counts": few}})))
    assert not any("minimum durations" in w for w in run_warnings(_result(clusters=cl)))
