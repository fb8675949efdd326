"""Score a SegmentationResult against manual labels (or known true transitions): what summary.json reports.

Per demo and overall: boundary precision/recall/F1 within +-tol frames; the segment covering of TCPDBench (no
tolerance); per-frame NMI, ARI and Hungarian accuracy of the segments the transitions imply; the paper's transition-state NMI and silhouette; and for a Bayesian result
the coverage and width of the credible intervals of the transition times (metrics.py defines each).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tscdl_bayes import metrics
from tscdl_bayes.data.demo import DemoSet
from tscdl_bayes.result import SegmentationResult
from tscdl_bayes.states import StateSpace

__all__ = ["evaluate", "true_transitions"]


def true_transitions(demos: DemoSet, truth: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """0-based true transitions per demo: ``truth`` where given, else the manual label boundaries."""
    out = {}
    for d in demos:
        if truth is not None and d.id in truth:
            out[d.id] = np.asarray(truth[d.id], dtype=int)
        elif d.is_labelled:
            out[d.id] = d.label_boundaries()
    return out


def _safe(fn, *args) -> float:
    try:
        value = float(fn(*args))
    except ValueError:
        return float("nan")
    return value


def _median_count_ratio(entries: list[dict]) -> float:
    """Median over demos of predicted / true transition counts (NaN when no demo has a true transition)."""
    ratios = [e["n_predicted"] / e["n_true"] for e in entries if e["n_true"] > 0]
    return float(np.median(ratios)) if ratios else float("nan")


def evaluate(
    result: SegmentationResult,
    demos: DemoSet,
    *,
    truth: dict[str, np.ndarray] | None = None,
    space: StateSpace | None = None,
    tol: float = 3,
    min_p: float = 0.5,
) -> dict[str, Any]:
    """Metrics of ``result`` on ``demos`` (those with labels or ``truth``); empty dict when nothing is labelled."""
    true = true_transitions(demos, truth)
    if not true:
        return {}
    pred_all = result.predicted_frames(min_p)
    ids = [d for d in result.demo_ids if d in true]
    per_demo: dict[str, dict[str, float]] = {}
    frame_true, frame_pred = [], []
    t_list, p_list, lo_list, hi_list = [], [], [], []
    for d in ids:
        demo = demos[d]
        rows = result.transitions_for(d, min_p)
        pred = np.array([t.frame for t in rows], dtype=int)
        p, r, f = metrics.boundary_scores(true[d], pred, tol)
        entry = {"n_true": int(len(true[d])), "n_predicted": int(len(pred)), "precision": p, "recall": r, "f1": f,
                 "covering": metrics.covering(true[d], pred, demo.n_frames)}
        if demo.is_labelled:
            seg = metrics.segments_from_transitions(pred, demo.n_frames).astype(str)
            entry["frame_nmi"] = _safe(metrics.frame_nmi, demo.labels, seg)
            entry["frame_ari"] = _safe(metrics.frame_ari, demo.labels, seg)
            entry["frame_accuracy"] = _safe(metrics.frame_accuracy, demo.labels, seg)
            frame_true.append(demo.labels)
            frame_pred.append(seg)
        per_demo[d] = entry
        if result.is_bayesian:
            t_list.append(true[d])
            p_list.append(pred)
            lo_list.append([t.t_lo for t in rows])
            hi_list.append([t.t_hi for t in rows])
    p, r, f = metrics.boundary_scores_many([true[d] for d in ids], [pred_all[d] for d in ids], tol)
    overall: dict[str, Any] = {
        "tolerance": tol,
        "n_demos": len(ids),
        "boundary_precision": p,
        "boundary_recall": r,
        "boundary_f1": f,
        "covering": metrics.covering_many([true[d] for d in ids], [pred_all[d] for d in ids],
                                          [demos[d].n_frames for d in ids]),
        "median_count_ratio": _median_count_ratio([per_demo[d] for d in ids]),
        "mean_abs_count_error": float(np.mean([abs(per_demo[d]["n_predicted"] - per_demo[d]["n_true"]) for d in ids])),
    }
    if frame_true:
        overall["frame_nmi"] = _safe(metrics.frame_nmi, frame_true, frame_pred)
        overall["frame_ari"] = _safe(metrics.frame_ari, frame_true, frame_pred)
        overall["frame_accuracy"] = _safe(metrics.frame_accuracy, frame_true, frame_pred)
        labelled = [d for d in ids if demos[d].is_labelled]
        rows = {d: result.transitions_for(d, min_p) for d in labelled}
        overall["transition_state_nmi"] = _safe(
            metrics.transition_state_nmi,
            [demos[d].labels for d in labelled],
            [np.array([t.frame for t in rows[d]], dtype=int) for d in labelled],
            [np.array([t.cluster for t in rows[d]], dtype=object) for d in labelled],
        )
    if space is not None:
        states, labels = [], []
        index = {d: i for i, d in enumerate(space.ids)}
        for d in result.demo_ids:
            for t in result.transitions_for(d, min_p):
                states.append(space.states[index[d]][t.frame])
                labels.append(t.cluster)
        overall["silhouette"] = _safe(metrics.silhouette, np.array(states).reshape(len(states), space.dim),
                                      np.array(labels, dtype=object)) if states else float("nan")
    if result.is_bayesian and t_list:
        cov = metrics.interval_scores(t_list, p_list, lo_list, hi_list, tol)
        overall["interval_mass"] = result.settings.get("interval")
        overall["interval_coverage"] = cov.coverage
        overall["interval_mean_width"] = cov.mean_width
    return {"overall": overall, "per_demo": per_demo, "min_p": min_p}


def format_metrics(scores: dict[str, Any]) -> str:
    """One line for the terminal."""
    if not scores:
        return "no labels: metrics skipped"
    o = scores["overall"]
    parts = [f"boundary F1 {o['boundary_f1']:.3f} (P {o['boundary_precision']:.2f}, R {o['boundary_recall']:.2f}, "
             f"+-{o['tolerance']:g} frames)"]
    if "covering" in o:
        parts.append(f"covering {o['covering']:.3f}")
    for key, label in (("frame_nmi", "frame NMI"), ("transition_state_nmi", "TS-NMI"), ("silhouette", "silhouette")):
        if key in o and not math.isnan(o[key]):
            parts.append(f"{label} {o[key]:.3f}")
    if "interval_coverage" in o:
        parts.append(f"{100 * (o['interval_mass'] or 0):.0f}% interval coverage {o['interval_coverage']:.2f}, "
                     f"mean width {o['interval_mean_width']:.1f} frames")
    return "; ".join(parts)
