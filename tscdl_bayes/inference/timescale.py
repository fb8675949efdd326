"""The time scale of the context statistics, chosen by the data: an evidence comparison of the frames over widths.

The activity models summarise each frame by statistics over a window of ``w`` frames (:mod:`tscdl_bayes.changepoints.activity.context`).
Statistics at different widths are different derived data, so the models' own evidences at two widths do not
compare. What does compare is a likelihood of the *frames themselves*: each width w gives a segmentation S_w of
every demo (the activity model's exact MAP change points over the statistics at width w), and every S_w is scored
by the same model of the same frames::

    frames within a segment   x_j(t) ~ N(mu_j + beta_j u(t), sigma_j^2)  on the pooled whitened frames, each
                              dimension j, u(t) = (t - t_mid) / n: a level and its linear drift across the
                              segment (as the activity-steps preset's segments may drift)
    segment parameters        mu_j ~ N(0, sigma_j^2 / kappa0), beta_j ~ N(0, sigma_j^2 / kappa1),
                              sigma_j^2 ~ InvGamma(a0, b0)
    correlated frames         the likelihood raised to 1 / tau, tau the frames' integrated autocorrelation time
                              within an activity (a demo of T correlated frames carries about T / tau frames'
                              evidence; :func:`within_correlation_time`); one tau for every width
    change positions          k changes among the T frames: uniform count, uniform positions,
                              log p(S) = -log T - log C(T - 1, k)   (a prior, not data: not tempered)

so log E(w) = log p(S_w) + sum over segments of the tempered marginal likelihood (conjugate, closed form;
(kappa0, kappa1, b0) per dimension by type-II maximum likelihood, the same three for every width;
:func:`frame_log_evidence`). Before it is scored, each change of S_w is placed on its frame by the single frames
(:func:`place_changes`, as the models place theirs), so that widths which find the same changes score the same.

A width too short for the motion cuts one activity into pieces whose frames are one Gaussian cloud: the pieces
gain little likelihood and each costs its Occam factor and its change position. A width too long merges
activities whose frames differ, and loses likelihood. A segmentation with a segment shorter than tau frames is not
scored (less than one effective frame: the Gaussian of a piece of one smooth movement is far narrower than the
activity's). The weights exp(log E(w) - max) over a geometric grid are the posterior over the grid under a uniform
prior (:func:`scale_posterior`); the chosen width is the posterior median (widths with the same segmentation tie,
and the median is the middle of such a plateau, not its edge); the posterior, its 90% range and the evidence gap
to the next different segmentation say how sure the choice is. Nothing in the rule is in frames per second: a
recording resampled to another rate gives the same segmentations at the scaled widths. The grid runs from 3
frames to a quarter of the median demo (past that a segment of three widths no longer fits), with no other cap.

tau comes from :func:`allan_variance` (the variance of the difference of adjacent moving means, Allan 1966): the
first minimum after its maximum is where averaging over more frames stops reducing the moving mean's fluctuation,
so the frames less their moving mean at that width keep the motion's own correlation and lose the changes of
activity. (Used as the width itself, that minimum segments worse: ``docs/experiments-timescale.md``.)
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Sequence

import numpy as np
from scipy.special import gammaln

__all__ = ["ScaleChoice", "width_grid", "frame_log_evidence", "scale_posterior", "choose_width",
           "allan_variance", "allan_width", "correlation_time", "place_changes",
           "within_correlation_time"]

#: the grid's ratio between neighbouring widths (four per octave)
GRID_RATIO = 2.0**0.25
#: the prior of a segment, per whitened dimension: level ~ N(0, sigma^2 / kappa0), drift ~ N(0, sigma^2 / kappa1),
#: sigma^2 ~ IG(A0, b0); (kappa0, kappa1, b0) by type-II maximum likelihood over these grids (whitened frames have
#: unit pooled variance)
A0 = 1.0
KAPPA0S = np.geomspace(1e-2, 1e2, 9)
KAPPA1S = np.geomspace(1e-2, 1e2, 5)
B0S = np.geomspace(1e-3, 10.0, 13)


class ScaleChoice(NamedTuple):
    """The chosen width (the posterior median: widths whose segmentations agree score the same, and the median
    is the middle of such a plateau, not its edge), the grid, each width's log evidence of the frames and posterior
    weight, each width's number of segments over all demos, and the correlation time used."""

    width: int
    widths: np.ndarray
    log_evidence: np.ndarray
    weights: np.ndarray
    n_segments: np.ndarray
    tau: float

    def summary(self) -> dict:
        """For a fitted model's diagnostics: the width (the posterior median), the posterior's mode, its 90% range
        of widths, the evidence gap (nats) between the best segmentation and the next best different one, the
        correlation time tau, the posterior over the grid and each width's number of segments."""
        best = float(np.max(self.log_evidence))
        other = self.log_evidence[self.log_evidence < best - 1e-6]
        gap = round(float(best - other.max()), 3) if len(other) else None  # None: every width agrees
        return {"rule": "frame evidence", "width": int(self.width),
                "map_width": int(self.widths[int(np.argmax(self.weights))]), "range90": _quantiles(self, 0.05, 0.95),
                "evidence_gap": gap, "tau": round(float(self.tau), 3),
                "posterior": {int(w): round(float(p), 4) for w, p in zip(self.widths, self.weights) if p >= 1e-4},
                "segments": {int(w): int(n) for w, n in zip(self.widths, self.n_segments)}}


