"""Context statistics: what a sustained activity looks like over a window longer than its fastest repetition.

An activity whose motion repeats quickly (a stride, a stroke, a suture throw) is not one linear dynamic nor one
Gaussian over a 3-frame window: a model over single steps splits it into its phases and alternates between them
(the real-signal issue). Over a window longer than one repetition, the activity's *statistics* are steady: per state
dimension, the moving mean, the moving log standard deviation and the moving mean absolute step (how fast it moves).
:func:`context_features` computes them over a centred window of ``width`` frames, truncated at the demo's ends and
never crossing demos (Section IV-C's rule for windows).

:func:`dominant_period` picks the width from the data: the lag of the first autocorrelation peak after the first
zero crossing (the repetition period), pooled over demos and state dimensions, so the same preset serves recordings
at any frame rate.
"""

from __future__ import annotations

import numpy as np

__all__ = ["context_features", "dominant_period", "context_width", "correlation_time"]

_EPS = 1e-3


def _moving_mean(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving mean over ``width`` frames, truncated at the ends: (T, d) -> (T, d)."""
    T = len(x)
    h_lo, h_hi = (width - 1) // 2, width // 2
    c = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    t = np.arange(T)
    lo, hi = np.maximum(t - h_lo, 0), np.minimum(t + h_hi + 1, T)
    return (c[hi] - c[lo]) / (hi - lo)[:, None]


def context_features(x: np.ndarray, width: int) -> np.ndarray:
    """(T, d) states -> (T, 3d) context statistics: moving mean, log sd and log mean |step| over ``width`` frames."""
    x = np.asarray(x, dtype=float)
    width = max(1, int(width))
    mean = _moving_mean(x, width)
    var = np.maximum(_moving_mean(x**2, width) - mean**2, 0.0)
    step = np.abs(np.diff(x, axis=0, prepend=x[:1]))
    step[0] = step[1] if len(x) > 1 else 0.0
    speed = _moving_mean(step, width)
    return np.concatenate([mean, 0.5 * np.log(var + _EPS**2), np.log(speed + _EPS)], axis=1)


def dominant_period(states: list[np.ndarray], max_lag: int | None = None, min_peak: float = 0.3) -> float | None:
    """The repetition period in frames: the median over demos of the lag of the pooled-dimension autocorrelation's
    first peak after its first zero crossing, counting a demo as repeating when that peak is above ``min_peak``;
    None when fewer than half of the demos repeat."""
    periods = []
    for x in states:
        x = np.asarray(x, dtype=float)
        T = len(x)
        if T < 16:
            continue
        lag_max = min(T // 4, max_lag or T)
        x = x - x.mean(0)
        n = 1 << int(np.ceil(np.log2(2 * T)))
        f = np.fft.rfft(x, n=n, axis=0)
        ac = np.fft.irfft(np.abs(f) ** 2, n=n, axis=0)[: lag_max + 1].sum(1)
        if ac[0] <= 0:
            continue
        ac = ac / ac[0]
        neg = np.flatnonzero(ac < 0)
        if len(neg) == 0:
            continue
        z = neg[0]
        seg = ac[z:]
        if len(seg) < 3:
            continue
        peak = z + int(np.argmax(seg))
        if ac[peak] > min_peak and peak < lag_max:
            periods.append(peak)
    n = sum(len(x) >= 16 for x in states)
    return float(np.median(periods)) if periods and 2 * len(periods) >= n else None


def context_width(states: list[np.ndarray], width: int = 0, periods: float = 2.0, fallback: int = 8,
                  largest: int = 60) -> int:
    """``width`` when it is positive, else ``periods`` repetition periods (:func:`dominant_period`), at least 3 and at
    most ``largest`` frames (``fallback`` when the signals do not repeat)."""
    if width > 0:
        return int(width)
    p = dominant_period(states)
    if p is None:
        return int(fallback)
    return int(np.clip(round(periods * p), 3, largest))


def correlation_time(states: list[np.ndarray], max_lag: int = 200) -> float:
    """The integrated autocorrelation time of the single frames, 1 + 2 sum_k rho_k summed up to the first lag
    where rho_k <= 0 (pooled over dimensions, median over demos; at least 1). A likelihood over T correlated frames
    carries about T / tau frames' evidence: the frame-placement likelihood is raised to 1 / tau."""
    taus = []
    for x in states:
        x = np.asarray(x, dtype=float)
        T = len(x)
        if T < 8:
            continue
        x = x - x.mean(0)
        n = 1 << int(np.ceil(np.log2(2 * T)))
        f = np.fft.rfft(x, n=n, axis=0)
        ac = np.fft.irfft(np.abs(f) ** 2, n=n, axis=0)[: min(max_lag, T // 2) + 1].sum(1)
        if ac[0] <= 0:
            continue
        ac = ac / ac[0]
        neg = np.flatnonzero(ac[1:] <= 0)
        end = neg[0] + 1 if len(neg) else len(ac)
        taus.append(1.0 + 2.0 * ac[1:end].sum())
    return float(max(1.0, np.median(taus))) if taus else 1.0
