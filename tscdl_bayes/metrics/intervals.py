"""Interval scores of transition times: coverage of matched true transitions, and the randomized PIT coverage."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from tscdl_bayes.metrics._inputs import _check_tol, _frames_array
from tscdl_bayes.metrics.boundaries import _matching

__all__ = ["IntervalScores", "interval_scores", "pit_coverage"]


class IntervalScores(NamedTuple):
    """Coverage and sharpness of transition-time intervals against true transitions."""

    coverage: float
    mean_width: float
    n_true: int
    n_covered: int


def interval_scores(list_true: Sequence, list_pred: Sequence, list_lo: Sequence, list_hi: Sequence,
                    tol: float = 3) -> IntervalScores:
    """Coverage of true transitions by the credible intervals of the predicted transitions matched to them.

    Each true transition t is matched to at most one predicted transition (the matching of :func:`boundary_scores`
    within ``tol``); it is covered when its match's interval satisfies lo <= t <= hi. Unmatched true transitions
    count as not covered, so coverage <= recall. ``mean_width`` is the mean of hi - lo over the matched predictions
    (0 for an interval of one frame). Coverage of an empty truth is NaN.
    """
    tol = _check_tol(tol)
    if not len(list_true) == len(list_pred) == len(list_lo) == len(list_hi):
        raise ValueError("list_true, list_pred, list_lo and list_hi must have one entry per demo")
    n_true = n_cov = 0
    widths: list[float] = []
    for tf, pf, lo, hi in zip(list_true, list_pred, list_lo, list_hi):
        t = _frames_array(tf, "true_frames")
        p = _frames_array(pf, "pred_frames")
        lo = np.asarray(lo, dtype=float)
        hi = np.asarray(hi, dtype=float)
        if lo.shape != p.shape or hi.shape != p.shape:
            raise ValueError("lo and hi need one value per predicted transition")
        n_true += t.size
        for i, j in _matching(t, p, tol):
            widths.append(float(hi[j] - lo[j]))
            n_cov += int(lo[j] <= t[i] <= hi[j])
    coverage = n_cov / n_true if n_true else float("nan")
    return IntervalScores(float(coverage), float(np.mean(widths)) if widths else float("nan"), n_true, n_cov)


def pit_coverage(draws, truth: float, q: float) -> float:
    """Chance that a randomized central ``q`` interval of a discrete posterior contains ``truth``.

    Transition times live on a frame grid, so a central q interval of the draws holds at least q of their mass (all
    of it when every draw agrees) and covers a calibrated truth more often than q. The randomized PIT
    u = F(t - 1) + V P(t), V ~ U(0, 1), at the truth t is uniform for a calibrated posterior (Czado, Gneiting and
    Held 2009, for count data; SBC's random tie-breaking is the same device), so P(u in [(1 - q)/2, (1 + q)/2]),
    averaged over V (no random number is drawn), averages to q over calibrated truths, sure posteriors included.
    """
    x = np.asarray(draws, dtype=float).ravel()
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise ValueError("draws must be a non-empty array of finite numbers")
    if not 0.0 < float(q) < 1.0:
        raise ValueError(f"q must lie in (0, 1), got {q!r}")
    below, at = float(np.mean(x < truth)), float(np.mean(x <= truth))
    lo, hi = (1.0 - q) / 2.0, (1.0 + q) / 2.0
    if at - below <= 0.0:  # no draw on the truth: u is the point F(t)
        return float(lo <= at <= hi)
    return float(max(0.0, min(at, hi) - max(below, lo)) / (at - below))
