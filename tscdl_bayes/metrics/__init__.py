"""Evaluation metrics: the paper's two (silhouette, transition-state NMI) and per-frame segmentation metrics.

Pure functions on plain arrays; nothing here knows about demos or results. Sources:

* :func:`silhouette` -- the paper's intrinsic metric (Section V-A, "Intrinsic metric"): mean Euclidean silhouette of
  the transition states under their cluster labels, rescaled to [0, 1].
* :func:`transition_state_nmi` -- the paper's extrinsic metric (Section V-A, "Extrinsic metric",
  NMI(T, L) = I(T, L) / sqrt(H(T) H(L))) computed the way the authors' released code does: not per frame, but one
  sample per surviving transition state, whose true label is the nearest manual transition written
  ``"previous -> current"`` and whose predicted label is its cluster, scored by scikit-learn's
  ``normalized_mutual_info_score`` with ``average_method="geometric"`` (the paper's sqrt(H(T) H(L))).
* :func:`frame_nmi`, :func:`frame_ari`, :func:`frame_accuracy`, :func:`boundary_scores`, :func:`covering` -- the
  per-frame segmentation metrics common in the later literature (covering is the headline metric of TCPDBench,
  van den Burg & Williams 2020), reported beside the paper's so results can be compared either way.
* :func:`interval_scores`, :func:`pit_coverage` -- coverage of transition-time intervals.

One module per family: ``clustering`` (the paper's two), ``frames``, ``boundaries``, ``covering``, ``intervals``.

Labels may be any hashable values (strings, ints); ``None`` (or a float NaN) marks an unlabelled frame. Labels are
compared by their string form.
"""

from tscdl_bayes.metrics.boundaries import BoundaryScores, boundary_scores, boundary_scores_many, match_boundaries
from tscdl_bayes.metrics.clustering import label_boundaries, silhouette, transition_state_nmi, transition_state_samples
from tscdl_bayes.metrics.covering import covering, covering_many
from tscdl_bayes.metrics.frames import frame_accuracy, frame_ari, frame_nmi, segments_from_transitions
from tscdl_bayes.metrics.intervals import IntervalScores, interval_scores, pit_coverage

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
    "covering",
    "covering_many",
    "IntervalScores",
    "interval_scores",
    "pit_coverage",
    "segments_from_transitions",
]
