"""What keeps the report's plots cheap on long recordings: traces thinned to their envelope, at most
``MAX_PLOTTED_TRANSITIONS`` transition times in the ArviZ plots."""

from __future__ import annotations

import numpy as np

from tscdl_bayes.report.arviz import (
    MAX_PLOTTED_TRANSITIONS,
    plot_forest_png,
    plot_trace_png,
    plotted_transitions,
)
from tscdl_bayes.report.plots import plot_points


def test_a_thinned_trace_keeps_its_envelope_in_order():
    rng = np.random.default_rng(0)
    x = np.arange(1, 50_001, dtype=float)
    y = np.cumsum(rng.normal(size=len(x)))
    y[123] = np.nan
    tx, ty = plot_points(x, y, max_points=2000)
    assert len(tx) <= 2002 and np.all(np.diff(tx) > 0)
    assert tx[0] == x[0] and tx[-1] == x[-1]
    assert np.nanmin(ty) == np.nanmin(y) and np.nanmax(ty) == np.nanmax(y)
    runs = np.array_split(np.arange(len(x)), 1000)  # every run's extremes are among the points kept
    kept = set(tx.astype(int) - 1)
    for r in runs[::97]:
        assert r[np.nanargmin(y[r])] in kept and r[np.nanargmax(y[r])] in kept
    short = np.arange(10.0)
    assert plot_points(short, short)[1] is short


def test_the_arviz_plots_draw_the_first_transition_times(tmp_path):
    import arviz as az
    import xarray as xr

    n = MAX_PLOTTED_TRANSITIONS + 25
    times = np.random.default_rng(1).normal(loc=np.arange(n) * 10.0, size=(1, 50, n))
    post = xr.Dataset({"transition_time": (("chain", "draw", "transition_id"), times)},
                      coords={"transition_id": [f"d1:K1@{10 * i}" for i in range(n)]})
    idata = az.InferenceData(posterior=post)
    assert plotted_transitions(idata) == (MAX_PLOTTED_TRANSITIONS, n)
    assert plot_trace_png(idata, tmp_path / "trace.png").stat().st_size > 0
    assert plot_forest_png(idata, tmp_path / "forest.png").stat().st_size > 0
    few = az.InferenceData(posterior=post.isel(transition_id=slice(0, 5)))
    assert plotted_transitions(few) == (5, 5)
