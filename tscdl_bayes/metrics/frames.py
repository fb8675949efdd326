"""Per-frame segmentation metrics: NMI, ARI, matched accuracy, and the segment covering of TCPDBench."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score
from sklearn.metrics.cluster import contingency_matrix

from tscdl_bayes.metrics._inputs import _paired_frames

__all__ = ["segments_from_transitions", "frame_nmi", "frame_ari", "frame_accuracy"]


def segments_from_transitions(transitions, n_frames: int) -> np.ndarray:
    """Per-frame segment index implied by transition frames: frames 0..t1 are segment 0, t1+1..t2 segment 1, ...

    (a transition at t is the last frame of its segment, paper Section III-A).
    """
    labels = np.zeros(int(n_frames), dtype=int)
    for t in sorted(int(x) for x in transitions):
        if 0 <= t < n_frames - 1:
            labels[t + 1 :] += 1
    return labels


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
