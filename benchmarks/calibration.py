"""Are the Bayesian models' transition intervals calibrated? Out-of-sample coverage and simulation-based calibration.

1. Coverage (the paper's synthetic task, Section V-C.1, all four conditions, 6 demos each). For every held-out seed
   (``HELD_OUT_SEEDS``; the seeds used to choose defaults, ``TUNING_SEEDS``, are never reported) and every Bayesian
   model: each true transition is matched to at most one predicted transition within +-3 frames (the matching of
   ``metrics.boundary_scores``); it is covered at level q when the central q interval of the matched transition's
   posterior times (``stage.event_draws``, the times the export holds) contains it. Unmatched true transitions count
   as not covered. Reported pooled and per condition at q = 50/80/90/95%: empirical coverage, mean width
   (hi - lo, frames), the mean signed error of the posterior median (median - truth, matched transitions), and the
   boundary F1 per seed (mean and worst decile). Next to them, on the same true transitions, the jackknife window of
   the point estimate (``tscdl-point`` with the jackknife, Section IV-B), read as mean +- z_q sd.
   Transition times live on a frame grid, so a central q interval of the draws holds a posterior mass of at least
   q, and more when the posterior is sure (every draw on one frame: mass 1, width 0). A calibrated model covers the
   matched transitions at the rate of that attained mass, not of q: ``c90|m`` (coverage of the matched
   transitions) is printed beside ``att90`` (the mean mass the 90% intervals hold; ``attained0.9`` in
   ``summary.json``). The same test on the nominal scale: ``pit90`` is the coverage of the randomized central 90%
   interval, the chance that the randomized PIT u = F(t - 1) + V p(t) at the truth t (V ~ U(0, 1)) lies in
   [0.05, 0.95], averaged over V (``metrics.pit_coverage``; unmatched transitions count 0). A calibrated posterior
   gives q exactly, sure or not (``coverage_pit*`` in ``summary.json``).
2. Simulation-based calibration (Talts et al. 2018). Data sets drawn from each model's own prior; the rank of the
   true first transition time among the posterior draws' first transition times (ties broken at random); a rank
   histogram and a chi-square test of uniformity (``SBC``). ``bayes-dpgmm`` is run with window 1 (its prior is a
   prior over single rows; with overlapping windows no data set is drawn from it) on one demo of iid rows, with the
   preset's restarts and SVI steps; ``arhmm`` on one demo simulated from its sticky HDP-HMM prior, states not
   standardised; ``slds`` on the same switching
   dynamics as a latent state seen through its sensor noise; ``activity`` on statistics drawn from its
   product-partition prior (the exact recursion and its draws; the context statistics are a transform of the data,
   not part of the generative model); ``activity-steps`` on three demos sharing a count and a balance drawn from
   its prior (the counted recursion, the pooled posterior over (S, a) and the draws); ``activity-hsmm`` on one
   demo of statistics from its semi-Markov prior (the variational fit, its joint draws and the exact path sampler),
   under the preset's vague prior on the regime means, under one whose regimes overlap (with q(theta), and with the
   Gibbs sampler, ``sampler = "gibbs"``), and with the true globals.

Results go to ``--out`` (JSON lines, one per fit, so an interrupted run resumes where it stopped; ``calibration.png``
with the coverage curves and the rank histograms) and a table on stdout.

    python benchmarks/calibration.py [--seeds 20] [--models bayes-dpgmm arhmm slds activity activity-steps activity-hsmm]
        [--sbc 30]
        [--out /tmp/calibration]
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from synthetic_conditions import HELD_OUT_SEEDS, TUNING_SEEDS  # noqa: E402

LEVELS = (0.5, 0.8, 0.9, 0.95)
#: every Bayesian preset (models/*.toml whose change points come with posterior draws)
BAYESIAN = ("bayes-dpgmm", "arhmm", "slds", "activity", "activity-steps", "activity-hsmm")
TOL = 3


# -- coverage on the synthetic task ------------------------------------------------------------------------------------
def _central(times: np.ndarray, q: float) -> tuple[float, float]:
    from tscdl_bayes.transitions.events import credible_interval

    return credible_interval(np.asarray(times, dtype=float), q)


def score_bayesian(seg, task) -> list[dict]:
    """One record per true transition: matched or not, the matched posterior's intervals, median and F1 inputs."""
    from tscdl_bayes.metrics import match_boundaries  # the matching every interval score uses
    from tscdl_bayes.metrics import boundary_scores_many, pit_coverage

    res = seg.result_
    stage = seg.stage_
    rows = []
    by_demo: dict[str, list[int]] = {}
    for j, t in enumerate(res.transitions):
        if t.p_exists >= 0.5:
            by_demo.setdefault(t.demo, []).append(j)
    for d in res.demo_ids:
        truth = np.asarray(task.truth[d], dtype=int)
        idx = by_demo.get(d, [])
        pred = np.array([res.transitions[j].frame for j in idx], dtype=int)
        match = dict(match_boundaries(truth, pred, TOL))
        for i, T in enumerate(truth):
            rec = {"demo": d, "truth": int(T), "matched": i in match}
            if i in match:
                times = stage.event_draws[idx[match[i]]][1]
                rec["median"] = float(np.quantile(times, 0.5))
                rec["frame"] = int(res.transitions[idx[match[i]]].frame)
                for q in LEVELS:  # the randomized central q interval's chance of holding the truth (module doc)
                    rec[f"pit{q}"] = pit_coverage(times, T, q)
                for q in LEVELS:
                    lo, hi = _central(times, q)
                    rec[f"lo{q}"], rec[f"hi{q}"] = lo, hi
                    rec[f"mass{q}"] = float(np.mean((times >= lo) & (times <= hi)))
            rows.append(rec)
    pred_all = res.predicted_frames(0.5)
    _, _, f1 = boundary_scores_many([task.truth[d] for d in res.demo_ids], [pred_all[d] for d in res.demo_ids], TOL)
    return rows, float(f1)