def _quantiles(choice: ScaleChoice, *qs: float) -> list[int]:
    """Widths at posterior quantiles ``qs`` (the smallest width whose cumulative weight reaches q)."""
    cdf = np.cumsum(choice.weights)
    return [int(choice.widths[min(int(np.searchsorted(cdf, q - 1e-9)), len(cdf) - 1)]) for q in qs]


def _check_states(states: Sequence[np.ndarray]) -> list[np.ndarray]:
    if len(states) == 0:
        raise ValueError("no demos: the time scale needs at least one demo of frames")
    out = []
    for i, x in enumerate(states):
        x = np.asarray(x, dtype=float)
        if x.ndim != 2 or len(x) == 0 or x.shape[1] == 0:
            raise ValueError(f"demo {i}: frames must be a non-empty (T, d) array, got shape {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"demo {i}: frames must be finite (NaN or inf found)")
        out.append(x)
    if len({x.shape[1] for x in out}) > 1:
        raise ValueError(f"demos differ in width: {sorted({x.shape[1] for x in out})} dimensions")
    return out


def width_grid(lengths: Sequence[int], lo: int = 3, ratio: float = GRID_RATIO) -> np.ndarray:
    """Geometric widths from ``lo`` to a quarter of the median demo length (at least ``lo``), distinct integers."""
    if ratio <= 1:
        raise ValueError(f"the grid ratio must be above 1, got {ratio}")
    if len(lengths) == 0:
        raise ValueError("no demo lengths")
    hi = max(int(lo), int(np.median(lengths)) // 4)
    n = int(np.floor(np.log(hi / lo) / np.log(ratio))) + 1 if hi > lo else 1
    return np.unique(np.round(lo * ratio ** np.arange(n)).astype(int).tolist() + [hi])


def _whitener(states: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    X = np.concatenate(states)
    mean = X.mean(0)
    cov = np.atleast_2d(np.cov(X, rowvar=False)) if len(X) > 1 else np.eye(X.shape[1])
    evals, evecs = np.linalg.eigh(cov + 1e-9 * np.eye(X.shape[1]))
    keep = evals > 1e-8 * max(evals.max(), 1e-300)
    return mean, evecs[:, keep] / np.sqrt(evals[keep])


def _segment_sums(states: list[np.ndarray], ends: Sequence[np.ndarray]):
    """Per segment of every demo (rows) and whitened dimension (columns): the frame count n, the sums of the frames
    and of their squares, U = sum u^2 and B = sum u x with u(t) = (t - t_mid) / n; and each demo's length and
    number of changes."""
    if len(ends) != len(states):
        raise ValueError(f"{len(ends)} segmentations for {len(states)} demos")
    mean, white = _whitener(states)
    rows, lengths, changes = [], [], []
    for x, e in zip(states, ends):
        z = (x - mean) @ white
        T, p = z.shape
        e = np.asarray(e, dtype=int).ravel()
        if len(e) and (e.min() < 0 or e.max() >= T - 1 or np.any(np.diff(e) <= 0)):
            raise ValueError(f"change frames must increase within 0..{T - 2}, got {e.tolist()}")
        starts, stops = np.concatenate([[0], e + 1]), np.concatenate([e + 1, [T]])
        cum = lambda v: np.concatenate([np.zeros((1, p)), np.cumsum(v, 0)])  # noqa: E731
        c1, c2, ct = cum(z), cum(z**2), cum(np.arange(T, dtype=float)[:, None] * z)
        n = np.repeat((stops - starts)[:, None], p, 1).astype(float)
        s1 = c1[stops] - c1[starts]
        mid = ((starts + stops - 1) / 2.0)[:, None]
        rows.append((n, s1, c2[stops] - c2[starts], (n**2 - 1) / (12 * n), (ct[stops] - ct[starts] - mid * s1) / n))
        lengths.append(T)
        changes.append(len(e))
    n, s1, s2, u, b = (np.concatenate([r[k] for r in rows]) for k in range(5))
    return n, s1, s2, u, b, np.asarray(lengths), np.asarray(changes)


def frame_log_evidence(states: Sequence[np.ndarray], ends: Sequence[np.ndarray], tau: float = 1.0) -> float:
    """log p(S) + log p(frames | S) of a segmentation S (module docstring): ``ends[i]`` are the frames after which a
    new segment starts in demo i; frames whitened with the pooled covariance of all demos, the likelihood raised to
    1 / ``tau``. Per segment and whitened dimension a conjugate Bayesian regression on (1, u(t)), u = (t - t_mid) / n
    (a level and its linear drift across the segment): coefficients ~ N(0, sigma^2 diag(1 / kappa0, 1 / kappa1)),
    sigma^2 ~ InvGamma(A0, b0); (kappa0, kappa1, b0) per dimension by type-II maximum likelihood on the grids
    ``KAPPA0S`` x ``KAPPA1S`` x ``B0S`` (the same three for every S, so the maxima compare)."""
    states = _check_states(states)
    if not tau >= 1.0:
        raise ValueError(f"the correlation time tau must be at least 1 frame, got {tau}")
    n, s1, s2, u, b, lengths, changes = _segment_sums(states, ends)
    n, s1, s2, u, b = (v / tau for v in (n, s1, s2, u, b))
    an = A0 + n / 2
    best = np.full(n.shape[1], -np.inf)
    for k0 in KAPPA0S:
        for k1 in KAPPA1S:
            # y'y - beta_n' Lambda_n beta_n, with X'X = diag(n, U) (u is orthogonal to the constant)
            resid = np.maximum(s2 - s1**2 / (n + k0) - b**2 / (u + k1), 0.0)
            log_det = 0.5 * (np.log(k0 / (n + k0)) + np.log(k1 / (u + k1)))
            for b0 in B0S:
                ll = gammaln(an) - gammaln(A0) + A0 * np.log(b0) - an * np.log(b0 + 0.5 * resid) + log_det \
                    - 0.5 * n * np.log(2 * np.pi)
                best = np.maximum(best, ll.sum(0))
    T = lengths.astype(float)  # the prior is not data: not tempered, positions among the frames
    log_prior = -np.log(T) - (gammaln(T) - gammaln(changes + 1) - gammaln(T - changes))
    return float(best.sum() + log_prior.sum())


def correlation_time(states: Sequence[np.ndarray], ends: Sequence[np.ndarray] | None = None) -> float:
    """The integrated autocorrelation time 1 + 2 sum_k rho_k (summed up to the first lag where rho_k <= 0) of the
    frames less their segment's mean (``ends`` as in :func:`frame_log_evidence`; None: one segment per demo),
    pooled over dimensions and demos; at least 1."""
    states = _check_states(states)
    ends = [np.zeros(0, dtype=int)] * len(states) if ends is None else ends
    num = None
    for x, e in zip(states, ends):
        e = np.asarray(e, dtype=int).ravel()
        r = x.copy()
        for a, b in zip(np.concatenate([[0], e + 1]), np.concatenate([e + 1, [len(x)]])):
            r[a:b] -= x[a:b].mean(0)
        T = len(r)
        m = 1 << int(np.ceil(np.log2(2 * T)))
        ac = np.fft.irfft(np.abs(np.fft.rfft(r, n=m, axis=0)) ** 2, n=m, axis=0)[:T].sum(1)
        num = ac if num is None else np.pad(num, (0, max(0, T - len(num)))) + np.pad(ac, (0, max(0, len(num) - T)))
    if num is None or num[0] <= 0:
        return 1.0
    rho = num / num[0]
    neg = np.flatnonzero(rho[1:] <= 0)
    end = neg[0] + 1 if len(neg) else len(rho)
    return float(max(1.0, 1.0 + 2.0 * rho[1:end].sum()))


def scale_posterior(widths: Sequence[int], log_evidence: Sequence[float]) -> np.ndarray:
    """Posterior weights over the grid under a uniform prior: exp(log E - max), normalised."""
    ev = np.asarray(log_evidence, dtype=float)
    if len(ev) == 0 or len(ev) != len(widths):
        raise ValueError(f"{len(ev)} evidences for {len(widths)} widths")
    if not np.isfinite(ev).any():
        raise ValueError("no width has a finite evidence")
    w = np.exp(np.where(np.isfinite(ev), ev - ev[np.isfinite(ev)].max(), -np.inf))
    return w / w.sum()


def place_changes(states: Sequence[np.ndarray], ends: Sequence[np.ndarray], radius: int) -> list[np.ndarray]:
    """Each change moved to its most probable frame within ``radius`` frames (and between its neighbours' midpoints):
    the change k -> j after frame t maximises sum_{s<=t} log N_k(x_s) + sum_{s>t} log N_j(x_s), N_k the Gaussian
    (diagonal, on the pooled whitened frames) of segment k's own frames. The MAP of what the activity models'
    ``_refine`` draws from, so that two widths that find the same changes score the same frames."""
    states = _check_states(states)
    mean, white = _whitener(states)
    out = []
    for x, e in zip(states, ends):
        z = (x - mean) @ white
        T = len(z)
        e = np.asarray(e, dtype=int).ravel().copy()
        bounds = np.concatenate([[-1], e, [T - 1]])
        mu = [z[bounds[k] + 1 : bounds[k + 1] + 1].mean(0) for k in range(len(bounds) - 1)]
        var = [z[bounds[k] + 1 : bounds[k + 1] + 1].var(0) + 0.05 for k in range(len(bounds) - 1)]
        for i, c in enumerate(e):
            prev = e[i - 1] if i > 0 else -1
            nxt = bounds[i + 2]
            lo, hi = max(c - radius, (prev + c) // 2 + 1, 0), min(c + radius, (c + nxt) // 2, T - 2)
            if hi < lo:
                continue
            seg = z[lo : hi + 1]
            ll = lambda k: -0.5 * (np.log(var[k]) + (seg - mu[k]) ** 2 / var[k]).sum(1)  # noqa: E731
            e[i] = lo + int(np.argmax(np.cumsum(ll(i) - ll(i + 1))))
        out.append(e)
    return out


def _shortest(ends, T: int) -> int:
    e = np.asarray(ends, dtype=int).ravel()
    return int(np.diff(np.concatenate([[-1], e, [T - 1]])).min())


def choose_width(states: Sequence[np.ndarray], segment: Callable[[int], list[np.ndarray]],
                 widths: Sequence[int] | None = None, tau: float | None = None) -> ScaleChoice:
    """The posterior median width under the frame evidence over ``widths`` (default :func:`width_grid` of the demo
    lengths), each width's changes placed on their frames (:func:`place_changes`) before they are scored:
    ``segment(w)`` returns each demo's change frames found with context width w. ``tau``: one correlation time for
    every width (None: :func:`within_correlation_time`)."""
    states = _check_states(states)
    grid = np.asarray(width_grid([len(x) for x in states]) if widths is None else widths, dtype=int)
    if grid.ndim != 1 or len(grid) == 0 or grid.min() < 1:
        raise ValueError(f"widths must be positive frame counts, got {grid.tolist()}")
    grid = np.unique(grid)
    segs = [place_changes(states, segment(int(w)), int(w)) for w in grid]
    tau = within_correlation_time(states) if tau is None else float(tau)
    ev = np.array([frame_log_evidence(states, e, float(tau)) for e in segs])
    # a segment shorter than tau frames holds less than one effective frame: one Gaussian of its frames is no model
    # of a piece of one smooth movement (its variance is far below the activity's), so such widths are not scored
    short = np.array([min(_shortest(x, len(z)) for x, z in zip(e, states)) < tau for e in segs])
    if not short.all():
        ev = np.where(short, -np.inf, ev)
    counts = np.array([sum(len(x) + 1 for x in e) for e in segs], dtype=int)
    weights = scale_posterior(grid, ev)
    cdf = np.cumsum(weights)
    median = int(grid[min(int(np.searchsorted(cdf, 0.5 - 1e-9)), len(grid) - 1)])
    return ScaleChoice(median, grid, ev, weights, counts, float(tau))


def _moving_mean(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving mean over ``width`` frames, truncated at the ends."""
    T = len(x)
    c = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    t = np.arange(T)
    lo, hi = np.maximum(t - (width - 1) // 2, 0), np.minimum(t + width // 2 + 1, T)
    return (c[hi] - c[lo]) / (hi - lo)[:, None]


def within_correlation_time(states: Sequence[np.ndarray]) -> float:
    """The frames' correlation time within an activity: :func:`correlation_time` of the frames less their centred
    moving mean over :func:`allan_width` frames. Past that width averaging no longer reduces the moving mean's
    fluctuation, so the moving mean follows the changes of activity and not the motion within one: the residual
    keeps the motion's own correlation (a repetition's, a smooth movement's) and loses the changes, which would
    otherwise make the raw frames' correlation time count too few frames."""
    states = _check_states(states)
    w = allan_width(states)
    return correlation_time([x - _moving_mean(x, w) for x in states])


def allan_variance(states: Sequence[np.ndarray], widths: Sequence[int]) -> np.ndarray:
    """Overlapping Allan variance of the frames per width w: half the mean square difference of the means of
    x[t : t + w] and x[t + w : t + 2w], pooled over dimensions and demos (demos shorter than 2w + 1 left out; NaN
    where none is long enough). Frames standardised with the pooled mean and sd first."""
    states = _check_states(states)
    X = np.concatenate(states)
    mu, sd = X.mean(0), X.std(0)
    sd = np.where(sd > 0, sd, 1.0)
    out = np.full(len(widths), np.nan)
    for j, w in enumerate(widths):
        w = int(w)
        if w < 1:
            raise ValueError(f"widths must be positive, got {w}")
        num, den = 0.0, 0
        for x in states:
            if len(x) < 2 * w + 1:
                continue
            c = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum((x - mu) / sd, 0)])
            m = (c[w:] - c[:-w]) / w
            d = m[w:] - m[:-w]
            num += 0.5 * float((d**2).sum())
            den += d.size
        if den:
            out[j] = num / den
    return out


def allan_width(states: Sequence[np.ndarray], widths: Sequence[int] | None = None) -> int:
    """The first local minimum of the Allan variance after its maximum (on a fine geometric grid from 1 frame):
    below the maximum the moving means follow the motion within one cycle or correlation time; past the minimum,
    changes of activity make them differ more. The grid's last width when the variance falls to the end."""
    states = _check_states(states)
    grid = np.asarray(widths if widths is not None else width_grid([len(x) for x in states], lo=1,
                                                                    ratio=2.0**0.125), dtype=int)
    av = allan_variance(states, grid)
    ok = np.isfinite(av)
    grid, av = grid[ok], av[ok]
    if len(grid) == 0:
        raise ValueError("every demo is too short for an Allan variance (fewer than 3 frames)")
    top = int(np.argmax(av))
    for j in range(top + 1, len(av) - 1):
        if av[j] <= av[j + 1]:
            return int(grid[j])
    return int(grid[-1])
