"""Input conventions shared by the metrics: labels (any hashable, ``None``/NaN unlabelled), frame indices, tolerances."""

from __future__ import annotations

import math

import numpy as np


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


def _check_tol(tol) -> float:
    tol = float(tol)
    if not math.isfinite(tol) or tol < 0:
        raise ValueError(f"tol must be a finite number >= 0, got {tol}")
    return tol
