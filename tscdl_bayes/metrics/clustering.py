"""The paper's two metrics (Section V-A): the silhouette of transition-state clusters and their NMI with the manual
transitions, computed as the authors' released code does."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from sklearn.metrics import normalized_mutual_info_score, silhouette_score

from tscdl_bayes.metrics._inputs import _frames_array, _label_array

__all__ = ["silhouette", "label_boundaries", "transition_state_samples", "transition_state_nmi"]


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
