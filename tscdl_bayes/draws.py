"""The joint posterior draws of a fit as plain arrays (``SegmentationResult.draws``; ``posterior.nc`` is written
from them by :mod:`tscdl_bayes.report.arviz`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from tscdl_bayes.result import PosteriorDraws

__all__ = ["posterior_draws"]


def posterior_draws(fitted: dict[str, Any], n_draws: int, seed: int = 0) -> PosteriorDraws:
    """The joint draws of a fit as plain arrays (the result carries them; ``posterior.nc`` is written from them):
    S draws of both mixtures' globals, each cluster's survival and coverage in each draw, and each reported
    transition's frame in the draws that have it."""
    S = int(n_draws)
    variables: dict[str, tuple[np.ndarray, tuple[str, ...]]] = {}
    cp, ts, stage, space = fitted["changepoints"], fitted["clusterer"], fitted["stage"], fitted["space"]
    if hasattr(cp, "global_draws"):
        variables.update(cp.global_draws(S, seed))
    if hasattr(ts, "global_draws"):
        for name, (arr, dims) in ts.global_draws(S, seed).items():
            variables[f"ts_{name}"] = (arr, tuple(f"ts_{d}" for d in dims))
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
    return PosteriorDraws(
        variables=variables,
        coords=coords,
        states=np.vstack(space.states),
        state_columns=list(space.columns),
        state_demo=np.concatenate([[d] * len(s) for d, s in zip(space.ids, space.states)]),
        state_frame=np.concatenate([np.arange(1, len(s) + 1) for s in space.states]),
    )
