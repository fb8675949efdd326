"""The transition-state stage shared by every model: candidates -> clusters -> pruning -> transitions.

Given a :class:`RegimePosterior` (S joint draws of each demo's regime path; S = 1 for the point estimate):

1. the change points of every draw are the candidate transition states (Algorithm 1, step 8);
2. one nested clusterer is fitted to the candidates (each weighted 1/S; of at most ``fit_draws`` evenly spaced
   draws, reweighted, since S draws are near-copies) and assigns every candidate a cluster, one joint draw per
   regime-path draw (steps 9-13);
3. the weighted pruning rule is applied per draw (steps 14-16, Section IV-D), giving P(survives) per cluster;
4. per demo, the candidates kept in their draw are grouped in time into events (:mod:`events`): P(exists) is the
   fraction of draws with the event, and its time has a posterior median, mean and credible interval. An event's
   cluster is the one most of its draws put it in (``p_cluster`` in the diagnostics says how sure that is).

The time of an event in a draw is the draw's change point c plus a straddle offset u (``RegimePosterior.straddle``,
derived, not tuned): a model that sees the data through windows of offsets o_min..o_max has w - 2 windows that
straddle a change at frame T, and their regime (old or new) is not evidence about T. Change point c (the last
window labelled with the old regime) is therefore consistent with T = c + u for u = o_min + 1, ..., o_max (for the
paper's centred window of 3, u = 0 or 1: T = c when the straddling window took the old regime, T = c + 1 when it
took the new one), and without a reason to prefer one the posterior of T given c spreads evenly over them. Each
draw gets one u per event, balanced over the draws (a random permutation of the draws, seeded by demo and event),
so the intervals and the median come from the posterior alone, with no fixed padding, and the median is not
pulled to the early side. Models of single steps (the AR-HMM) have u = 0.

For the point estimate every kept candidate is a transition, and probabilities and intervals stay unknown (NaN).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from tscdl_bayes.changepoints.base import RegimePosterior
from tscdl_bayes.result import Transition, TransitionCluster
from tscdl_bayes.states import StateSpace
from tscdl_bayes.transitions.candidates import Candidates, collect_candidates
from tscdl_bayes.transitions.clustering import TransitionClusterer
from tscdl_bayes.transitions.events import credible_interval, group_events
from tscdl_bayes.transitions.pruning import PruningResult, outer_of, prune_draws

__all__ = ["StageSettings", "StageOutput", "transition_stage", "summarise", "straddle_offsets"]


@dataclass
class StageSettings:
    """Pruning and summary settings of the transition-state stage."""

    rho: float = 0.5
    level: str = "inner"
    interval: float = 0.9
    min_p: float = 0.05
    event_method: str = "kmeans"
    min_gap: int = 0
    fit_draws: int = 25


@dataclass
class StageOutput:
    transitions: list[Transition]
    clusters: list[TransitionCluster]
    candidates: Candidates
    labels: np.ndarray
    pruning: PruningResult
    diagnostics: dict = field(default_factory=dict)
    #: per transition (same order as ``transitions``): (draw indices, times) of the draws that have it
    event_draws: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)


def transition_stage(
    posterior: RegimePosterior,
    space: StateSpace,
    clusterer: TransitionClusterer,
    weights: np.ndarray,
    settings: StageSettings,
    seed: int | None = 0,
) -> StageOutput:
    """Fit ``clusterer`` on the candidates of ``posterior`` and summarise (see the module docstring)."""
    cand = collect_candidates(posterior, space, settings.min_gap)
    if len(cand):
        fit_rows, n_fit_draws = _fit_rows(cand, settings.fit_draws)
        clusterer.fit(cand.kin[fit_rows], cand.vis[fit_rows],
                      sample_weight=cand.weight[fit_rows] * (cand.n_draws / n_fit_draws),
                      order_key=cand.rel_time[fit_rows], draw=cand.draw[fit_rows])
        labels = np.asarray(clusterer.assign(cand.kin, cand.vis, draw=cand.draw, seed=seed)).astype(str)
    else:
        labels = np.zeros(0, dtype=str)
    return summarise(cand, labels, space, weights, settings, clusterer=clusterer)


def straddle_offsets(straddle, draws: np.ndarray, n_draws: int, key) -> np.ndarray:
    """The straddle offset u of each of ``draws`` for one event (module docstring): u = straddle[pi(s) mod m] for
    a permutation pi of the n_draws draws seeded by ``key``, so every offset gets the same share of the draws."""
    straddle = np.asarray(straddle, dtype=float)
    if len(straddle) <= 1:
        return np.full(len(draws), straddle[0] if len(straddle) else 0.0)
    perm = np.random.default_rng([int(k) for k in key]).permutation(max(int(n_draws), 1))
    return straddle[perm[np.asarray(draws, dtype=int)] % len(straddle)]


def _fit_rows(cand: Candidates, fit_draws: int) -> tuple[np.ndarray, int]:
    """Rows of the candidates of at most ``fit_draws`` evenly spaced draws (all rows when there are fewer draws),
    and how many draws those are.

    The pooled candidates of S draws are S near-copies of one set; the mixture's globals are learned as well from
    a few dozen draws (each weighted S / fit_draws times more), at a fraction of the cost; every candidate is then
    assigned by ``assign``."""
    if fit_draws <= 0 or cand.n_draws <= fit_draws:
        return np.arange(len(cand)), cand.n_draws
    keep = np.unique(np.linspace(0, cand.n_draws - 1, fit_draws).round().astype(int))
    return np.flatnonzero(np.isin(cand.draw, keep)), len(keep)


def transition_counts(cand: Candidates, keep: np.ndarray, ids: list[str], mass: float) -> dict[str, dict[str, float]]:
    """Per demo, the number of transitions that survive pruning: its posterior mean and central ``mass`` interval
    over the draws (one value for a point estimate). Over-segmentation shows here first."""
    S = cand.n_draws
    counts = np.zeros((S, len(ids)))
    np.add.at(counts, (cand.draw[keep], cand.demo[keep]), 1.0)
    out = {}
    for i, d in enumerate(ids):
        lo, hi = credible_interval(counts[:, i], mass) if S > 1 else (float(counts[0, i]), float(counts[0, i]))
        out[d] = {"mean": float(counts[:, i].mean()), "lo": float(lo), "hi": float(hi)}
    return out


def over_segmentation_warning(counts: dict[str, dict[str, float]], n_surviving: int, factor: float = 3.0) -> str | None:
    """One line when demos have many times more transitions than there are surviving transition-state clusters
    (a regime model cutting an activity into its phases: every phase change recurs, and survives pruning)."""
    if not counts:
        return None
    mean = float(np.mean([c["mean"] for c in counts.values()]))
    if mean > factor * max(n_surviving, 1):
        return (f"{mean:.1f} transitions per demo but only {n_surviving} surviving transition-state clusters: "
                f"the model may be cutting activities into phases (over-segmentation); see transition_counts in "
                f"summary.json, or try --model activity")
    return None


def summarise(
    cand: Candidates,
    labels: np.ndarray,
    space: StateSpace,
    weights: np.ndarray,
    settings: StageSettings,
    clusterer: TransitionClusterer | None = None,
    survivors: set[str] | None = None,
) -> StageOutput:
    """Prune per draw and turn kept candidates into transitions and cluster summaries.

    With ``survivors`` (the clusters that survived when the model was fitted) pruning is not re-judged on these
    demos: candidates are kept when their cluster is one of ``survivors`` (used when segmenting new demos).
    """
    S = cand.n_draws
    pr = prune_draws(cand.draw, cand.demo, labels, weights, settings.rho, S, settings.level)
    keep = pr.keep if survivors is None else np.isin(labels, sorted(survivors))
    ids = space.ids
    transitions: list[Transition] = []
    event_draws: list[tuple[np.ndarray, np.ndarray]] = []
    p_cluster: dict[str, list[float]] = {}
    for i, demo_id in enumerate(ids):
        rows = np.flatnonzero((cand.demo == i) & keep)
        if S == 1:
            for r in rows:
                transitions.append(Transition(demo=demo_id, frame=int(cand.frame[r]), cluster=str(labels[r])))
                event_draws.append((np.zeros(1, dtype=int), cand.frame[r : r + 1].astype(float)))
            continue
        for ev in group_events(cand.frame[rows], cand.draw[rows], S, mass=settings.interval,
                               method=settings.event_method, seed=0):
            if ev.p < settings.min_p:
                continue
            # the event's cluster: the most frequent label among the times it took from each draw
            labs = labels[rows[ev.index]].tolist()
            name, count = Counter(labs).most_common(1)[0]
            p_cluster.setdefault(demo_id, []).append(count / len(labs))
            times = ev.times + straddle_offsets(cand.straddle, ev.draws, S, (i, len(event_draws)))
            times = np.clip(times, 0.0, float(space.lengths[i] - 1))
            lo, hi = credible_interval(times, settings.interval)
            median = float(np.quantile(times, 0.5))
            event_draws.append((ev.draws, times))
            transitions.append(
                Transition(
                    demo=demo_id,
                    frame=int(round(median)),
                    cluster=str(name),
                    p_exists=float(ev.p),
                    t_mean=float(times.mean()),
                    t_lo=lo,
                    t_hi=hi,
                )
            )
    clusters = []
    for k, name in enumerate(pr.clusters):
        members = labels == name
        cov = pr.coverage[:, k]
        lo, hi = credible_interval(cov, settings.interval) if S > 1 else (float(cov[0]), float(cov[0]))
        p_surv = float(pr.p_survives[k]) if survivors is None else float(name in survivors)
        clusters.append(
            TransitionCluster(
                id=name,
                parent=outer_of(name) if "." in name else None,
                survives=p_surv > 0.5,
                p_survives=p_surv,
                coverage=float(cov.mean()),
                coverage_lo=lo,
                coverage_hi=hi,
                members=float(members.sum() / S),
                demos={ids[i]: float(pr.reach[:, k, i].mean()) for i in range(len(ids))},
                centre=np.concatenate([cand.kin[members], cand.vis[members]], axis=1).mean(axis=0).round(6).tolist(),
            )
        )
    diag = {
        "n_candidates": int(len(cand)),
        "n_candidates_per_draw": float(len(cand) / S),
        "n_clusters": len(pr.clusters),
        "n_surviving": int(sum(c.survives for c in clusters)),
    }
    diag["transition_counts"] = transition_counts(cand, keep, ids, settings.interval)
    if p_cluster:
        diag["p_cluster_mean"] = float(np.mean([p for v in p_cluster.values() for p in v]))
    if clusterer is not None and hasattr(clusterer, "diagnostics_"):
        diag["clusterer"] = clusterer.diagnostics_
    return StageOutput(transitions, clusters, cand, labels, pr, diag, event_draws)
