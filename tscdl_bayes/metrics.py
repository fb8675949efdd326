"""Evaluation metrics: the paper's two (silhouette, transition-state NMI) and per-frame segmentation metrics.

Pure functions on plain arrays; nothing here knows about demos or results. Sources:

* :func:`silhouette` -- the paper's intrinsic metric (Section V-A, "Intrinsic metric"): mean Euclidean silhouette of
  the transition states under their cluster labels, rescaled to [0, 1].
* :func:`transition_state_nmi` -- the paper's extrinsic metric (Section V-A, "Extrinsic metric",
  NMI(T, L) = I(T, L) / sqrt(H(T) H(L))) computed the way the authors' released code does: not per frame, but one
  sample per surviving transition state, whose true label is the nearest manual transition written
  ``"previous -> current"`` and whose predicted label is its cluster, scored by scikit-learn's
  ``normalized_mutual_info_score`` with ``average_method="geometric"`` (the paper's sqrt(H(T) H(L))).
* :func:`frame_nmi`, :func:`frame_ari`, :func:`frame_accuracy`, :func:`boundary_scores` -- the per-frame
  segmentation metrics common in the later literature, reported beside the paper's so results can be compared
  either way.

Labels may be any hashable values (strings, ints); ``None`` (or a float NaN) marks an unlabelled frame. Labels are
compared by their string form.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from scipy.optimize import linear_sum_assignment
from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score, silhouette_score
from sklearn.metrics.cluster import contingency_matrix

__all__ = [
    "silhouette",
    "label_boundaries",
    "transition_state_samples",
    "transition_state_nmi",
    "frame_nmi",
    "frame_ari",
    "frame_accuracy",
    "BoundaryScores",
    "boundary_scores",
    "boundary_scores_many",
    "match_boundaries",
    "IntervalScores",
    "interval_scores",
    "pit_coverage",
    "segments_from_transitions",
]


def segments_from_transitions(transitions, n_frames: int) -> np.ndarray:
    """Per-frame segment index implied by transition frames: frames 0..t1 are segment 0, t1+1..t2 segment 1, ...

    (a transition at t is the last frame of its segment, paper Section III-A).
    """
    labels = np.zeros(int(n_frames), dtype=int)
    for t in sorted(int(x) for x in transitions):
        if 0 <= t < n_frames - 1:
            labels[t + 1 :] += 1
    return labels


# -- small helpers -----------------------------------------------------------------------------------------------
def _is_missing(value) -> bool:
    return value is None or (isinstance(value, (float, np.floating)) and math.isnan(value))


def _label_array(values, name: str) -> np.ndarray:
    """A 1-d object array of labels (str), with ``None`` for unlabelled entries."""
    arr = np.asarray(values, dtype=object)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-d sequence of labels, got shape {arr.shape}")
    return np.array([None if _is_missing(v) else str(v) for v in arr], dtype=object)


def _frames_array(values, name: str) -> np.ndarray:
    """A 1-d int array of frame indices; rejects non-integers."""
    arr = np.asarray(values)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-d array of frame indices, got shape {arr.shape}")
    if arr.size == 0:
        return np.zeros(0, dtype=int)
    if arr.dtype.kind not in "iu":
        try:
            as_float = arr.astype(float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must hold integer frame indices, got dtype {arr.dtype}") from None
        if not np.all(np.isfinite(as_float)) or not np.all(as_float == np.round(as_float)):
            raise ValueError(f"{name} must hold integer frame indices, got {arr.tolist()[:5]}...")
        arr = as_float
    return arr.astype(int)


def _is_per_demo(values) -> bool:
    """True for a list/tuple of per-demo sequences, False for one flat sequence of labels."""
    if isinstance(values, np.ndarray):
        return values.dtype == object and values.ndim == 1 and any(
            isinstance(v, (list, tuple, np.ndarray)) for v in values
        )
    if isinstance(values, (list, tuple)):
        return len(values) > 0 and all(isinstance(v, (list, tuple, np.ndarray)) for v in values)
    return False


def _paired_frames(true, pred) -> tuple[np.ndarray, np.ndarray]:
    """Flatten per-demo or flat label sequences, check lengths, drop frames whose true label is missing."""
    if _is_per_demo(true) != _is_per_demo(pred):
        raise ValueError("true and pred must both be flat label arrays or both lists of per-demo arrays")
    if _is_per_demo(true):
        if len(true) != len(pred):
            raise ValueError(f"{len(true)} demos of true labels but {len(pred)} of predicted labels")
        ts, ps = [], []
        for i, (t, p) in enumerate(zip(true, pred)):
            t = _label_array(t, f"true labels of demo {i}")
            p = _label_array(p, f"predicted labels of demo {i}")
            if len(t) != len(p):
                raise ValueError(f"demo {i}: {len(t)} true labels but {len(p)} predicted labels")
            ts.append(t)
            ps.append(p)
        t = np.concatenate(ts) if ts else np.zeros(0, dtype=object)
        p = np.concatenate(ps) if ps else np.zeros(0, dtype=object)
    else:
        t = _label_array(true, "true labels")
        p = _label_array(pred, "predicted labels")
        if len(t) != len(p):
            raise ValueError(f"{len(t)} true labels but {len(p)} predicted labels")
    keep = np.array([v is not None for v in t], dtype=bool)
    t, p = t[keep], p[keep]
    if any(v is None for v in p):
        raise ValueError("predicted labels must not be None on labelled frames")
    return t.astype(str), p.astype(str)


# -- the paper's intrinsic metric --------------------------------------------------------------------------------
def silhouette(states, labels, *, singletons: str = "nan") -> float:
    """Mean Euclidean silhouette of transition states under their cluster labels, rescaled to [0, 1].

    Paper Section V-A ("Intrinsic metric"): for transition state i in cluster C_j, a(i) is the mean L2 distance to
    the other members of C_j, b(i) the smallest mean distance to another cluster, ss(i) = (b - a) / max(a, b) in
    [-1, 1]; the score is the mean over i, rescaled as (ss + 1) / 2 "for ease of comparison". (The authors' code did
    not rescale; multiply by 2 and subtract 1 to compare with it.) Computed by ``sklearn.metrics.silhouette_score``.

    Parameters
    ----------
    states : (M, d) array
        The transition states (a 1-d array is taken as M states of dimension 1).
    labels : (M,) array
        Their cluster ids.
    singletons : ``"nan"`` or ``"zero"``
        A cluster with one member has no a(i). ``"nan"`` (default): the score is undefined and NaN is returned.
        ``"zero"``: such points get ss(i) = 0 (Rousseeuw's convention, scikit-learn's), i.e. 0.5 after rescaling.

    Returns
    -------
    float in [0, 1], or NaN when there are fewer than 2 clusters, when every point is its own cluster, or (with
    ``singletons="nan"``) when any cluster has a single member.
    """
    if singletons not in ("nan", "zero"):
        raise ValueError(f"singletons must be 'nan' or 'zero', got {singletons!r}")
    x = np.asarray(states, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2:
        raise ValueError(f"states must be a 2-d array (M x d), got shape {x.shape}")
    lab = _label_array(labels, "labels")
    if len(lab) != len(x):
        raise ValueError(f"{len(x)} states but {len(lab)} labels")
    if any(v is None for v in lab):
        raise ValueError("labels must not be None")
    if not np.all(np.isfinite(x)):
        raise ValueError("states contain NaN or inf")
    lab = lab.astype(str)
    _, counts = np.unique(lab, return_counts=True)
    if len(counts) < 2 or len(counts) >= len(x):
        return float("nan")
    if singletons == "nan" and np.any(counts == 1):
        return float("nan")
    return float((silhouette_score(x, lab, metric="euclidean") + 1.0) / 2.0)


# -- the paper's extrinsic metric --------------------------------------------------------------------------------
def label_boundaries(labels) -> np.ndarray:
    """0-based frames t with labels[t] != labels[t+1], both labelled: the manual transitions (last frame before)."""
    lab = _label_array(labels, "labels")
    out = [t for t in range(len(lab) - 1) if lab[t] is not None and lab[t + 1] is not None and lab[t] != lab[t + 1]]
    return np.asarray(out, dtype=int)


def transition_state_samples(
    demo_labels: Sequence, pred_frames: Sequence, pred_clusters: Sequence, *, ends: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """The (true, predicted) label pairs the transition-state NMI is computed on, one per predicted transition.

    For a predicted transition at frame t of a demo, the true label is the manual transition nearest to t,
    written ``"prev -> cur"``: a manual transition (boundary) is a frame b with label[b] != label[b+1] (both
    labelled), named ``f"{label[b]} -> {label[b+1]}"``, and the nearest is argmin |t - b|, ties going to the later
    boundary (the authors' code tests ``dist_prev < dist_next``). The predicted label is its cluster.

    ``ends=True`` adds the authors' pseudo-boundaries at the demo's ends: b = -1 named ``"start -> first"`` and
    b = T - 1 named ``"last -> end"`` (their code labels a transition in the first or last segment that way when it
    is nearer the end of the demo than the segment's other boundary).

    Demos whose labels are ``None`` are skipped, as are demos with no boundary at all.

    Parameters
    ----------
    demo_labels : list of per-frame label arrays (``None`` for an unlabelled demo; ``None`` entries unlabelled)
    pred_frames : list of int arrays, 0-based frames of the predicted transitions per demo
    pred_clusters : list of arrays, the cluster id of each predicted transition
    """
    if not (len(demo_labels) == len(pred_frames) == len(pred_clusters)):
        raise ValueError(
            f"demo_labels, pred_frames and pred_clusters must have one entry per demo, got "
            f"{len(demo_labels)}, {len(pred_frames)} and {len(pred_clusters)}"
        )
    true_out: list[str] = []
    pred_out: list[str] = []
    for i, (labels, frames, clusters) in enumerate(zip(demo_labels, pred_frames, pred_clusters)):
        frames = _frames_array(frames, f"pred_frames[{i}]")
        clusters = _label_array(np.asarray(clusters, dtype=object).reshape(-1), f"pred_clusters[{i}]")
        if len(frames) != len(clusters):
            raise ValueError(f"demo {i}: {len(frames)} predicted frames but {len(clusters)} cluster ids")
        if any(c is None for c in clusters):
            raise ValueError(f"demo {i}: cluster ids must not be None")
        if labels is None:
            continue
        lab = _label_array(labels, f"demo_labels[{i}]")
        n = len(lab)
        if frames.size and (frames.min() < 0 or frames.max() >= n):
            bad = frames[(frames < 0) | (frames >= n)][0]
            raise ValueError(f"demo {i}: predicted frame {bad} is outside 0..{n - 1}")
        bounds = label_boundaries(lab)
        names = [f"{lab[b]} -> {lab[b + 1]}" for b in bounds]
        bounds = list(bounds)
        if ends:
            labelled = np.flatnonzero([v is not None for v in lab])
            if labelled.size:
                bounds = [-1] + bounds + [n - 1]
                names = [f"start -> {lab[labelled[0]]}"] + names + [f"{lab[labelled[-1]]} -> end"]
        if not bounds:
            continue
        b = np.asarray(bounds)
        for t, c in zip(frames, clusters):
            dist = np.abs(b - t)
            j = np.flatnonzero(dist == dist.min())[-1]  # ties: the later boundary
            true_out.append(names[j])
            pred_out.append(c)
    return np.asarray(true_out, dtype=str), np.asarray(pred_out, dtype=str)


def transition_state_nmi(
    demo_labels: Sequence, pred_frames: Sequence, pred_clusters: Sequence, *, ends: bool = False
) -> float:
    """The paper's NMI between transition-state clusters and manual transitions, as the authors computed it.

    Paper Section V-A ("Extrinsic metric"): NMI(T, L) = I(T, L) / sqrt(H(T) H(L)), i.e.
    ``normalized_mutual_info_score(average_method="geometric")``. The samples are not frames but the surviving
    predicted transitions, one each, with the true label the nearest manual transition (``"prev -> cur"``) and the
    predicted label the transition's cluster; see :func:`transition_state_samples` for the exact rule.

    Returns NaN when there is no sample (no predictions, or no labelled demo with a boundary). With one class on
    both sides scikit-learn's convention applies (1.0).
    """
    true, pred = transition_state_samples(demo_labels, pred_frames, pred_clusters, ends=ends)
    if len(true) == 0:
        return float("nan")
    return float(normalized_mutual_info_score(true, pred, average_method="geometric"))


# -- per-frame segmentation metrics ------------------------------------------------------------------------------
def frame_nmi(true, pred) -> float:
    """Per-frame NMI between manual labels and predicted segments, geometric normalisation.

    I(T, L) / sqrt(H(T) H(L)) over frames (the paper's formula, applied to frames rather than transitions), by
    ``sklearn.metrics.normalized_mutual_info_score(average_method="geometric")``. ``true`` and ``pred`` are one flat
    label array each, or lists of per-demo arrays (concatenated). Frames whose true label is ``None`` are excluded.
    NaN when no labelled frame is left.
    """
    t, p = _paired_frames(true, pred)
    if len(t) == 0:
        return float("nan")
    return float(normalized_mutual_info_score(t, p, average_method="geometric"))


def frame_ari(true, pred) -> float:
    """Per-frame adjusted Rand index (Hubert & Arabie 1985) by ``sklearn.metrics.adjusted_rand_score``.

    Same input conventions as :func:`frame_nmi`; NaN when no labelled frame is left.
    """
    t, p = _paired_frames(true, pred)
    if len(t) == 0:
        return float("nan")
    return float(adjusted_rand_score(t, p))


def frame_accuracy(true, pred) -> float:
    """Per-frame accuracy after the best one-to-one matching of predicted segments to manual labels.

    The contingency table C[i, j] = #frames with true label i and predicted label j is matched by the Hungarian
    algorithm (``scipy.optimize.linear_sum_assignment``, maximising matched frames); accuracy = matched frames /
    labelled frames. Each predicted label matches at most one true label and vice versa, so extra predicted segments
    count as errors (over-segmentation is penalised). Same input conventions as :func:`frame_nmi`; NaN when no
    labelled frame is left.
    """
    t, p = _paired_frames(true, pred)
    if len(t) == 0:
        return float("nan")
    table = contingency_matrix(t, p)
    rows, cols = linear_sum_assignment(table, maximize=True)
    return float(table[rows, cols].sum() / len(t))


# -- boundary detection ------------------------------------------------------------------------------------------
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


def _scores(tp: int, n_true: int, n_pred: int) -> BoundaryScores:
    """P = tp / n_pred, R = tp / n_true, F1 = 2 tp / (n_true + n_pred); an empty ratio 0/0 is 1 when both sets are
    empty (nothing to find, nothing claimed) and 0 otherwise."""
    both_empty = n_true == 0 and n_pred == 0
    precision = tp / n_pred if n_pred else (1.0 if both_empty else 0.0)
    recall = tp / n_true if n_true else (1.0 if both_empty else 0.0)
    f1 = 2.0 * tp / (n_true + n_pred) if (n_true + n_pred) else 1.0
    return BoundaryScores(float(precision), float(recall), float(f1))


def _check_tol(tol) -> float:
    tol = float(tol)
    if not math.isfinite(tol) or tol < 0:
        raise ValueError(f"tol must be a finite number >= 0, got {tol}")
    return tol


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
