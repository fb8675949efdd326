"""The only module that talks to ArviZ: a Bayesian fit as an InferenceData (``OUT/posterior.nc``).

Written against arviz 0.23 (``az.InferenceData`` of xarray Datasets).

Everything comes from the result (``SegmentationResult.draws``, :class:`~tscdl_bayes.result.PosteriorDraws`, and
the ELBO traces in its diagnostics), never from the fitted segmenter. Groups:

- ``posterior`` (chain = 1, draw = S): the change-point model's globals (``global_draws``: stick weights, component
  means and covariance factors, or A_k, b_k, Q_k and the transition matrix for the AR-HMM and SLDS), the transition-state
  mixture's globals (prefixed ``ts_``), and from the S joint regime-path draws: per cluster ``cluster_survives``
  and ``cluster_coverage``, per predicted transition (dim ``transition_id``, e.g. ``demo01:K2@22``)
  ``transition_time`` (frame, 1-based; NaN in draws without it) and ``transition_exists``.
- ``sample_stats``: ``elbo`` per restart and step (NaN-padded), and ``elbo_ts`` for the transition-state mixture.
- ``observed_data``: the states x(t) the model saw, with each row's demo and 1-based frame as coordinates.

Moving to arviz 1.x (DataTree) changes only ``_to_inference_data``.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from tscdl_bayes.fileio import atomic_path
from tscdl_bayes.result import PosteriorDraws, SegmentationResult

__all__ = ["build_inference_data", "write_posterior"]


def _elbo_traces(diag: dict) -> np.ndarray | None:
    traces = diag.get("elbo") if isinstance(diag, dict) else None
    if traces is None and isinstance(diag, dict):
        traces = diag.get("elbo_traces")
    if not traces:
        return None
    if np.ndim(traces[0]) == 0:
        traces = [traces]
    width = max(len(t) for t in traces)
    out = np.full((len(traces), width), np.nan)
    for r, t in enumerate(traces):
        out[r, : len(t)] = t
    return out


def _to_inference_data(variables, coords, elbo, elbo_ts, draws: PosteriorDraws):
    import arviz as az
    import xarray as xr

    data_vars = {}
    dim_coords: dict[str, object] = {}
    for name, (arr, dims) in variables.items():
        arr = np.asarray(arr)
        if arr.ndim != len(dims) + 1:
            raise ValueError(f"posterior variable {name}: shape {arr.shape} does not match dims {dims}")
        data_vars[name] = (("chain", "draw", *dims), arr[None, ...])
        for d, n in zip(dims, arr.shape[1:]):
            if d not in coords and d not in dim_coords:
                dim_coords[d] = np.arange(n)
    S = next(iter(variables.values()))[0].shape[0]
    post_coords = {"chain": [0], "draw": np.arange(S), **dim_coords}
    for k, v in coords.items():
        post_coords[k] = v
    posterior = xr.Dataset(data_vars, coords=post_coords)
    stats = {}
    if elbo is not None:
        stats["elbo"] = (("restart", "step"), elbo)
    if elbo_ts is not None:
        stats["elbo_ts"] = (("ts_restart", "ts_step"), elbo_ts)
    sample_stats = xr.Dataset(stats)
    observed = None
    if draws.states is not None:
        x = draws.states
        observed = xr.Dataset(
            {"x": (("obs", "state"), x)},
            coords={"obs": np.arange(len(x)), "state": list(draws.state_columns), "obs_demo": ("obs", draws.state_demo),
                    "obs_frame": ("obs", draws.state_frame)},
        )
    groups = {"posterior": posterior, "sample_stats": sample_stats}
    if observed is not None:
        groups["observed_data"] = observed
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return az.InferenceData(**groups)


def build_inference_data(result: SegmentationResult):
    """The InferenceData of a Bayesian result, from its draws (``result.draws``) and ELBO traces (diagnostics)."""
    if result.draws is None:
        raise ValueError("this result carries no posterior draws (a point estimate, predict(), or a loaded result)")
    diag = result.diagnostics or {}
    elbo = _elbo_traces(diag.get("changepoints", {}))
    elbo_ts = _elbo_traces((diag.get("transitions") or {}).get("clusterer", {}))
    return _to_inference_data(result.draws.variables, result.draws.coords, elbo, elbo_ts, result.draws)


def write_posterior(result: SegmentationResult, path: str | Path) -> Path:
    """Write ``posterior.nc`` (netCDF4 via h5netcdf) atomically."""
    idata = build_inference_data(result)
    with atomic_path(path) as tmp:
        idata.to_netcdf(str(tmp), engine="h5netcdf")
    return Path(path)
