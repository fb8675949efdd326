"""The only module that talks to ArviZ: a Bayesian fit as an InferenceData (``OUT/posterior.nc``).

Written against arviz 0.23 (``az.InferenceData`` of xarray Datasets).

Everything comes from the result (``SegmentationResult.draws``, :class:`~tscdl_bayes.result.PosteriorDraws`, and
the ELBO traces in its diagnostics), never from the fitted segmenter. Groups:

- ``posterior`` (chain = 1, draw = S): the change-point model's globals (``global_draws``: stick weights, component
  means and covariance factors, or A_k, b_k, Q_k and the transition matrix for the AR-HMM and SLDS), the transition-state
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

from tscdl_bayes.fileio import atomic_path
from tscdl_bayes.result import PosteriorDraws, SegmentationResult

__all__ = [
    "build_inference_data", "write_posterior", "load_posterior", "regime_draws", "sampler_summary", "plot_trace_png",
    "plot_forest_png", "plotted_transitions", "MAX_PLOTTED_TRANSITIONS",
]

#: per-regime summaries a change-point model's ``global_draws`` may export (SLDS / AR-HMM), and regime weights
REGIME_VARIABLES = ("spectral_radius", "dwell_time")
WEIGHT_VARIABLES = ("stick_weights", "weights")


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
    if result.settings.get("visual_features"):  # which features (and weights) the states used
        idata.posterior.attrs["visual_features"] = str(result.settings["visual_features"])
    with atomic_path(path) as tmp:
        idata.to_netcdf(str(tmp), engine="h5netcdf")
    return Path(path)


# -- reading posterior.nc back (report/inspect.py) --------------------------------------------------------------------
def load_posterior(path: str | Path):
    """``OUT/posterior.nc`` as an InferenceData (None when the file is absent or unreadable)."""
    import arviz as az

    path = Path(path)
    if not path.exists():
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        try:
            idata = az.from_netcdf(str(path), engine="h5netcdf")
            for group in idata.groups():  # read once: the plots would read the file again per variable and row
                getattr(idata, group).load()
            return idata
        except Exception:  # noqa: BLE001 - a foreign or truncated file: the report says it is unreadable
            return None


def _interval(values: np.ndarray, mass: float = 0.9) -> dict[str, float]:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not len(v):
        return {"mean": float("nan"), "lo": float("nan"), "hi": float("nan")}
    q = (1 - mass) / 2
    return {"mean": float(v.mean()), "lo": float(np.quantile(v, q)), "hi": float(np.quantile(v, 1 - q))}


def regime_draws(idata, mass: float = 0.9) -> dict[str, list[dict[str, float]]]:
    """Per-regime posterior mean and central interval of every per-regime variable the fit exported:
    ``spectral_radius`` (max |eig A_k|) and ``dwell_time`` (1 / (1 - P_kk)) for the dynamics models, and the
    regime ``weight`` (stick weights or mixture weights). name -> one dict (mean, lo, hi) per regime index."""
    out: dict[str, list[dict[str, float]]] = {}
    if idata is None or "posterior" not in idata.groups():
        return out
    post = idata.posterior
    for name in REGIME_VARIABLES + WEIGHT_VARIABLES:
        if name not in post.data_vars or post[name].ndim != 3:  # (chain, draw, regime)
            continue
        arr = post[name].values.reshape(-1, post[name].shape[-1])
        key = "weight" if name in WEIGHT_VARIABLES else name
        if key in out:
            continue
        out[key] = [_interval(arr[:, k], mass) for k in range(arr.shape[1])]
    return out


def sampler_summary(idata, var_names: list[str] | None = None):
    """``az.summary`` (mean, sd, HDI, R-hat, bulk/tail ESS) of the scalar-per-regime globals: the NUTS
    diagnostics. ``posterior.nc`` holds one chain, so R-hat is the split R-hat of its two halves (a chain still
    drifting has halves that disagree). A pandas DataFrame, or None when there is nothing to summarise."""
    import arviz as az

    if idata is None or "posterior" not in idata.groups():
        return None
    names = var_names or [v for v in REGIME_VARIABLES + WEIGHT_VARIABLES if v in idata.posterior.data_vars]
    if not names:
        return None
    import xarray as xr

    post = idata.posterior[names]
    if post.sizes["chain"] == 1 and post.sizes["draw"] >= 8:  # one chain: R-hat compares its two halves
        half = post.sizes["draw"] // 2
        first = post.isel(draw=slice(0, half))
        second = post.isel(draw=slice(half, 2 * half)).assign_coords(draw=first["draw"].values)
        post = xr.concat([first, second], dim="chain").assign_coords(chain=[0, 1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return az.summary(post, hdi_prob=0.9)


def _plot_png(draw, path: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        axes = draw()
    fig = np.ravel(axes)[0].figure
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=80, format="png")
    plt.close(fig)
    return Path(path)


#: transition times drawn in the ArviZ plots of a model without per-regime globals (every one is in posterior.nc);
#: a plot's cost grows with its rows, and 40 rows already fill the figure
MAX_PLOTTED_TRANSITIONS = 40


def _plot_vars(idata, var_names):
    names = var_names or [v for v in REGIME_VARIABLES + WEIGHT_VARIABLES if v in idata.posterior.data_vars]
    if not names:
        names = [v for v in ("transition_time",) if v in idata.posterior.data_vars]
    return names


def plotted_transitions(idata, var_names: list[str] | None = None) -> tuple[int, int] | None:
    """(transition times drawn, transition times in the fit) when the plots show transition times, else None."""
    names = _plot_vars(idata, var_names) if idata is not None else []
    if "transition_time" not in names:
        return None
    n = int(idata.posterior.sizes.get("transition_id", 0))
    return min(n, MAX_PLOTTED_TRANSITIONS), n


def _shown(idata, names):
    """``idata`` with only the first ``MAX_PLOTTED_TRANSITIONS`` transition times when those are plotted."""
    shown = plotted_transitions(idata, names)
    if shown is None or shown[0] == shown[1]:
        return idata
    import arviz as az

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return az.InferenceData(posterior=idata.posterior[names].isel(transition_id=slice(0, shown[0])))


def plot_trace_png(idata, path: str | Path, var_names: list[str] | None = None) -> Path | None:
    """``az.plot_trace`` of the per-regime globals (or the transition times) saved as a PNG."""
    import arviz as az

    names = _plot_vars(idata, var_names) if idata is not None else []
    if not names:
        return None
    idata = _shown(idata, names)
    return _plot_png(lambda: az.plot_trace(idata, var_names=names, compact=True, figsize=(9, 2.2 * len(names))), path)


def plot_forest_png(idata, path: str | Path, var_names: list[str] | None = None) -> Path | None:
    """``az.plot_forest`` (90% HDI) of the same variables, one panel each (their scales differ), as a PNG."""
    import arviz as az
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = _plot_vars(idata, var_names) if idata is not None else []
    if not names:
        return None
    idata = _shown(idata, names)
    n_rows = max(int(np.prod(idata.posterior[v].shape[2:])) for v in names)

    def draw():
        fig, axes = plt.subplots(1, len(names), figsize=(3.6 * len(names), 0.9 + 0.28 * min(n_rows, 30)),
                                 squeeze=False)
        for ax, name in zip(axes[0], names):
            az.plot_forest(idata, var_names=[name], hdi_prob=0.9, combined=True, ax=ax, textsize=8)
        return axes

    return _plot_png(draw, path)
