"""Context statistics: what a sustained activity looks like over a window longer than its fastest repetition.

An activity whose motion repeats quickly (a stride, a stroke, a suture throw) is not one linear dynamic nor one
Gaussian over a 3-frame window: a model over single steps splits it into its phases and alternates between them
(as it does on real recordings). Over a window longer than one repetition, the activity's *statistics* are steady:
per state dimension, the moving mean, the moving log standard deviation and the moving mean absolute step (how fast
it moves). :func:`context_features` computes them over a centred window of ``width`` frames, truncated at the demo's
ends and never crossing demos (Section IV-C's rule for windows).

The width is chosen from the data (:func:`tscdl_bayes.changepoints.activity.segments.context_width`): the posterior
median width under the evidence of the frames themselves given each width's segmentation
(:mod:`tscdl_bayes.inference.timescale`), with and without a repetition period, at any frame rate.
:func:`dominant_period` (the lag of the first autocorrelation peak after the first zero crossing) only words the
short-demo warning.

:class:`ContextStatistics` is what the three activity models (``segments``, ``shared_steps``, ``hsmm``) share: the
statistics standardised on whitened principal axes, the minimum duration and its short-demo warning, each change
placed on its frame by the single frames, and a transition described by the activity before and after it.
"""

from __future__ import annotations

import warnings

import numpy as np

from tscdl_bayes.errors import DomainWarning
from tscdl_bayes.params import Bool, Float, Int, Optional
from tscdl_bayes.states import StateSpace

__all__ = ["ContextStatistics", "context_features", "dominant_period", "correlation_time"]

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