def score_jackknife(res, task) -> list[dict]:
    """The point estimate's jackknife windows on the same true transitions (mean +- z_q sd, Gaussian)."""
    from scipy.stats import norm

    from tscdl_bayes.metrics import match_boundaries

    rows = []
    for d in res.demo_ids:
        truth = np.asarray(task.truth[d], dtype=int)
        ts = [t for t in res.transitions_for(d, 0.0) if np.isfinite(t.jk_mean)]
        pred = np.array([t.frame for t in ts], dtype=int)
        match = dict(match_boundaries(truth, pred, TOL))
        for i, T in enumerate(truth):
            rec = {"demo": d, "truth": int(T), "matched": i in match}
            if i in match:
                t = ts[match[i]]
                rec["median"] = float(t.jk_mean)
                for q in LEVELS:
                    z = float(norm.ppf(0.5 + q / 2))
                    rec[f"lo{q}"], rec[f"hi{q}"] = t.jk_mean - z * t.jk_sd, t.jk_mean + z * t.jk_sd
            rows.append(rec)
    return rows


def run_fit(model: str, cond: str, seed: int, demos: int, overrides: dict | None = None) -> dict:
    from tscdl_bayes.cli.common import SYNTHETIC_CONDITIONS
    from tscdl_bayes.config import load_model
    from tscdl_bayes.data.synthetic import synthesize

    task = synthesize(demos, seed=seed, **SYNTHETIC_CONDITIONS[cond])
    t0 = time.perf_counter()
    if model == "jackknife":
        seg = load_model("tscdl-point").build(random_state=seed, jackknife=True)
        seg.fit(task.demos)
        rows, f1 = score_jackknife(seg.result_, task), float("nan")
    else:
        preset = load_model(model)
        seg = (preset.with_overrides(overrides) if overrides else preset).build(random_state=seed)
        seg.fit(task.demos)
        rows, f1 = score_bayesian(seg, task)
    return {"model": model, "condition": cond, "seed": seed, "f1": f1, "rows": rows,
            "seconds": time.perf_counter() - t0}


def summarise(records: list[dict], models, conditions, jk_seeds=()) -> dict:
    """Per model: each condition, all pooled, and pooled over the seeds the jackknife ran on ("jackknife seeds")."""
    out = {}
    for m in models:
        for cond in list(conditions) + ["pooled", "jackknife seeds"]:
            recs = [r for r in records if r["model"] == m and (cond in ("pooled", "jackknife seeds")
                                                                or r["condition"] == cond)]
            if cond == "jackknife seeds":
                recs = [r for r in recs if r["seed"] in jk_seeds]
            rows = [row for r in recs for row in r["rows"]]
            if not rows:
                continue
            matched = [row for row in rows if row["matched"]]
            entry = {"n_seeds": len({(r["condition"], r["seed"]) for r in recs}), "n_true": len(rows),
                     "recall": len(matched) / len(rows)}
            for q in LEVELS:
                cov = [row[f"lo{q}"] <= row["truth"] <= row[f"hi{q}"] for row in matched]
                entry[f"coverage{q}"] = float(np.sum(cov) / len(rows))
                entry[f"width{q}"] = float(np.mean([row[f"hi{q}"] - row[f"lo{q}"] for row in matched])) \
                    if matched else float("nan")
            for q in LEVELS:  # coverage given a match, beside the posterior mass the intervals hold (module doc)
                entry[f"coverage_matched{q}"] = float(np.mean([row[f"lo{q}"] <= row["truth"] <= row[f"hi{q}"]
                                                               for row in matched])) if matched else float("nan")
                mass = [row[f"mass{q}"] for row in matched if f"mass{q}" in row]
                entry[f"attained{q}"] = float(np.mean(mass)) if mass and len(mass) == len(matched) else float("nan")
            if matched and all(f"pit{LEVELS[-1]}" in row for row in matched):  # randomized PIT (module doc)
                for q in LEVELS:
                    pit = [row[f"pit{q}"] for row in matched]
                    entry[f"coverage_pit{q}"] = float(np.sum(pit) / len(rows))
                    entry[f"coverage_pit_matched{q}"] = float(np.mean(pit))
            err = [row["median"] - row["truth"] for row in matched]
            entry["median_error"] = float(np.mean(err)) if err else float("nan")
            entry["abs_median_error"] = float(np.mean(np.abs(err))) if err else float("nan")
            f1 = np.array([r["f1"] for r in recs], dtype=float)
            if np.isfinite(f1).any():
                entry["f1_mean"] = float(np.nanmean(f1))
                entry["f1_worst_decile"] = float(np.nanquantile(f1, 0.1))
                entry["f1_min"] = float(np.nanmin(f1))
            out[(m, cond)] = entry
    return out


# -- simulation-based calibration --------------------------------------------------------------------------------------
def _first_change(path: np.ndarray) -> int:
    j = np.flatnonzero(path[1:] != path[:-1])
    return int(j[0]) + 1 if len(j) else len(path)


def _memory_demos(x: np.ndarray):
    from tscdl_bayes.data.demo import DemoSet, Demonstration

    cols = [f"x{j}" for j in range(x.shape[1])]
    return DemoSet([Demonstration(id="sim", kinematics=x, columns=cols)])


