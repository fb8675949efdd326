"""Segment covering (van den Burg & Williams 2020, TCPDBench; after Arbelaez et al. 2011).

For a true segmentation G and a predicted one S of the same T frames,

    C(S, G) = (1 / T) * sum_{A in G} |A| * max_{A' in S} J(A, A'),    J(A, A') = |A & A'| / |A | A'|,

the frame-weighted best Jaccard overlap of each true segment with a predicted one: 1 for a perfect segmentation,
lower for both over- and under-segmentation, and independent of any boundary tolerance. Segments are given by their
transition frames (a transition at t is the last frame of its segment, paper Section III-A, as everywhere here).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tscdl_bayes.metrics._inputs import _frames_array

__all__ = ["covering", "covering_many"]


def _segment_bounds(frames: np.ndarray, n_frames: int, name: str) -> np.ndarray:
    """Start frames of the segments, with ``n_frames`` appended: segment k is [b[k], b[k+1])."""
    if frames.size and (frames.min() < 0 or frames.max() >= n_frames):
        bad = frames[(frames < 0) | (frames >= n_frames)][0]
        raise ValueError(f"{name}: transition frame {bad} is outside 0..{n_frames - 1}")
    cuts = np.unique(frames[frames < n_frames - 1]) + 1  # a transition on the last frame starts no segment
    return np.concatenate([[0], cuts, [n_frames]]).astype(int)


def _covered_frames(true: np.ndarray, pred: np.ndarray, n_frames: int) -> float:
    """sum over true segments A of |A| * max_{A'} J(A, A') (the numerator of :func:`covering`)."""
    g = _segment_bounds(true, n_frames, "true_frames")
    s = _segment_bounds(pred, n_frames, "pred_frames")
    total = 0.0
    for a0, a1 in zip(g[:-1], g[1:]):
        # the predicted segments that overlap [a0, a1): those starting before a1 and ending after a0
        j0 = np.searchsorted(s, a0, side="right") - 1
        j1 = np.searchsorted(s, a1, side="left")
        best = 0.0
        for b0, b1 in zip(s[j0:j1], s[j0 + 1 : j1 + 1]):
            inter = min(a1, b1) - max(a0, b0)
            union = max(a1, b1) - min(a0, b0)
            best = max(best, inter / union)
        total += (a1 - a0) * best
    return total


def _check_length(n_frames) -> int:
    n = int(n_frames)
    if n != n_frames or n < 1:
        raise ValueError(f"n_frames must be a positive integer, got {n_frames!r}")
    return n


def covering(true_frames, pred_frames, n_frames: int) -> float:
    """Segment covering of one demo of ``n_frames`` frames, from its true and predicted transition frames (0-based)."""
    n = _check_length(n_frames)
    t = _frames_array(true_frames, "true_frames")
    p = _frames_array(pred_frames, "pred_frames")
    return float(_covered_frames(t, p, n) / n)


def covering_many(list_true: Sequence, list_pred: Sequence, n_frames: Sequence) -> float:
    """Covering over several demos, each frame weighted once: sum of the demos' numerators over all their frames
    (so a long demo counts for more, as its frames do in frame NMI)."""
    if not len(list_true) == len(list_pred) == len(n_frames):
        raise ValueError(f"list_true, list_pred and n_frames need one entry per demo, got {len(list_true)}, "
                         f"{len(list_pred)} and {len(n_frames)}")
    covered = frames = 0.0
    for i, (tf, pf, n) in enumerate(zip(list_true, list_pred, n_frames)):
        n = _check_length(n)
        covered += _covered_frames(_frames_array(tf, f"true_frames[{i}]"), _frames_array(pf, f"pred_frames[{i}]"), n)
        frames += n
    return float(covered / frames) if frames else float("nan")
