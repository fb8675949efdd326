"""Activity regimes: a Bayesian semi-Markov chain over context statistics, inference exact in the regimes.

The paper's regimes are local linear dynamics; on real recordings an activity repeats a fast motion, and a model of
single steps cuts every repetition into phases. This model makes a regime a *sustained activity*:

1. **Context statistics** (:mod:`~tscdl_bayes.changepoints.activity.context`): per state dimension, the moving
   mean, log sd and log mean |step| over a centred window of ``width`` frames — by default the posterior median
   width under the evidence of the frames themselves given each width's segmentation
   (:mod:`tscdl_bayes.inference.timescale`) — standardised and reduced to their principal axes (``variance`` kept).
2. **Regimes** k = 1..K with Gaussian emissions y(t) ~ N(mu_k, Lambda_k^-1) (full covariance), Normal-Wishart priors.
3. **A semi-Markov chain** with a minimum duration (``min_duration``, default twice the context width: a window that
   straddles two activities mixes them for one width, and must not become a regime of its own) and a geometric
   tail, by state expansion (:mod:`tscdl_bayes.inference.hsmm`): a_k ~ Beta(stay_a, stay_b) the tail's stay
   probability, B[k, .] ~ Dir(exit_conc) the next regime, pi ~ Dir(init_conc) the first.
4. **Tempering.** Neighbouring context windows overlap by width - 1 frames, so each frame's evidence enters about
   ``width`` times; the likelihood is raised to the power 1 / width (``power = 0``: that value) in the fit, in the
   model choice and in every posterior draw alike.

Inference: mean-field variational Bayes, q(z) q(theta), where q(z) is the *exact* posterior of the expanded chain
given the expected log parameters (forward-backward) and q(theta) is conjugate (Bishop 2006, 10.2; Beal 2003 for
HMMs). K is chosen by the evidence lower bound over ``min_regimes..max_regimes``, each started from k-means on the
statistics (``restarts`` seeds). Posterior: S joint draws — theta_s, then one regime path z_s ~ p(z | y, theta_s) by
forward filtering backward sampling — and per-frame P(regime changes after t) averaged exactly over the draws (the
same draws :meth:`global_draws` exports, for the same seed). theta_s comes from one of two samplers (``sampler``):

- ``"vb"`` (default): theta_s ~ q(theta), independent draws. Mean-field q(theta) ignores how theta and z depend
  on each other, and is too sure of a fit that absorbs a short regime into its neighbour (the SBC of
  ``benchmarks/calibration.py`` fails with overlapping regimes: p < 0.001).
- ``"gibbs"``: a blocked Gibbs chain on the fitted statistics, started from a draw of q(theta) and alternating
  z ~ p(z | y, theta) (exact FFBS on the expanded chain, all demos) with theta ~ p(theta | z, y) (conjugate: the
  Normal-Wishart posterior of the frames each regime holds, with the same tempering power; Beta(stay_a + tail
  stays, stay_b + changes out); Dir(exit_conc + changes k -> j); Dir(init_conc / K + first regimes);
  :mod:`~tscdl_bayes.changepoints.activity.hsmm_gibbs`), ``gibbs_burn`` sweeps discarded, then every
  ``gibbs_thin``-th kept. It targets the exact posterior over (theta, z) for the chosen K, and passes the same SBC
  (p = 0.13 and 0.23 on two sets of 200, 0.33 over all 400), at about ``gibbs_burn + S gibbs_thin``
  forward-backward passes over the fitted demos.

Frame convention: regime z(t) belongs to frame t (frames 0..T-1), so a change between t and t+1 has transition state
x(t), the last frame before the regime changes (paper Section III-A).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.special import digamma

from tscdl_bayes.changepoints.activity.context import ContextStatistics
from tscdl_bayes.changepoints.activity.hsmm_gibbs import gibbs_globals
from tscdl_bayes.changepoints.activity.segments import context_scale
from tscdl_bayes.changepoints.base import ChangepointModel, RegimePosterior
from tscdl_bayes.inference.conjugate import (
    NormalWishart, beta_kl, dirichlet_kl, nw_expected_loglik, nw_kl, nw_posterior, nw_sample,
)
from tscdl_bayes.inference.hsmm import hsmm_sample, hsmm_smoother
from tscdl_bayes.params import Choice, Float, Int
from tscdl_bayes.states import StateSpace

__all__ = ["ActivityHSMM"]


def _off_diagonal(M: np.ndarray) -> np.ndarray:
    """(..., K, K) -> (..., K, K-1): each row without its diagonal entry."""
    K = M.shape[-1]
    mask = ~np.eye(K, dtype=bool)
    return M[..., mask].reshape(M.shape[:-2] + (K, K - 1))


def _with_diagonal(M: np.ndarray, fill: float) -> np.ndarray:
    """(..., K, K-1) -> (..., K, K) with ``fill`` on the diagonal."""
    K = M.shape[-2]
    out = np.full(M.shape[:-2] + (K, K), fill, dtype=float)
    out[..., ~np.eye(K, dtype=bool)] = M.reshape(M.shape[:-2] + (K * (K - 1),))
    return out


class ActivityHSMM(ContextStatistics, ChangepointModel):
    """Bayesian semi-Markov regimes over context statistics (module docstring).

    Parameters
    ----------
    context : width of the context window in frames (0: the posterior median width under the frames' evidence,
        :mod:`~tscdl_bayes.inference.timescale`; the choice and its posterior in ``diagnostics_["context_scale"]``)
    min_duration : shortest regime in frames (0: twice the context width)
    variance : fraction of the statistics' variance kept on principal axes
    min_regimes, max_regimes : the range of K searched by the evidence bound
    prior_scale : prior sd of the statistics within a regime (standardised units)
    prior_dof : Wishart degrees of freedom beyond the dimension
    stay_a, stay_b : Beta prior of the tail's stay probability
    exit_conc, init_conc : Dirichlet concentrations of the next and first regimes
    power : likelihood power (0: 1 / context width; 1: untempered)
    max_iter, tol : variational iterations per fit and the relative bound change that stops them
    restarts : k-means starts per K
    sampler : where the posterior's global draws come from: ``"vb"`` (q(theta)) or ``"gibbs"`` (a blocked Gibbs
        chain started from q(theta); module docstring)
    gibbs_burn, gibbs_thin : sweeps of the Gibbs chain discarded, and kept one in how many
    frame_shrinkage : added to the diagonal of each regime's single-frame covariance (standardised units)
    frame_power : power of the single-frame likelihood that places each change on its frame (0: 1 / the frames'
        integrated autocorrelation time, :func:`~tscdl_bayes.changepoints.activity.context.correlation_time`)
    random_state : seed of the fit
    """

    name = "activity-hsmm"
    #: a regime mean's prior precision in units of the regime's own (mu_k ~ N(0, (0.01 Lambda_k)^-1): vague, ten
    #: within-regime sds)
    _MEAN_PRECISION = 0.01

    def _choose_scale(self, space: StateSpace):
        # probed at this model's own minimum: twice the context width (min_duration = 0)
        return context_scale(space.states, variance=self.variance, min_duration=int(self.min_duration), min_widths=2.0)

    param_specs = {
        "min_regimes": Int(lo=2), "max_regimes": Int(lo=2, hi=50), "prior_scale": Float(gt=0),
        "prior_dof": Float(gt=0), "stay_a": Float(gt=0), "stay_b": Float(gt=0), "exit_conc": Float(gt=0),
        "init_conc": Float(gt=0), "max_iter": Int(lo=1), "tol": Float(gt=0), "restarts": Int(lo=1),
        "sampler": Choice("vb", "gibbs"), "gibbs_burn": Int(lo=0), "gibbs_thin": Int(lo=1),
    }

    def __init__(
        self,
        *,
        context: int = 0,
        min_duration: int = 0,
        variance: float = 0.99,
        min_regimes: int = 2,
        max_regimes: int = 8,
        prior_scale: float = 0.5,
        prior_dof: float = 2.0,
        stay_a: float = 1.0,
        stay_b: float = 1.0,
        exit_conc: float = 1.0,
        init_conc: float = 1.0,
        power: float = 0.0,
        max_iter: int = 40,
        tol: float = 1e-5,
        restarts: int = 1,
        sampler: str = "vb",
        gibbs_burn: int = 50,
        gibbs_thin: int = 2,
        frame_shrinkage: float = 0.05,
        frame_power: float = 0.0,
        progress: bool | None = None,
        random_state: int | None = 0,
    ):
        self.context = context
        self.min_duration = min_duration
        self.variance = variance
        self.min_regimes = min_regimes
        self.max_regimes = max_regimes
        self.prior_scale = prior_scale
        self.prior_dof = prior_dof
        self.stay_a = stay_a
        self.stay_b = stay_b
        self.exit_conc = exit_conc
        self.init_conc = init_conc
        self.power = power
        self.max_iter = max_iter
        self.tol = tol
        self.restarts = restarts
        self.sampler = sampler
        self.gibbs_burn = gibbs_burn
        self.gibbs_thin = gibbs_thin
        self.frame_shrinkage = frame_shrinkage
        self.frame_power = frame_power
        self.progress = progress
        self.random_state = random_state

    # -- the variational fit ------------------------------------------------------------------------------------------
    def _prior(self, K: int, p: int) -> NormalWishart:
        nu = p + self.prior_dof
        W = np.eye(p) / (nu * self.prior_scale**2)  # E[Lambda] = nu W = I / prior_scale^2
        return NormalWishart(np.zeros((K, p)), np.full(K, self._MEAN_PRECISION), np.repeat(W[None], K, 0),
                             np.full(K, nu))

    def _expected_chain(self, q):
        qa, qb, qB, qpi = q["stay"][0], q["stay"][1], q["exit"], q["init"]
        ea = digamma(qa) - digamma(qa + qb)
        e1a = digamma(qb) - digamma(qa + qb)
        eB = _with_diagonal(digamma(qB) - digamma(qB.sum(-1, keepdims=True)), -np.inf)
        epi = digamma(qpi) - digamma(qpi.sum())
        return epi, ea, e1a, eB

    def _fit_k(self, Y: list[np.ndarray], K: int, seed: int):
        from sklearn.cluster import KMeans

        X = np.concatenate(Y)
        n, p = X.shape
        lengths = np.array([len(y) for y in Y])
        B, T, D = len(Y), int(lengths.max()), self.duration_
        prior = self._prior(K, p)
        labels = KMeans(K, n_init=3, random_state=seed).fit_predict(X)
        R = np.eye(K)[labels]
        tau = self.power_
        q = {"stay": (np.full(K, self.stay_a + 50.0), np.full(K, self.stay_b + 1.0)),
             "exit": np.full((K, K - 1), self.exit_conc), "init": np.full(K, self.init_conc / K)}
        bound, history, converged = -np.inf, [], False
        offsets = np.concatenate([[0], np.cumsum(lengths)])
        for _ in range(int(self.max_iter)):
            nw = nw_posterior(prior, X, R, tau)
            ll = tau * nw_expected_loglik(nw, X)
            pad = np.zeros((B, T, K))
            for i in range(B):
                pad[i, : lengths[i]] = ll[offsets[i]:offsets[i + 1]]
            epi, ea, e1a, eB = self._expected_chain(q)
            post = hsmm_smoother(np.broadcast_to(epi, (B, K)), np.broadcast_to(ea, (B, K)),
                                 np.broadcast_to(e1a, (B, K)), np.broadcast_to(eB, (B, K, K)), pad, lengths, D)
            kl = (nw_kl(nw, prior).sum() + beta_kl(*q["stay"], self.stay_a, self.stay_b).sum()
                  + dirichlet_kl(q["exit"], np.full((K, K - 1), self.exit_conc)).sum()
                  + dirichlet_kl(q["init"], np.full(K, self.init_conc / K)))
            new = float(post.log_marginal.sum() - kl)
            history.append(new)
            R = np.concatenate([post.occupancy[i, : lengths[i]] for i in range(B)])
            q = {"stay": (self.stay_a + post.stays.sum(0), self.stay_b + post.exits.sum((0, 2))),
                 "exit": self.exit_conc + _off_diagonal(post.exits.sum(0)),
                 "init": self.init_conc / K + post.first.sum(0)}
            if np.isfinite(bound) and abs(new - bound) <= self.tol * abs(bound):
                converged = True
                bound = new
                break
            bound = new
        q["nw"] = nw_posterior(prior, X, R, tau)
        q["R"] = R
        return bound, q, history, converged

    def fit(self, space: StateSpace) -> "ActivityHSMM":
        from tscdl_bayes.errors import InputError

        if not (2 <= self.min_regimes <= self.max_regimes):
            raise InputError("changepoints.min_regimes", f"min_regimes {self.min_regimes} and max_regimes "
                             f"{self.max_regimes} must satisfy 2 <= min <= max", "e.g. min_regimes = 2, max_regimes = 8")
        start = time.perf_counter()
        self.dim_ = space.dim
        Y = self._fit_statistics(space)
        # a context window that straddles two activities mixes them for about one width; a regime must outlast
        # that, or the mixed windows become a "transition regime" of their own
        short = self._set_duration(space, Y, self.min_duration if self.min_duration > 0 else 2 * int(self.width_))
        self.power_ = 1.0 / self.width_ if self.power <= 0 else float(self.power)
        rng = np.random.default_rng(self.random_state)
        fits, bounds = {}, {}
        for K in range(int(self.min_regimes), int(self.max_regimes) + 1):
            best = None
            for _ in range(max(1, int(self.restarts))):
                out = self._fit_k(Y, K, int(rng.integers(2**31)))
                if best is None or out[0] > best[0]:
                    best = out
            fits[K], bounds[K] = best, best[0]
        K = max(bounds, key=bounds.get)
        bound, self.q_, history, converged = fits[K]
        self.n_regimes_ = K
        self.stats_ = Y  # the fitted statistics: the Gibbs sampler's data
        self._gibbs_cache: dict = {}
        self._fit_frames(space, self.q_.pop("R"))
        self.diagnostics_ = {
            "inference": "vb",
            "sampler": self.sampler,
            "context_width": int(self.width_),
            "context_scale": self.scale_,
            "min_duration": int(self.duration_),
            "power": float(self.power_),
            "frame_power": float(self.frame_power_),
            "statistics_dims": int(self.axes_.shape[1]),
            "elbo_by_k": {int(k): float(v) for k, v in bounds.items()},
            "n_regimes": int(K),
            "elbo": [history],
            "final_elbo": [float(bound)],
            "converged": bool(converged),
            "steps": len(history),
            "seconds": time.perf_counter() - start,
        }
        if short:
            self.diagnostics_["warning"] = short
        return self

    def _fit_frames(self, space: StateSpace, R: np.ndarray) -> None:
        """Per-regime Gaussians of the single frames x(t), weighted by the regime posterior: they place each change
        on its frame (the statistics only place it to within the context window)."""
        X = np.concatenate(space.states)
        d = X.shape[1]
        Nk = R.sum(0) + 1e-9
        mean = (R.T @ X) / Nk[:, None]
        diff = X[None] - mean[:, None]
        cov = np.einsum("kn,kni,knj->kij", R.T, diff, diff) / Nk[:, None, None]
        cov = cov + self.frame_shrinkage * np.eye(d)[None]
        self.frame_mean_ = mean
        self.frame_prec_ = np.linalg.inv(cov)
        self.frame_logdet_ = np.linalg.slogdet(self.frame_prec_)[1]

    def _frame_loglik(self, x: np.ndarray) -> np.ndarray:
        diff = x[:, None, :] - self.frame_mean_[None]
        maha = np.einsum("nki,kij,nkj->nk", diff, self.frame_prec_, diff)
        return self.frame_power_ * (0.5 * self.frame_logdet_[None] - 0.5 * maha)

    # -- the globals --------------------------------------------------------------------------------------------------
    def _check_fitted(self):
        if not hasattr(self, "q_"):
            raise RuntimeError("ActivityHSMM is not fitted: call fit(space) first")

    def _draw_globals(self, n_draws: int, seed) -> list[dict[str, np.ndarray]]:
        """Joint draws of theta, from q(theta) or the Gibbs chain (``sampler``). With ``"vb"`` draw s uses its own
        stream SeedSequence([seed, s]); with ``"gibbs"`` the chain's stream is SeedSequence([seed, 2]) and draw s is
        its (burn + 1 + s thin)-th sweep. Either way the same s is the same draw here and in :meth:`global_draws`,
        whatever ``n_draws``."""
        self._check_fitted()
        if self.sampler == "gibbs":
            return gibbs_globals(self, int(n_draws), seed)
        return [self._q_draw(np.random.default_rng(np.random.SeedSequence([0 if seed is None else int(seed), s])))
                for s in range(int(n_draws))]

    def _q_draw(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        q = self.q_
        mu, lam = nw_sample(q["nw"], rng)
        a = rng.beta(*q["stay"])
        Bm = np.stack([rng.dirichlet(row) for row in q["exit"]])
        pi = rng.dirichlet(q["init"])
        return {"mu": mu, "lam": lam, "stay": a, "exit": Bm, "init": pi}

    def global_draws(self, n_draws: int = 100, seed: int | None = 0) -> dict[str, tuple[np.ndarray, tuple[str, ...]]]:
        """For the ArviZ export: regime means of the statistics, tail stay probability, expected dwell in frames
        (min_duration + a / (1 - a)), next-regime probabilities and first-regime weights, per draw."""
        g = self._draw_globals(n_draws, seed)
        stay = np.stack([d["stay"] for d in g])
        return {
            "regime_mean": (np.stack([d["mu"] for d in g]), ("regime", "statistic")),
            "stay": (stay, ("regime",)),
            "dwell_time": (self.duration_ + stay / np.maximum(1 - stay, 1e-12), ("regime",)),
            "next_regime": (np.stack([_with_diagonal(d["exit"], 0.0) for d in g]), ("regime", "regime_to")),
            "first_regime": (np.stack([d["init"] for d in g]), ("regime",)),
        }

    # -- the posterior over regime paths ------------------------------------------------------------------------------
    def _loglik(self, mu, lam, Y: np.ndarray) -> np.ndarray:
        """tempered log N(y_t | mu_k, lam_k^-1): (n, K)."""
        p = Y.shape[1]
        _, logdet = np.linalg.slogdet(lam)
        diff = Y[:, None, :] - mu[None]
        maha = np.einsum("nki,kij,nkj->nk", diff, lam, diff)
        return self.power_ * (0.5 * logdet[None] - 0.5 * p * np.log(2 * np.pi) - 0.5 * maha)

    def _chain_inputs(self, Y: list[np.ndarray], draws: list[dict]):
        """The semi-Markov recursion's inputs (:mod:`~tscdl_bayes.inference.hsmm`) for every demo under every draw,
        batched draw-major (n B, ...): log pi, log a, log (1 - a), log B, the tempered log-likelihoods and the
        lengths."""
        lengths = np.array([len(y) for y in Y])
        n, Bn, T, K = len(draws), len(Y), int(lengths.max()), self.n_regimes_
        ll = np.zeros((n, Bn, T, K))
        for j, g in enumerate(draws):
            for i, y in enumerate(Y):
                ll[j, i, : lengths[i]] = self._loglik(g["mu"], g["lam"], y)
        per_demo = lambda key, f: np.stack([f(g[key]) for g in draws])[:, None].repeat(Bn, 1)  # noqa: E731
        with np.errstate(divide="ignore"):
            lp = per_demo("init", np.log).reshape(n * Bn, K)
            la = per_demo("stay", np.log).reshape(n * Bn, K)
            l1 = per_demo("stay", lambda a: np.log1p(-a)).reshape(n * Bn, K)
            lB = per_demo("exit", lambda e: np.log(_with_diagonal(e, 0.0))).reshape(n * Bn, K, K)
        return lp, la, l1, lB, ll.reshape(n * Bn, T, K), np.tile(lengths, n)

    def _regime_paths(self, Y: list[np.ndarray], draws: list[dict], sample_rng: np.random.Generator):
        """For the statistics ``Y`` of each demo and joint draws theta_s of the globals: the regime occupancy averaged
        over the draws (B, T, K; the exact smoother per draw) and one path z_s ~ p(z | y, theta_s) per draw (S, B,
        T; forward filtering, backward sampling), both at the statistics' resolution, before ``_refine``."""
        lengths = np.array([len(y) for y in Y])
        Bn, T, K, D = len(Y), int(lengths.max()), self.n_regimes_, self.duration_
        S = len(draws)
        chunk = max(1, int(2e7 // max(1, Bn * T * K * D)))
        occupancy = np.zeros((Bn, T, K))
        paths = np.zeros((S, Bn, T), dtype=np.int64)
        for lo in range(0, S, chunk):
            part = draws[lo : lo + chunk]
            n = len(part)
            args = self._chain_inputs(Y, part)
            post = hsmm_smoother(*args, D)
            occupancy += post.occupancy.reshape(n, Bn, T, K).sum(0)
            paths[lo : lo + n] = hsmm_sample(*args, D, sample_rng).reshape(n, Bn, T)
        return occupancy / S, paths

    def posterior(self, space: StateSpace, n_draws: int = 1, seed: int | None = 0) -> RegimePosterior:
        self._check_fitted()
        if space.dim != self.dim_:
            raise ValueError(f"the model was fitted on {self.dim_}-d states, these are {space.dim}-d")
        Y = self._statistics(space)
        lengths = np.array([len(y) for y in Y])
        Bn, T, K = len(Y), int(lengths.max()), self.n_regimes_
        S = max(1, int(n_draws))
        draws = self._draw_globals(S, seed)
        sample_rng = np.random.default_rng(np.random.SeedSequence([0 if seed is None else int(seed), S, 1]))
        occupancy, paths = self._regime_paths(Y, draws, sample_rng)
        # each change placed on its frame by the single-frame regimes (``_refine``)
        entry = np.zeros((Bn, T))
        for i, y in enumerate(Y):
            n = lengths[i]
            lf = self._frame_loglik(space.states[i])
            cum = np.concatenate([np.zeros((1, K)), np.cumsum(lf, axis=0)])
            for s_ in range(S):
                paths[s_, i, :n] = self._refine(paths[s_, i, :n], cum, sample_rng, entry[i])
        entry /= S
        frames, out_paths, p_trans, map_path, marginals = [], [], [], [], []
        for i, n in enumerate(lengths):
            frames.append(np.arange(n))
            out_paths.append(paths[:, i, :n])
            p_trans.append(np.clip(entry[i, : n - 1], 0.0, 1.0))
            map_path.append(occupancy[i, :n].argmax(1))
            marginals.append(occupancy[i, :n])
        return RegimePosterior(frames=frames, paths=out_paths, p_transition=p_trans, map_path=map_path, n_regimes=K,
                               marginals=marginals, diagnostics={"model": self.name, "n_draws": S},
                               transition_states=[self._around(y) for y in Y])