def sbc_dpgmm(rep: int, n_rows: int, n_draws: int, scale_rows: bool = True) -> float:
    """One SBC replicate of bayes-dpgmm (window 1): rank of the true first change among the posterior draws'.
    The fit has the preset's restarts and SVI steps (one short fit over-splits a dominant component; see
    docs/experiments.md) and z-scores its rows as the preset does, or with ``scale_rows=False`` (the "rows as
    drawn" variant) fits them in the units the priors drew them in."""
    import torch

    from tscdl_bayes.changepoints.dpgmm import BayesDPGMM
    from tscdl_bayes.states import build_states

    rng = np.random.default_rng([12, rep])
    fit = dict(_preset_fit("bayes-dpgmm", ("restarts", "num_steps")))  # its SVI as the preset runs it
    m = BayesDPGMM(window=1, basis="raw", truncation=5, random_state=rep, scale_rows=scale_rows, **fit)
    d = 2
    K, a = m.truncation, m.alpha
    beta = rng.beta(1.0, a, size=K - 1)
    w = np.append(beta, 1.0) * np.concatenate([[1.0], np.cumprod(1 - beta)])
    level = np.full(d, m.noise_scale)
    mu = rng.normal(0.0, m.mean_scale, size=(K, d))
    sig = np.exp(rng.normal(np.log(level), m.noise_sd, size=(K, d)))
    W = rng.normal(0.0, m.factor_scale, size=(K, d, m.rank))
    z = rng.choice(K, size=n_rows, p=w / w.sum())
    x = np.stack([rng.multivariate_normal(mu[k], W[k] @ W[k].T + np.diag(sig[k] ** 2)) for k in z])
    space = build_states(_memory_demos(x), "K", standardize=False)
    torch.manual_seed(rep)
    m.fit(space)
    post = m.posterior(space, n_draws, seed=rep)
    sims = np.array([_first_change(p) for p in post.paths[0]])
    true = _first_change(z)
    return (np.sum(sims < true) + rng.integers(0, np.sum(sims == true) + 1)) / len(sims)


def _sticky_path(rng, m, K: int, n: int, globals_out: dict | None = None) -> np.ndarray:
    """A regime path of n steps from the sticky weak-limit HDP-HMM prior of ``m`` (gamma, alpha, kappa); the chain's
    globals (pi0, P) go into ``globals_out`` when given."""
    v = rng.beta(1.0, m.gamma, size=K - 1)
    beta = np.append(v, 1.0) * np.concatenate([[1.0], np.cumprod(1 - v)])
    base = np.maximum(m.alpha * beta, 1e-4)
    pi0 = rng.dirichlet(base)
    extra = m._stickiness(K)  # kappa on the diagonal (and the pause regime, when the model has one)
    P = np.stack([rng.dirichlet(base + extra[k]) for k in range(K)])
    z = np.zeros(n, dtype=int)
    z[0] = rng.choice(K, p=pi0 @ P)
    for t in range(1, n):
        z[t] = rng.choice(K, p=P[z[t - 1]])
    if globals_out is not None:
        globals_out.update(pi0=pi0, P=P)
    return z


def _switching_ar(rng, m, z: np.ndarray, d: int, globals_out: dict | None = None, K: int | None = None) -> np.ndarray:
    """States x(0..T-1) of the switching VAR(1) x(t+1) = A_z x(t) + b_z + e, parameters from ``m``'s prior (for
    ``K`` regimes; default: all of the model's when it has a pause, else those the path uses, which keeps the draws
    of models without one as they were); they go into ``globals_out`` when given."""
    if K is None:
        K = m.n_regimes if getattr(m, "rest", 0) > 0 else int(z.max()) + 1
    K = int(K)
    A = np.eye(d) + rng.normal(0.0, m.a_scale, size=(K, d, d))
    b = rng.normal(0.0, m.b_scale, size=(K, d))
    sd = np.exp(rng.normal(np.log(m.noise_scale), m.noise_spread, size=(K, d)))
    if getattr(m, "rest", 0) > 0:  # the pause regime, the last of the model's K
        if K != m.n_regimes:
            raise ValueError("a model with a rest regime simulates all of its K regimes (pass K)")
        A[-1], b[-1] = np.eye(d), 0.0
    x = np.zeros((len(z) + 1, d))
    x[0] = rng.normal(0.0, 1.0, size=d)
    for t, k in enumerate(z):
        x[t + 1] = A[k] @ x[t] + b[k] + rng.normal(0.0, np.sqrt(sd[k] ** 2 + m.noise_floor ** 2))
    if globals_out is not None:
        globals_out.update(A=A, b=b, sd=sd)
    return x


#: overrides of the AR-HMM and SLDS replicates' SVI restarts and start (``--sbc-restarts``, ``--sbc-start``); by
#: default each replicate fits as its preset does
SBC_FIT: dict = {}


@functools.lru_cache(maxsize=None)
def _preset_fit(preset: str, keys: tuple[str, ...] = ("restarts", "init_start")) -> tuple[tuple[str, object], ...]:
    """The preset's values of ``keys`` (by default its restarts and init_start, and its pause regime), read once."""
    from tscdl_bayes.config import load_model

    cp = load_model(preset).build().changepoints
    keys = tuple(keys) + (("rest",) if hasattr(cp, "rest") else ())
    return tuple((k, getattr(cp, k)) for k in keys)


def _sbc_fit(preset: str) -> dict:
    """The preset's restarts, start (and pause regime), the first two overridden by ``SBC_FIT``."""
    return {**dict(_preset_fit(preset)), **SBC_FIT}


def _rank(rng, sims: np.ndarray, true: int) -> float:
    return (np.sum(sims < true) + rng.integers(0, np.sum(sims == true) + 1)) / len(sims)


