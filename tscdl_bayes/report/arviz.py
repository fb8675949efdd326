"""The only module that talks to ArviZ: a Bayesian fit as an InferenceData (``OUT/posterior.nc``).

Written against arviz 0.23 (``az.InferenceData`` of xarray Datasets). Groups:

- ``posterior`` (chain = 1, draw = S): the change-point model's globals (``global_draws``: stick weights, component
  means and covariance factors, or A_k, b_k, Q_k and the transition matrix for the SLDS), the transition-state
  mixture's globals (prefixed ``ts_``), and from the S joint regime-path draws: per cluster ``cluster_survives``
  and ``cluster_coverage``, per predicted transition (dim ``transition_id``, e.g. ``demo01:K2@22``)
  ``transition_time`` (frame, 1-based; NaN in draws without it; a window model's straddle offset included,
  ``transitions/stage.py``) and ``transition_exists``. These are joint draws: draw s of every global is the draw
  behind regime path s (the change-point model's ``global_draws`` and ``posterior`` share one random stream; the
  transition-state mixture's draw s is the one that clustered path s's candidates).
- ``sample_stats``: ``elbo`` per restart and step (NaN-padded), and ``elbo_ts`` for the transition-state mixture.
- ``observed_data``: the states x(t) the model saw, with each row's demo and 1-based frame as coordinates.

Moving to arviz 1.x (DataTree) changes only ``_to_inference_data``.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from tscdl_bayes.data.demo import DemoSet
from tscdl_bayes.fileio import atomic_path
from tscdl_bayes.result import SegmentationResult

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


def _variables(segmenter, result: SegmentationResult, seed: int) -> tuple[dict, dict]:
    """name -> (array with leading draw axis, dims) and the coordinates."""
    S = int(result.n_draws)
    variables: dict[str, tuple[np.ndarray, tuple[str, ...]]] = {}
    cp = segmenter.changepoints_
    if hasattr(cp, "global_draws"):
        variables.update(cp.global_draws(S, seed))
    ts = segmenter.clusterer_
    if hasattr(ts, "global_draws"):
        for name, (arr, dims) in ts.global_draws(S, seed).items():
            variables[f"ts_{name}"] = (arr, tuple(f"ts_{d}" for d in dims))
    stage = segmenter.stage_
    pr = stage.pruning
    variables["cluster_survives"] = (pr.survives.astype(np.int8), ("cluster",))
    variables["cluster_coverage"] = (pr.coverage.astype(float), ("cluster",))
    times = np.full((S, len(stage.transitions)), np.nan)
    for j, (draws, t) in enumerate(stage.event_draws):
        times[draws, j] = t + 1.0
    variables["transition_time"] = (times, ("transition_id",))
    variables["transition_exists"] = (np.isfinite(times).astype(np.int8), ("transition_id",))
    coords = {
        "cluster": list(pr.clusters),
        "transition_id": [f"{t.demo}:{t.cluster}@{t.frame + 1}" for t in stage.transitions],
        "transition_demo": ("transition_id", [t.demo for t in stage.transitions]),
    }
    return variables, coords


def _to_inference_data(variables, coords, elbo, elbo_ts, space):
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
    if space is not None:
        x = np.vstack(space.states)
        demo = np.concatenate([[d] * len(s) for d, s in zip(space.ids, space.states)])
        frame = np.concatenate([np.arange(1, len(s) + 1) for s in space.states])
        observed = xr.Dataset(
            {"x": (("obs", "state"), x)},
            coords={"obs": np.arange(len(x)), "state": list(space.columns), "obs_demo": ("obs", demo),
                    "obs_frame": ("obs", frame)},
        )
    groups = {"posterior": posterior, "sample_stats": sample_stats}
    if observed is not None:
        groups["observed_data"] = observed
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return az.InferenceData(**groups)


def build_inference_data(segmenter, result: SegmentationResult, demos: DemoSet | None = None, seed: int = 0):
    """The InferenceData of a fitted Bayesian segmenter and its result."""
    variables, coords = _variables(segmenter, result, seed)
    elbo = _elbo_traces(getattr(segmenter.changepoints_, "diagnostics_", {}))
    elbo_ts = _elbo_traces(getattr(segmenter.clusterer_, "diagnostics_", {}))
    return _to_inference_data(variables, coords, elbo, elbo_ts, getattr(segmenter, "space_", None))


def write_posterior(segmenter, result: SegmentationResult, demos: DemoSet | None, path: str | Path) -> Path:
    """Write ``posterior.nc`` (netCDF4 via h5netcdf) atomically."""
    idata = build_inference_data(segmenter, result, demos, seed=result.seed or 0)
    with atomic_path(path) as tmp:
        idata.to_netcdf(str(tmp), engine="h5netcdf")
    return Path(path)
