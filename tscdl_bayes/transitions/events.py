"""Transition events: times pooled over draws (posterior draws or jackknife runs) grouped into events.

One demo may reach one transition-state cluster several times (a suturing demo repeats each throw), and one draw
may place a transition a frame earlier or later than another. ``group_events`` takes the transition times of one
demo (in one cluster) from every draw and returns events: for each, the fraction of draws that have it (P(exists),
or the jackknife hit rate), and the distribution of its time (mean, sd, central credible interval). Each draw
contributes at most one time per event (the one nearest the event's centre), so a draw that flickers around a
boundary still counts once.

Grouping: ``kmeans`` (the default) first splits the sorted pooled times wherever consecutive times are more than
``gap`` frames apart (so an event that only a few draws have keeps its own, small P(exists)), then splits each
group further by 1-d k-means (quantile start, deterministic) into m events, m = the median number of the group's
times per draw that has any; a time joins the nearest event of its own group. ``dpgmm`` clusters the pooled times
by a DP-GMM with concentration alpha4 (Algorithm 1, step 21, as the paper does for the jackknife). ``exclusive`` is
``kmeans`` after one more step: each run of neighbouring gap groups in which no draw has times in two groups is
merged when so complete an exclusion is unlikely for independent events (the chance that independent events of
those sizes share no draw, a product of hypergeometric terms, below :data:`EXCLUSIVE_LEVEL`). Draws that put one
change either here or some frames further on, never both, describe one change whose time is uncertain; split at
the gaps, it becomes several events of which none may reach P(exists) 0.5 although nearly every draw has it (a
model with one number of steps shared by all demos spreads a weak step boundary so). The run is judged as a whole
because a few draws that put the change far off form groups of one or two draws, which on their own could be
exclusive by chance, and would otherwise keep the large groups on either side of them apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tscdl_bayes.errors import OptionError
from tscdl_bayes.inference.point_dpgmm import DPGMMSettings, fit_dpgmm

__all__ = ["Event", "group_events", "credible_interval"]

#: smallest prior sd (frames) of an event's time in the ``dpgmm`` grouping
MIN_EVENT_SD = 1.0
#: ``exclusive`` grouping: a run of neighbouring groups with no shared draw merges when that chance is below this level
EXCLUSIVE_LEVEL = 0.01


@dataclass
class Event:
    """One transition event of one demo: ``times[k]`` is its time in draw ``draws[k]``; ``index[k]`` is the
    position of that time in the arrays given to :func:`group_events`."""

    times: np.ndarray
    draws: np.ndarray
    index: np.ndarray
    p: float
    mean: float
    median: float
    sd: float
    lo: float
    hi: float


def credible_interval(x: np.ndarray, mass: float = 0.9) -> tuple[float, float]:
    """Central interval holding ``mass`` of the sample (inclusive quantiles, on the integer frame grid)."""
    if len(x) == 0:
        return float("nan"), float("nan")
    q = (1.0 - mass) / 2.0
    lo, hi = np.quantile(x, [q, 1.0 - q], method="inverted_cdf")
    return float(lo), float(hi)


def _kmeans_1d(x: np.ndarray, m: int, iters: int = 50) -> np.ndarray:
    centres = np.quantile(x, (np.arange(m) + 0.5) / m)
    for _ in range(iters):
        lab = np.argmin(np.abs(x[:, None] - centres[None, :]), axis=1)
        new = np.array([x[lab == k].mean() if np.any(lab == k) else centres[k] for k in range(m)])
        if np.allclose(new, centres):
            break
        centres = new
    return np.unique(np.round(centres, 6))


def _gap_groups(times: np.ndarray, gap: float) -> list[np.ndarray]:
    """Indices of ``times`` split where the sorted times jump by more than ``gap``."""
    order = np.argsort(times, kind="stable")
    breaks = np.flatnonzero(np.diff(times[order]) > gap) + 1
    return np.split(order, breaks)


def _p_no_shared_draw(n_a: int, n_b: int, n_draws: int) -> float:
    """The chance that two events held by n_a and n_b of n_draws draws, independently of each other, share no
    draw (hypergeometric: no draw of b among the n_a of a)."""
    from scipy.stats import hypergeom

    return float(hypergeom(n_draws, n_a, n_b).pmf(0))


def _p_all_disjoint(sizes: list[int], n_draws: int) -> float:
    """The chance that events held by ``sizes`` of n_draws draws, independently of each other, share no draw at
    all: the product of each one missing the union of those before it (the same for any order)."""
    p, held = 1.0, 0
    for n in sizes:
        p *= _p_no_shared_draw(held, n, n_draws)
        held += n
    return p


def _merge_exclusive(groups: list[np.ndarray], draws: np.ndarray, n_draws: int, level: float) -> list[np.ndarray]:
    """Merge each run of neighbouring groups (in time order) in which no draw has times in two groups, when the
    chance of so complete an exclusion for independent events is below ``level`` (module docstring).

    The run, not each pair, is judged: groups held by one or two draws (a draw that put the change far off)
    would otherwise stand between the large groups of one spread-out change and keep them apart."""
    out: list[np.ndarray] = []
    run: list[np.ndarray] = []
    sizes: list[int] = []
    held: set[int] = set()

    def close() -> None:
        if len(run) > 1 and _p_all_disjoint(sizes, n_draws) < level:
            out.append(np.concatenate(run))
        else:
            out.extend(run)

    for g in groups:
        d = set(draws[g].tolist())
        if run and held.isdisjoint(d):
            run.append(g)
            sizes.append(len(d))
            held |= d
            continue
        if run:
            close()
        run, sizes, held = [g], [len(d)], d
    if run:
        close()
    return out


def _grouped_centres(times: np.ndarray, draws: np.ndarray, method: str, alpha: float, seed: int, gap: float,
                     n_draws: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """(row indices, event centres) per group of times; each time belongs to an event of its own group."""
    if method in ("kmeans", "exclusive"):
        out = []
        groups = _gap_groups(times, gap)
        if method == "exclusive":
            groups = _merge_exclusive(groups, draws, max(n_draws, int(draws.max()) + 1), EXCLUSIVE_LEVEL)
        for idx in groups:
            counts = np.bincount(draws[idx])
            counts = counts[counts > 0]
            m = max(1, int(np.round(np.median(counts))))
            m = min(m, len(np.unique(times[idx])))
            out.append((idx, _kmeans_1d(times[idx].astype(float), m)))
        return out
    if method == "dpgmm":
        counts = np.bincount(draws)
        trunc = int(min(len(times), max(2, 2 * counts.max() + 1)))
        # the prior sd of an event's time is 5% of the pooled times' sd, but at least MIN_EVENT_SD frames: relative
        # to the spread alone, one event whose times differ by a frame (21, 22, 21) is split into several
        sd = float(np.std(times))
        scale = max(0.05, MIN_EVENT_SD / sd) if sd > 0 else 0.05
        settings = DPGMMSettings(truncation=trunc, alpha=alpha, covariance_type="full", dof_extra=2.0,
                                 cov_prior_scale=scale)
        lab, _, _ = fit_dpgmm(times[:, None].astype(float), settings, seed)
        return [(np.arange(len(times)), np.unique([times[lab == k].mean() for k in np.unique(lab)]))]
    raise OptionError("event_method", method, "one of kmeans, exclusive, dpgmm")


def group_events(
    times: np.ndarray,
    draws: np.ndarray,
    n_draws: int,
    *,
    mass: float = 0.9,
    method: str = "kmeans",
    alpha: float = 1.0,
    seed: int = 0,
    gap: float = 3.0,
) -> list[Event]:
    """Group the times of one demo (and cluster) from ``n_draws`` draws into events, in time order."""
    times = np.asarray(times, dtype=float)
    draws = np.asarray(draws, dtype=int)
    if len(times) == 0:
        return []
    events = []
    for group, centres in _grouped_centres(times, draws, method, alpha, seed, gap, n_draws):
        nearest = np.argmin(np.abs(times[group][:, None] - centres[None, :]), axis=1)
        for k, c in enumerate(centres):
            rows = group[nearest == k]
            if len(rows) == 0:
                continue
            # one time per draw: the one nearest the centre
            order = rows[np.lexsort((np.abs(times[rows] - c), draws[rows]))]
            _, first = np.unique(draws[order], return_index=True)
            chosen = order[first]
            t = times[chosen]
            lo, hi = credible_interval(t, mass)
            events.append(
                Event(
                    times=t,
                    draws=draws[chosen],
                    index=chosen,
                    p=len(chosen) / max(n_draws, 1),
                    mean=float(t.mean()),
                    median=float(np.quantile(t, 0.5, method="inverted_cdf")),
                    sd=float(t.std(ddof=1)) if len(t) > 1 else 0.0,
                    lo=lo,
                    hi=hi,
                )
            )
    return sorted(events, key=lambda e: e.mean)