def sbc_arhmm(rep: int, n_frames: int, n_draws: int) -> float:
    """One SBC replicate of the AR-HMM: data from its own prior (sticky HDP-HMM, slow linear dynamics)."""
    from tscdl_bayes.changepoints.arhmm import ARHMM
    from tscdl_bayes.states import build_states

    rng = np.random.default_rng([13, rep])
    K, d = 4, 2
    m = ARHMM(n_regimes=K, num_steps=400, min_steps=100, progress=False, random_state=rep, **_sbc_fit("arhmm"))
    z = _sticky_path(rng, m, K, n_frames - 1)
    x = _switching_ar(rng, m, z, d)
    space = build_states(_memory_demos(x), "K", standardize=False)
    m.fit(space)
    post = m.posterior(space, n_draws, seed=rep)
    return _rank(rng, np.array([_first_change(p) for p in post.paths[0]]), _first_change(z))


def sbc_arhmm_known_globals(rep: int, n_frames: int, n_draws: int) -> float:
    """The AR-HMM's SBC with the globals fixed at their true values: the same kind of data as :func:`sbc_arhmm`, the
    paths drawn by the model's own forward-filtering backward sampling (``arhmm.posterior.regime_posterior``) under
    the simulated globals. It separates the path sampler and frame convention (tested here) from the inference of
    the globals (what :func:`sbc_arhmm` adds)."""
    import torch

    from tscdl_bayes.changepoints.arhmm import ARHMM
    from tscdl_bayes.changepoints.arhmm.emission import Steps
    from tscdl_bayes.changepoints.arhmm.posterior import regime_posterior
    from tscdl_bayes.states import build_states

    rng = np.random.default_rng([17, rep])
    K, d = 4, 2
    m = ARHMM(n_regimes=K, progress=False, random_state=rep)
    g: dict = {}
    z = _sticky_path(rng, m, K, n_frames - 1, g)
    x = _switching_ar(rng, m, z, d, g, K=K)
    steps = Steps.of(build_states(_memory_demos(x), "K", standardize=False), torch.float64)
    draws = {k: torch.as_tensor(np.broadcast_to(v, (n_draws,) + np.shape(v)).copy(), dtype=torch.float64)
             for k, v in g.items()}
    post = regime_posterior(draws, {k: v[:1] for k, v in draws.items()}, steps, m._loglik,
                            torch.Generator().manual_seed(rep))
    return _rank(rng, np.array([_first_change(p) for p in post.paths[:, 0, :].numpy()]), _first_change(z))


def sbc_slds(rep: int, n_frames: int, n_draws: int) -> float:
    """One SBC replicate of the latent-state SLDS: the same switching VAR(1), now a latent state s, seen through
    y = s + v, v ~ N(0, diag(r^2 + floor^2)), r from the model's LogNormal prior (C = I)."""
    from tscdl_bayes.changepoints.slds import SLDS
    from tscdl_bayes.states import build_states

    rng = np.random.default_rng([14, rep])
    K, d = 4, 2
    m = SLDS(n_regimes=K, num_steps=400, min_steps=100, progress=False, random_state=rep, **_sbc_fit("slds"))
    z = _sticky_path(rng, m, K, n_frames - 1)
    s = _switching_ar(rng, m, z, d)
    r = np.exp(rng.normal(np.log(m.obs_noise_scale), m.obs_noise_spread, size=d))
    y = s + rng.normal(0.0, 1.0, size=s.shape) * np.sqrt(r**2 + m.obs_noise_floor**2)
    space = build_states(_memory_demos(y), "K", standardize=False)
    m.fit(space)
    post = m.posterior(space, n_draws, seed=rep)
    return _rank(rng, np.array([_first_change(p) for p in post.paths[0]]), _first_change(z))


def sbc_slds_known_globals(rep: int, n_frames: int, n_draws: int) -> float:
    """The SLDS's SBC with the globals fixed at their true values: the data sets of :func:`sbc_slds` (same streams),
    the paths drawn by the model's own GPB2 pairwise chain and FFBS (``SLDS._chain``) under the simulated pi0, P, A,
    b, Q and R. It tests the moment-matched path posterior and the frame convention apart from the inference of the
    globals."""
    import torch

    from tscdl_bayes.changepoints.arhmm.emission import Steps
    from tscdl_bayes.changepoints.slds import SLDS
    from tscdl_bayes.changepoints.slds.model import frames_of
    from tscdl_bayes.inference.hmm import hmm_sample_paths
    from tscdl_bayes.states import build_states

    rng = np.random.default_rng([14, rep])
    K, d = 4, 2
    m = SLDS(n_regimes=K, progress=False, random_state=rep, **_sbc_fit("slds"))
    g: dict = {}
    z = _sticky_path(rng, m, K, n_frames - 1, g)
    s = _switching_ar(rng, m, z, d, g, K=K)
    r = np.exp(rng.normal(np.log(m.obs_noise_scale), m.obs_noise_spread, size=d))
    y = s + rng.normal(0.0, 1.0, size=s.shape) * np.sqrt(r**2 + m.obs_noise_floor**2)
    g["r_sd"] = r
    steps = Steps.of(build_states(_memory_demos(y), "K", standardize=False), torch.float64)
    draws = {k: torch.as_tensor(np.broadcast_to(v, (n_draws,) + np.shape(v)).copy(), dtype=torch.float64)
             for k, v in g.items()}
    draws.update(W=None, C=None, d=None)
    frames, frame_mask = frames_of(steps.x_prev, steps.x_next, steps.mask)
    with torch.no_grad():
        init, trans, ll, _ = m._chain(draws, frames, frame_mask)
        paths = hmm_sample_paths(init, trans, ll, 1, steps.mask, generator=torch.Generator().manual_seed(rep)).paths[0]
    return _rank(rng, np.array([_first_change(p) for p in paths[:, 0, :].numpy()]), _first_change(z))


