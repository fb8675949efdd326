"""Boundary detection scores: precision, recall and F1 of predicted transition frames within a tolerance."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from scipy.optimize import linear_sum_assignment

from tscdl_bayes.metrics._inputs import _check_tol, _frames_array

__all__ = ["BoundaryScores", "boundary_scores", "boundary_scores_many", "match_boundaries"]


class BoundaryScores(NamedTuple):
    """Precision, recall and F1 of boundary detection (a tuple, so it unpacks as ``p, r, f = ...``)."""

    precision: float
    recall: float
    f1: float


def _matching(true: np.ndarray, pred: np.ndarray, tol: float) -> list[tuple[int, int]]:
    """A maximum one-to-one matching of true to predicted frames with |t - p| <= tol, as (i_true, j_pred) pairs;
    among maximum matchings, one of least total distance."""
    if true.size == 0 or pred.size == 0:
        return []
    dist = np.abs(true[:, None] - pred[None, :]).astype(float)
    allowed = dist <= tol
    # Any disallowed pair costs more than all allowed pairs together, so the min-cost assignment first maximises the
    # number of allowed pairs (then minimises their total distance).
    big = float(tol) * min(true.size, pred.size) + 1.0
    cost = np.where(allowed, dist, big)
    rows, cols = linear_sum_assignment(cost)
    return [(int(r), int(c)) for r, c in zip(rows, cols) if allowed[r, c]]


def _match_count(true: np.ndarray, pred: np.ndarray, tol: float) -> int:
    """Size of a maximum one-to-one matching of true to predicted frames with |t - p| <= tol."""
    return len(_matching(true, pred, tol))


def match_boundaries(true_frames, pred_frames, tol: float = 3) -> list[tuple[int, int]]:
    """The (index into true, index into pred) pairs of the matching that :func:`boundary_scores` counts."""
    return _matching(_frames_array(true_frames, "true_frames"), _frames_array(pred_frames, "pred_frames"),
                     _check_tol(tol))


def _scores(tp: int, n_true: int, n_pred: int) -> BoundaryScores:
    """P = tp / n_pred, R = tp / n_true, F1 = 2 tp / (n_true + n_pred); an empty ratio 0/0 is 1 when both sets are
    empty (nothing to find, nothing claimed) and 0 otherwise."""
    both_empty = n_true == 0 and n_pred == 0
    precision = tp / n_pred if n_pred else (1.0 if both_empty else 0.0)
    recall = tp / n_true if n_true else (1.0 if both_empty else 0.0)
    f1 = 2.0 * tp / (n_true + n_pred) if (n_true + n_pred) else 1.0
    return BoundaryScores(float(precision), float(recall), float(f1))


def boundary_scores(true_frames, pred_frames, tol: float = 3) -> BoundaryScores:
    """Boundary precision, recall and F1 for one demo, with a tolerance of ``tol`` frames.

    A predicted boundary p is a hit for a true boundary t when |t - p| <= tol; each true boundary and each predicted
    boundary is used at most once, and the number of hits is the size of a maximum such matching (computed by
    ``linear_sum_assignment``, so duplicates near one true boundary count once and the rest are false positives).
    Precision = hits / #predicted, recall = hits / #true, F1 = 2 hits / (#true + #predicted).

    Edge cases: no truth and no prediction gives (1, 1, 1); predictions but no truth gives (0, 0, 0); truth but no
    prediction gives (0, 0, 0).

    Frames are integer indices in the same convention on both sides (e.g. 0-based transition states).
    """
    tol = _check_tol(tol)
    t = _frames_array(true_frames, "true_frames")
    p = _frames_array(pred_frames, "pred_frames")
    return _scores(_match_count(t, p, tol), t.size, p.size)


def boundary_scores_many(list_true: Sequence, list_pred: Sequence, tol: float = 3) -> BoundaryScores:
    """Micro-averaged boundary scores over demos: hits, #true and #predicted are summed over demos (matching only
    within a demo) and then combined as in :func:`boundary_scores`, with the same edge cases."""
    tol = _check_tol(tol)
    if len(list_true) != len(list_pred):
        raise ValueError(f"{len(list_true)} demos of true boundaries but {len(list_pred)} of predicted ones")
    tp = n_true = n_pred = 0
    for i, (tf, pf) in enumerate(zip(list_true, list_pred)):
        t = _frames_array(tf, f"true_frames[{i}]")
        p = _frames_array(pf, f"pred_frames[{i}]")
        tp += _match_count(t, p, tol)
        n_true += t.size
        n_pred += p.size
    return _scores(tp, n_true, n_pred)