class ContextStatistics:
    """What the activity models share (a mixin): the context statistics of the states (standardised, on whitened
    principal axes), each change placed on its frame by the single frames, and a transition described by the
    activity before and after it. Needs ``context``, ``min_duration``, ``variance`` on the model."""

    #: the keywords every activity model takes (each class adds its own; ``params.specs_of`` merges them)
    param_specs = {
        "context": Int(lo=0), "min_duration": Int(lo=0),
        "variance": Float(gt=0, le=1), "power": Float(ge=0), "frame_shrinkage": Float(gt=0),
        "frame_power": Float(ge=0), "progress": Optional(Bool()), "random_state": Optional(Int(lo=0)),
    }

    def _choose_scale(self, space: StateSpace):
        """The :class:`~tscdl_bayes.inference.timescale.ScaleChoice` of the automatic width: each model probes the
        widths with the per-demo change-point model (:func:`~tscdl_bayes.changepoints.activity.segments.context_scale`)
        at its own minimum duration."""
        raise NotImplementedError(f"{type(self).__name__} does not choose its context width; set context > 0")

    def _statistics(self, space: StateSpace) -> list[np.ndarray]:
        raw = [context_features(x, self.width_) for x in space.states]
        return [((r - self.stat_mean_) / self.stat_scale_) @ self.axes_ for r in raw]

    def _fit_statistics(self, space: StateSpace) -> list[np.ndarray]:
        if self.context > 0:
            self.width_, self.scale_ = int(self.context), {"rule": "set", "width": int(self.context)}
        else:  # chosen by the frames' evidence over widths (inference/timescale.py), probed with this model's minimum
            choice = self._choose_scale(space)
            self.width_, self.scale_ = choice.width, choice.summary()
        self.frame_power_ = (1.0 / correlation_time(space.states) if self.frame_power <= 0
                             else float(self.frame_power))
        raw = np.concatenate([context_features(x, self.width_) for x in space.states])
        self.stat_mean_ = raw.mean(0)
        sd = raw.std(0)
        self.stat_scale_ = np.where(sd > 1e-8, sd, 1.0)
        z = (raw - self.stat_mean_) / self.stat_scale_
        u, s, vt = np.linalg.svd(z - z.mean(0), full_matrices=False)
        var = s**2 / max((s**2).sum(), 1e-300)
        keep = int(np.searchsorted(np.cumsum(var), self.variance) + 1)
        keep = max(1, min(keep, len(s)))
        # whitened principal axes: unit variance on each kept axis
        self.axes_ = vt[:keep].T / np.maximum(s[:keep] / np.sqrt(len(z)), 1e-8)
        return self._statistics(space)

    def _set_duration(self, space: StateSpace, Y: list[np.ndarray], wanted: int, knob: str | None = None) -> str | None:
        """``duration_``: the minimum segment ``wanted``, at most half the shortest demo; returns the short-demo
        warning (:meth:`_short_demo_warning`) or None."""
        self.duration_ = max(1, min(int(wanted), int(min(len(y) for y in Y)) // 2 or 1))
        return self._short_demo_warning(space, int(wanted), knob)

    def _short_demo_warning(self, space: StateSpace, wanted: int, knob: str | None = None) -> str | None:
        """One line (also issued as a :class:`~tscdl_bayes.errors.DomainWarning`) when the minimum duration leaves a
        demo of median length room for at most three segments, or was cut to half the shortest demo; None otherwise.
        Such demos are at or past the edge of the model's domain: steps shorter than the minimum merge (the paper's
        synthetic task, 45 frames without repetition: about one change per demo; the test fixture's 10 s exercises,
        100 frames against a minimum of 108: 10 of 18 changes, all 18 with ``min_widths = 2``). ``knob``: the
        option that sets the minimum in context widths, if the model has one."""
        D, L = int(self.duration_), int(np.median([len(x) for x in space.states]))
        if L // max(D, 1) >= 4 and D >= wanted:
            return None
        if self.context > 0 or dominant_period(space.states) is not None:  # steps of a repeating motion
            fix = "if the steps are shorter, " + (f"lower changepoints.{knob} or " if knob else "") + \
                "set changepoints.min_duration (frames)"
        else:  # no repetition: short steps without repetition are not activities
            fix = ("for short steps without repetition pick --model slds or arhmm, or set changepoints.context and "
                   "changepoints.min_duration (frames)")
        msg = (f"{type(self).__name__}: a segment lasts at least {D} frames (context width {int(self.width_)}), so a "
               f"median demo of {L} frames holds at most {L // max(D, 1)} segments and steps shorter than {D} frames "
               f"merge; {fix}")
        warnings.warn(msg, DomainWarning, stacklevel=3)
        return msg

    def _refine(self, path: np.ndarray, cum: np.ndarray, rng: np.random.Generator, p_acc: np.ndarray) -> np.ndarray:
        """Move each change of a sampled path to a frame drawn from its exact local posterior: the change k -> j
        lies after frame tau with probability proportional to prod_{t<=tau} N_k(x_t) prod_{t>tau} N_j(x_t), tau within
        the context width of the sampled change and between its neighbours. Adds those probabilities to
        ``p_acc`` (P(change after t), summed over draws). ``cum``: the cumulative log-likelihoods (T + 1, K), or a
        function (k, j, taus) -> C_k(tau) - C_j(tau) up to a constant (evaluated near the change only)."""
        n = len(path)
        change = np.flatnonzero(path[:-1] != path[1:])
        if len(change) == 0:
            return path
        out = path.copy()
        h = int(self.width_)
        bounds = np.concatenate([[-1], change, [n - 1]])
        for c_i, c in enumerate(change):
            k, j = path[c], path[c + 1]
            lo = max(c - h, (bounds[c_i] + c) // 2 + 1, 0)
            hi = min(c + h, (c + bounds[c_i + 2]) // 2, n - 2)
            taus = np.arange(lo, hi + 1)
            # log p = sum_{t<=tau} l_k(t) + sum_{t>tau} l_j(t) = const + C_k(tau) - C_j(tau)
            score = cum(k, j, taus) if callable(cum) else cum[taus + 1, k] - cum[taus + 1, j]
            prob = np.exp(score - score.max())
            prob /= prob.sum()
            p_acc[taus] += prob
            tau = taus[min(int((np.cumsum(prob) < rng.random()).sum()), len(taus) - 1)]
            out[lo : tau + 1] = k
            out[tau + 1 : hi + 2] = j
        return out

    def _around(self, Y: np.ndarray) -> np.ndarray:
        """A transition after frame t, described by the activity before and after it: the statistics of the
        context windows that end at t and that start at t + 1, side by side (T, 2p)."""
        h = int(self.width_) // 2
        n = len(Y)
        t = np.arange(n)
        before = Y[np.clip(t - h, 0, n - 1)]
        after = Y[np.clip(t + 1 + h, 0, n - 1)]
        return np.concatenate([before, after], axis=1)