def sbc_activity(rep: int, n_frames: int, n_draws: int) -> float:
    """One SBC replicate of ``activity``'s change-point posterior (``inference.partition``), on its own prior.

    The model's generative part is over the (whitened) context statistics, not over raw frames, so the replicate
    draws statistics: (rate q, shape r) uniform on the model's grid, segment lengths D + NegBin(r, q), each
    segment's mean from N(0, diag(s^2)), frames N(mean, I) (power 1: the statistics are drawn independent, so
    nothing is counted twice). The pieces the model would estimate from data (the grids, the between-segment
    variance, the minimum duration; a block of one frame) are set to the prior's, and the recursion prunes as the
    preset does, so the test is of the recursion the model ships and of its draws."""
    from tscdl_bayes.changepoints.activity.segments import _SHAPES, ContextSegments
    from tscdl_bayes.inference.partition import partition_posterior, partition_sample

    rng = np.random.default_rng([15, rep])
    p, D = 2, 5
    m = ContextSegments(block=1, random_state=rep)
    m.width_, m.power_, m.duration_ = 4, 1.0, D
    m.between_ = np.full(p, 4.0)
    means = np.geomspace(2.0 * D, float(n_frames), 8)
    qs, rs = np.meshgrid(1.0 / (means - D + 1.0), np.asarray(_SHAPES, dtype=float), indexing="ij")
    qs, rs = qs.ravel(), rs.ravel()
    j = rng.integers(len(qs))
    ends, t = [], -1
    while True:
        t += D + int(rng.negative_binomial(rs[j], qs[j]))
        if t >= n_frames - 1:
            break
        ends.append(t)
    y = np.zeros((n_frames, p))
    for a, b in zip([-1] + ends, ends + [n_frames - 1]):
        y[a + 1:b + 1] = rng.normal(0.0, np.sqrt(m.between_)) + rng.normal(0.0, 1.0, size=(b - a, p))
    seg = m._segment_table(y)
    post = partition_posterior(seg, D, qs, prune=m.prune, shape=rs)
    w = np.exp(post.log_z - post.log_z.max())
    w /= w.sum()
    sims = []
    for _ in range(n_draws):
        i = rng.choice(len(qs), p=w)
        e = partition_sample(seg, D, qs[i], post.at(i), rng, shape=rs[i])
        sims.append(int(e[0]) + 1 if len(e) else n_frames)
    return _rank(rng, np.array(sims), ends[0] + 1 if ends else n_frames)


def sbc_activity_steps(rep: int, n_frames: int, n_draws: int) -> float:
    """One SBC replicate of ``activity-steps``' shared-count posterior (``inference.partition.counted_partition``),
    on its own prior: three demos of ``n_frames`` statistics share S ~ Uniform{1..6} segments and a balance a
    uniform on the model's grid; each demo's excess lengths are Dirichlet-multinomial(a) (Dirichlet shares, then a
    multinomial), segment means N(0, diag(s^2)), frames N(mean, I). The pieces the model estimates from data are set
    to the prior's, as in :func:`sbc_activity`; the recursions prune as the preset does. The rank is that of the first
    demo's first change among draws of (S, a) from the pooled posterior, then of its segmentation given them. With
    the preset's ``drift`` g > 0 each segment's mean also drifts across it, beta ~ N(0, g^2) per dimension times
    u(t) = (t - t_mid) / n, as in ``SharedSteps._segment_table``."""
    from tscdl_bayes.changepoints.activity.shared_steps import _BALANCES, SharedSteps
    from tscdl_bayes.config import load_model
    from tscdl_bayes.inference.partition import counted_partition, counted_sample, partition_posterior

    rng = np.random.default_rng([16, rep])
    p, D, n_demos, s_max = 2, 5, 3, 6
    g = float(load_model("activity-steps").changepoint_params.get("drift", 0.0))
    m = SharedSteps(block=1, drift=g, random_state=rep)
    m.width_, m.power_, m.duration_ = 4, 1.0, D
    m.between_ = np.full(p, 4.0)
    S = int(rng.integers(1, s_max + 1))
    j_true = int(rng.integers(len(_BALANCES)))
    a = _BALANCES[j_true]
    first, tables, segs = None, [], []
    for d in range(n_demos):
        shares = rng.dirichlet(np.full(S, a))
        lengths = D + rng.multinomial(n_frames - S * D, shares)
        ends = np.cumsum(lengths)[:-1] - 1
        if d == 0:
            first = int(ends[0]) + 1 if len(ends) else n_frames
        parts = []
        for n in lengths:
            u = (np.arange(n) - (n - 1) / 2.0)[:, None] / n
            drift = rng.normal(0.0, g, size=p) * u if g > 0 else 0.0
            parts.append(rng.normal(0.0, np.sqrt(m.between_)) + drift + rng.normal(0.0, 1.0, size=(n, p)))
        y = np.concatenate(parts)
        seg = m._segment_table(y)
        post = partition_posterior(seg, D, 1.0 / (n_frames / s_max), prune=m.prune, backward=False)
        tables.append(counted_partition(seg, D, post, s_max, np.asarray(_BALANCES)))
        segs.append(seg)
    ev = sum(t.log_evidence() for t in tables)[:, 1:]
    w = np.exp(ev - ev.max()).ravel()
    w /= w.sum()
    sims = []
    for _ in range(n_draws):
        j, i = np.unravel_index(rng.choice(len(w), p=w), ev.shape)
        e = counted_sample(segs[0], tables[0], int(i) + 1, rng, int(j))
        sims.append(int(e[0]) + 1 if len(e) else n_frames)
    return _rank(rng, np.array(sims), first)


