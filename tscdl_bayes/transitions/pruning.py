"""Weighted pruning of transition-state clusters (Algorithm 1, steps 14-16; paper Section IV-D).

With normalised demo weights w_hat_i, a cluster C survives when the weighted fraction of demonstrations that reach
it exceeds rho:  sum_i w_hat_i 1(demo i has >= 1 transition state in C) > rho  (pruned when <= rho, as the paper
writes it). On a posterior the rule is applied to every joint draw: this gives, per cluster, P(survives) and the
distribution of its coverage; the point estimate is the one-draw case.

``level="inner"`` prunes the clusters of the inner level (the paper); ``level="outer"`` judges each outer cluster
as a whole (the original code, which pruned the visual level only) and keeps or drops its inner clusters with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tscdl_bayes.data.tables import natural_key
from tscdl_bayes.errors import InputError

__all__ = ["PruningResult", "prune_draws", "outer_of"]

LEVELS = ("inner", "outer")


def outer_of(name: str) -> str:
    """``K2.Z1`` -> ``K2``."""
    return str(name).split(".")[0]


@dataclass
class PruningResult:
    """Per-draw pruning outcome.

    ``clusters``: cluster names (sorted); ``coverage``: (S, C) weighted coverage per draw; ``survives``: (S, C)
    booleans; ``keep``: (M,) whether each candidate's cluster survived in its draw; ``reach``: (S, C, n_demos)
    whether demo i reached cluster c in draw s.
    """

    clusters: list[str]
    coverage: np.ndarray
    survives: np.ndarray
    keep: np.ndarray
    reach: np.ndarray
    rho: float
    level: str

    @property
    def p_survives(self) -> np.ndarray:
        return self.survives.mean(axis=0) if len(self.survives) else np.zeros(len(self.clusters))


def prune_draws(
    draw: np.ndarray,
    demo: np.ndarray,
    labels: np.ndarray,
    weights: np.ndarray,
    rho: float,
    n_draws: int,
    level: str = "inner",
) -> PruningResult:
    """Apply the weighted pruning rule to every draw (candidates given by their draw, demo and cluster label)."""
    if not 0.0 <= rho <= 1.0:
        raise InputError("rho", f"pruning factor {rho} is outside [0, 1]", "choose rho in [0, 1]")
    if level not in LEVELS:
        raise InputError("pruning_level", f"unknown pruning level {level!r}", "use inner or outer")
    weights = np.asarray(weights, dtype=float)
    labels = np.asarray(labels).astype(str)
    judged = labels if level == "inner" else np.array([outer_of(x) for x in labels], dtype=str)
    clusters = sorted(set(labels.tolist()), key=lambda c: natural_key(str(c)))
    judged_names = sorted(set(judged.tolist()), key=lambda c: natural_key(str(c)))
    S, n_demo = max(n_draws, 1), len(weights)
    reach_j = np.zeros((S, len(judged_names), n_demo), dtype=bool)
    jindex = {c: k for k, c in enumerate(judged_names)}
    if len(labels):
        reach_j[draw, [jindex[c] for c in judged], demo] = True
    cov_j = (reach_j * weights[None, None, :]).sum(axis=2)
    surv_j = cov_j > rho + 1e-12
    # map back to the (inner) cluster names
    cindex = {c: k for k, c in enumerate(clusters)}
    reach = np.zeros((S, len(clusters), n_demo), dtype=bool)
    if len(labels):
        reach[draw, [cindex[c] for c in labels], demo] = True
    to_j = np.array([jindex[c if level == "inner" else outer_of(c)] for c in clusters], dtype=int)
    cov = (reach * weights[None, None, :]).sum(axis=2)
    survives = surv_j[:, to_j] if len(clusters) else np.zeros((S, 0), dtype=bool)
    keep = survives[draw, [cindex[c] for c in labels]] if len(labels) else np.zeros(0, dtype=bool)
    return PruningResult(clusters, cov, survives, keep, reach, rho, level)