def _hsmm_replicate(rep: int, n_frames: int, mean_precision: float | None):
    """An ``activity-hsmm`` model set to the SBC's K = 3, D = 5, power 1 (and the regime means' prior precision),
    its globals drawn from its priors, one demo of statistics and its regime path (see :func:`sbc_activity_hsmm`)."""
    from tscdl_bayes.changepoints.activity.hsmm import ActivityHSMM
    from tscdl_bayes.inference.conjugate import nw_sample

    rng = np.random.default_rng([18, rep])
    p, D, K = 2, 5, 3
    m = ActivityHSMM(min_regimes=K, max_regimes=K, random_state=rep)
    m.width_, m.power_, m.duration_, m.n_regimes_ = 4, 1.0, D, K
    if mean_precision is not None:
        m._MEAN_PRECISION = float(mean_precision)
    mu, lam = nw_sample(m._prior(K, p), rng)
    g = {"mu": mu, "lam": lam, "stay": rng.beta(m.stay_a, m.stay_b, size=K),
         "exit": np.stack([rng.dirichlet(np.full(K - 1, m.exit_conc)) for _ in range(K)]),
         "init": rng.dirichlet(np.full(K, m.init_conc / K))}
    while True:  # the chain conditioned on a complete last regime
        z, k, c = np.zeros(n_frames, dtype=int), int(rng.choice(K, p=g["init"])), 0
        for t in range(n_frames):
            if t > 0:
                if c < D - 1:
                    c += 1
                elif rng.random() >= g["stay"][k]:
                    k, c = int(np.delete(np.arange(K), k)[rng.choice(K - 1, p=g["exit"][k])]), 0
            z[t] = k
        if c == D - 1:
            break
    y = np.stack([rng.multivariate_normal(mu[k], np.linalg.inv(lam[k])) for k in z])
    return rng, m, g, y, z


def sbc_activity_hsmm(rep: int, n_frames: int, n_draws: int, mean_precision: float | None = None,
                      sampler: str = "vb") -> float:
    """One SBC replicate of ``activity-hsmm``'s regime posterior, on its own prior: K = 3 regimes, globals from the
    model's priors (Normal-Wishart means and precisions of the statistics, stay a_k ~ Beta(stay_a, stay_b), next
    regime B[k] ~ Dir(exit_conc), first regime pi ~ Dir(init_conc / K)), then one demo of ``n_frames`` statistics:
    each regime lasts D frames, then stays with probability a_k per frame (the chain of
    :mod:`~tscdl_bayes.inference.hsmm`; a path whose last regime is shorter than D is drawn again, as the model
    conditions on it), frames y(t) ~ N(mu_z, Lambda_z^-1), power 1 (independent statistics, counted once). K, D and
    the power are set to the prior's; the fit is the preset's variational Bayes (``_fit_k``, q(theta) mean-field),
    the draws are the model's own (``_draw_globals``, then ``_regime_paths``: exact FFBS per draw). The rank is that
    of the first change at the statistics' resolution (``_refine``, which moves a change onto its frame using the
    raw frames, is not part of this generative model).

    Under the preset's vague prior on the regime means (``_MEAN_PRECISION``, ten within-regime sds) the regimes are
    far apart, and about 95% of replicates have a posterior whose draws all agree on the first change: that tests
    the sampler and the frame convention (a one-frame shift gives p ~ 1e-79), but hardly the spread. With
    ``mean_precision = 1`` (means about one within-regime sd apart; the variant ``activity-hsmm|overlapping
    regimes``, fitted under that same prior) about 70% of replicates are uncertain, and a likelihood tempered by a
    wrong power (0.5) fails (p ~ 1e-4 on 100 replicates). ``sampler = "gibbs"`` draws the globals from the model's
    Gibbs chain instead of q(theta) (``activity-hsmm|overlapping regimes, gibbs``)."""
    rng, m, _, y, z = _hsmm_replicate(rep, n_frames, mean_precision)
    _, q, _, _ = m._fit_k([y], m.n_regimes_, rep)
    q.pop("R")
    m.q_, m.stats_, m.sampler, m.progress = q, [y], sampler, False
    _, paths = m._regime_paths([y], m._draw_globals(n_draws, rep), np.random.default_rng([18, rep, 1]))
    return _rank(rng, np.array([_first_change(path) for path in paths[:, 0, :]]), _first_change(z))


def sbc_activity_hsmm_known_globals(rep: int, n_frames: int, n_draws: int) -> float:
    """``activity-hsmm``'s SBC with the globals fixed at their true values: the data sets of the overlapping-regimes
    variant of :func:`sbc_activity_hsmm`, the paths drawn by the model's own exact sampler (``_regime_paths``) under
    the simulated globals. It tests the semi-Markov recursion, its sampler and the frame convention apart from the
    variational fit."""
    rng, m, g, y, z = _hsmm_replicate(rep, n_frames, 1.0)
    _, paths = m._regime_paths([y], [g] * n_draws, np.random.default_rng([18, rep, 1]))
    return _rank(rng, np.array([_first_change(path) for path in paths[:, 0, :]]), _first_change(z))


#: the model each SBC replicate exercises, its function and data size (rows / frames)
SBC = (("bayes-dpgmm", sbc_dpgmm, 40),
       ("bayes-dpgmm|rows as drawn", functools.partial(sbc_dpgmm, scale_rows=False), 40),
       ("arhmm", sbc_arhmm, 60), ("arhmm|known globals", sbc_arhmm_known_globals, 60),
       ("slds", sbc_slds, 60), ("slds|known globals", sbc_slds_known_globals, 60), ("activity", sbc_activity, 120),
       ("activity-steps", sbc_activity_steps, 120), ("activity-hsmm", sbc_activity_hsmm, 120),
       ("activity-hsmm|overlapping regimes", functools.partial(sbc_activity_hsmm, mean_precision=1.0), 120),
       ("activity-hsmm|overlapping regimes, gibbs",
        functools.partial(sbc_activity_hsmm, mean_precision=1.0, sampler="gibbs"), 120),
       ("activity-hsmm|known globals", sbc_activity_hsmm_known_globals, 120))


def rank_test(ranks: np.ndarray, bins: int = 5) -> tuple[np.ndarray, float]:
    """Rank histogram (``bins`` equal bins of the normalised rank) and the chi-square p-value of uniformity."""
    from scipy.stats import chisquare

    counts = np.histogram(np.clip(ranks, 0, 1 - 1e-12), bins=bins, range=(0.0, 1.0))[0]
    return counts, float(chisquare(counts).pvalue)


# -- driver --------------------------------------------------------------------------------------------------------
def _load(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _append(path: Path, rec: dict) -> None:
    with path.open("a") as fh:
        fh.write(json.dumps(rec) + "\n")


def plot(summary, models, sbc: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pit = any(f"coverage_pit{LEVELS[0]}" in summary.get((m, "pooled"), {}) for m in models)
    curves = [("coverage", "frame intervals")] + ([("coverage_pit", "randomized intervals (PIT)")] if pit else [])
    n = len(curves) + len(sbc)
    cols = min(4, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.8 * rows), squeeze=False)
    axes = axes.ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    for ax, (key, what) in zip(axes, curves):
        ax.plot([0.4, 1], [0.4, 1], color="grey", lw=0.8, ls="--", label="nominal")
        for (m, style) in zip(models, ("o-", "s--", "^:", "d-.", "v-", "x--", "P-", "*:")):
            e = summary.get((m, "pooled"))
            if e and f"{key}{LEVELS[0]}" in e:
                ax.plot(LEVELS, [e[f"{key}{q}"] for q in LEVELS], style, label=m, alpha=0.85)
        ax.set_xlabel("nominal coverage")
        ax.set_ylabel("empirical coverage (held-out seeds)")
        ax.set_title(f"transition times, {what}, 4 conditions pooled", fontsize=8)
        ax.legend(fontsize=7, loc="center right" if key == "coverage" else "lower right")
    for ax, (m, (counts, p)) in zip(axes[len(curves):], sbc.items()):
        ax.bar(np.arange(len(counts)), counts, color="tab:blue")
        ax.axhline(np.mean(counts), color="grey", ls="--", lw=0.8)
        ax.set_title(f"SBC {m}: first transition, p = {p:.3f}", fontsize=9)
        ax.set_xlabel("rank bin")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", nargs="+", default=list(BAYESIAN),
                    help="Bayesian presets to score (default: all of them)")
    ap.add_argument("--seeds", type=int, default=20, help="how many of HELD_OUT_SEEDS (20 for the published tables)")
    ap.add_argument("--conditions", nargs="+", default=None)
    ap.add_argument("--demos", type=int, default=6)
    ap.add_argument("--no-jackknife", action="store_true")
    ap.add_argument("--jackknife-seeds", type=int, default=5,
                    help="run the jackknife (N more point fits per task) on the first this many seeds only")
    ap.add_argument("--skip-coverage", action="store_true", help="only the SBC (and the summary of finished fits)")
    ap.add_argument("--reverse", action="store_true",
                    help="last seed first (a second process on the same --out then meets the first in the middle)")
    ap.add_argument("--sbc", type=int, default=30, help="SBC replicates per model (0: skip)")
    ap.add_argument("--sbc-first", type=int, default=0,
                    help="the first replicate's index (replicates --sbc-first .. + --sbc - 1): fresh data sets to "
                         "check a change that the replicates from 0 on were used to find")
    ap.add_argument("--sbc-draws", type=int, default=99)
    ap.add_argument("--sbc-restarts", type=int, default=None,
                    help="SVI restarts of the arhmm and slds replicates (default: their presets')")
    ap.add_argument("--sbc-start", default=None, choices=("kmeans", "temporal", "mixed"),
                    help="the arhmm and slds replicates' init_start (default: their presets')")
    ap.add_argument("--out", type=Path, default=Path("calibration-out"))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="override a preset value for the coverage fits (logged with each fit; an --out holding "
                         "fits of other values is refused)")
    ap.add_argument("--tuning", action="store_true",
                    help="score the tuning seeds instead (for choosing defaults; never reported)")
    args = ap.parse_args(argv)
    from tqdm.auto import tqdm

    from tscdl_bayes.cli.common import SYNTHETIC_CONDITIONS, set_threads

    _limits = set_threads(args.threads)  # noqa: F841
    SBC_FIT.update({k: v for k, v in (("restarts", args.sbc_restarts), ("init_start", args.sbc_start))
                    if v is not None})
    from tscdl_bayes.cli.common import parse_overrides

    overrides = parse_overrides(args.set)
    warnings.simplefilter("ignore")
    seeds = list((TUNING_SEEDS if args.tuning else HELD_OUT_SEEDS)[: args.seeds])
    if not args.tuning and set(seeds) & set(TUNING_SEEDS):
        raise SystemExit("a tuning seed is in the reported set")
    conditions = args.conditions or list(SYNTHETIC_CONDITIONS)
    args.out.mkdir(parents=True, exist_ok=True)
    # one log per set of conditions, so several processes can share --out; every log is read back
    log = args.out / f"fits-{'-'.join(conditions)}.jsonl"
    records = [r for f in sorted(args.out.glob("fits*.jsonl")) for r in _load(f)]
    stale = sorted({tuple(r.get("set", [])) for r in records} - {tuple(sorted(args.set))})
    if stale:  # a resumed sweep reuses the logged fits: they must come from the same preset values
        print(f"calibration: {args.out} holds fits made with --set {list(stale[0]) or 'none'}, not "
              f"{sorted(args.set) or 'none'}; use another --out (or the same --set values to resume)", file=sys.stderr)
        return 2
    done = {(r["model"], r["condition"], r["seed"]) for r in records}
    models = list(args.models) + ([] if args.no_jackknife else ["jackknife"])
    jk_seeds = set(seeds[: args.jackknife_seeds])
    jobs = [(m, c, s) for s in (seeds[::-1] if args.reverse else seeds) for c in conditions for m in models
            if (m, c, s) not in done and (m != "jackknife" or s in jk_seeds)]
    def finished_elsewhere(key) -> bool:  # another process on the same --out (e.g. --reverse) has logged it
        return any((r["model"], r["condition"], r["seed"]) == key for f in args.out.glob("fits*.jsonl")
                   for r in _load(f))

    tried = failed = 0
    for m, c, s in tqdm([] if args.skip_coverage else jobs, desc="coverage fits"):
        if finished_elsewhere((m, c, s)):
            continue
        tried += 1
        try:
            rec = run_fit(m, c, s, args.demos, overrides)
            rec["set"] = sorted(args.set)
        except Exception as exc:  # one failed fit is reported, not a lost sweep
            print(f"{m} {c} seed {s}: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
            failed += 1
            continue
        _append(log, rec)
    if tried and failed == tried:  # nothing to summarise: a broken install or option, not a model's result
        print(f"calibration: all {tried} fits failed (first error above); no summary written", file=sys.stderr)
        return 1
    records = [r for f in sorted(args.out.glob("fits*.jsonl")) for r in _load(f)]  # ours and any other process's
    unique = {}
    for r in records:  # two processes may have fitted the same task; same seed, same result: keep one
        unique.setdefault((r["model"], r["condition"], r["seed"]), r)
    records = [r for r in unique.values() if r["seed"] in seeds and r["condition"] in conditions]
    summary = summarise(records, models, conditions, jk_seeds)

    sbc_log = args.out / "sbc.jsonl"
    sbc_recs = _load(sbc_log)
    sbc = {}
    for m, fn, size in SBC:
        if m.split("|")[0] not in args.models or args.sbc <= 0:
            continue
        have = {r["rep"] for r in sbc_recs if r["model"] == m}
        reps = range(args.sbc_first, args.sbc_first + args.sbc)
        for rep in tqdm([r for r in reps if r not in have], desc=f"SBC {m}"):
            rec = {"model": m, "rep": rep, "rank": float(fn(rep, size, args.sbc_draws))}
            _append(sbc_log, rec)
            sbc_recs.append(rec)
        ranks = np.array([r["rank"] for r in sbc_recs if r["model"] == m and r["rep"] in reps])
        sbc[m] = rank_test(ranks)

    which = "TUNING seeds (not for reporting)" if args.tuning else "held-out seeds"
    print(f"calibration: synthetic task, {args.demos} demos, {which} {seeds[0]}..{seeds[-1]} "
          f"({len(seeds)}; tuning seeds {TUNING_SEEDS[0]}..{TUNING_SEEDS[-1]}), tol +-{TOL}")
    head = (f"{'model':<12} {'condition':<14} {'n':>4} " + " ".join(f"cov{int(100 * q):>2}" for q in LEVELS)
            + f" {'w90':>5} {'bias':>6} {'|err|':>5} {'F1':>5} {'F1 p10':>6} {'c90|m':>6} {'att90':>6} {'pit90':>6}")
    print(head)
    fmt = lambda v, w, p: f"{v:>{w}.{p}f}" if v is not None and np.isfinite(v) else f"{'-':>{w}}"  # noqa: E731
    for (m, cond), e in summary.items():
        print(f"{m:<12} {cond:<14} {e['n_true']:>4} " + " ".join(fmt(e[f'coverage{q}'], 5, 2) for q in LEVELS)
              + f" {fmt(e['width0.9'], 5, 2)} {fmt(e['median_error'], 6, 2)} {fmt(e['abs_median_error'], 5, 2)}"
              + f" {fmt(e.get('f1_mean'), 5, 2)} {fmt(e.get('f1_worst_decile'), 6, 2)}"
              + f" {fmt(e.get('coverage_matched0.9'), 6, 3)} {fmt(e.get('attained0.9'), 6, 3)}"
              + f" {fmt(e.get('coverage_pit0.9'), 6, 3)}")
    for m, (counts, p) in sbc.items():
        print(f"SBC {m}: {int(counts.sum())} replicates, rank histogram {counts.tolist()}, chi-square p = {p:.3f}")
    (args.out / "summary.json").write_text(json.dumps(
        {"coverage": {f"{m}|{c}": e for (m, c), e in summary.items()},
         "sbc": {m: {"counts": c.tolist(), "p": p} for m, (c, p) in sbc.items()}}, indent=1))
    plot(summary, models, sbc, args.out / "calibration.png")
    print(f"wrote {args.out / 'calibration.png'} and {args.out / 'summary.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
