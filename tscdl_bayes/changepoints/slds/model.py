"""A switching linear dynamical system: a latent state with switching linear dynamics, seen through sensor noise.

Paper Section III-A models a demonstration as a switched linear system; its synthetic task (V-C.1) adds sensor noise
to the recorded states. This model keeps both apart::

    beta, pi0, P_k, A_k, b_k, sd_k [, W_k]      exactly as the AR-HMM (:mod:`tscdl_bayes.changepoints.arhmm`):
                                                 sticky weak-limit HDP-HMM, A_k ~ N(I, a_scale^2), ...
    r ~ LogNormal(log obs_noise_scale, obs_noise_spread)   per observed dimension (R = diag(r^2 + floor^2))

    z_0 ~ Cat(pi0 P),  z_{t+1} ~ Cat(P_{z_t})
    s(0) ~ N(0, s0_scale^2 I)                    states are standardised
    s(t+1) = A_{z_t} s(t) + b_{z_t} + w_t,  w_t ~ N(0, Q_{z_t}),  Q_k = diag(sd_k^2 + floor^2) [+ W_k W_k']
    y(t) = s(t) + v_t,                      v_t ~ N(0, R)        (C = I: the latent and the recorded dimensions agree)
    y(t) = C s(t) + d + v_t                 with ``latent_dim`` = m < n: C (n x m), d ~ N(0, emission_scale^2)

With ``rest`` = c > 0 (the preset's c = 1) the last regime is a pause: A = I, b = 0 (its process noise learned),
every other row P_k ~ Dir(alpha beta + kappa e_k + c e_rest), and the pause's own row Dir(alpha beta + c e_rest).
A stop between two motions (the synthetic task's dwell on a target, a grasp) is then a short visit to the pause,
not a motion that starts one frame early: without it, under sensor noise the stop's frame goes to the next motion
in nearly every draw (the likelihood prefers that by up to 12 nats on the synthetic task) and the intervals miss
the labelled frame; with it the draws share out between the two readings.

The regimes and the latent path are summed out by a moment-matching switching Kalman filter
(:mod:`tscdl_bayes.changepoints.slds.inference`): GPB2 (K^2 Kalman updates per step) or IMM (K per step,
``filter="imm"``), a few hundredths of a nat from the exact marginal likelihood on small problems and exact as
R -> 0, where the model *is* the AR-HMM. The globals are fitted by SVI with the AR-HMM's mean-field guide, its
initialisation (k-means, least squares, sticky hard EM, merges) and restarts, plus a LogNormal factor for r; the
sensor noise is started from the second differences of the data and the process noise from the AR-HMM's residuals
less the sensor noise they contain. NUTS (``inference="nuts"``) stays available for small problems.

Regime posteriors: per draw of the globals, the GPB2 filter's pairwise evidence table turns the regime chain into an
ordinary HMM (``pairwise_chain``; Kim's 1994 smoother), whose forward-backward gives P(transition) and marginals,
FFBS the path draws and Viterbi the MAP path: the same :class:`RegimePosterior`, with the AR-HMM's frame convention
(step j, x(j) -> x(j+1), is attributed to frame j+1), so the transition-state stage, intervals, ``posterior.nc`` and
``tscdl segment`` need nothing new.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pyro
import pyro.distributions as dist
import torch

from tscdl_bayes.changepoints.arhmm import ARHMM, Steps, _safe_log, first_step_logits
from tscdl_bayes.changepoints.base import RegimePosterior
from tscdl_bayes.changepoints.slds.inference import gpb2_filter, imm_filter, pairwise_chain
from tscdl_bayes.inference.hmm import hmm_sample_paths, hmm_smoother, hmm_viterbi
from tscdl_bayes.inference.stickbreaking import stick_breaking_weights as stick_breaking
from tscdl_bayes.errors import OptionError
from tscdl_bayes.params import Choice, Float, Int, inherit_keywords
from tscdl_bayes.states import StateSpace

__all__ = ["SLDS", "frames_of"]

_FILTERS = ("gpb2", "imm")


def frames_of(x_prev: torch.Tensor, x_next: torch.Tensor, mask: torch.Tensor):
    """The padded frames y(0..T-1) (D, Tm+1, d) and their mask from the AR-HMM's step tensors (``Steps``)."""
    y = torch.cat([x_prev[:, :1], x_next], dim=1)
    frame_mask = torch.cat([torch.ones_like(mask[:, :1]), mask], dim=1)
    return y, frame_mask


class SLDS(ARHMM):
    """Switching linear dynamical system with a latent state (module docstring) behind the change-point contract.

    Parameters: those of :class:`~tscdl_bayes.changepoints.arhmm.ARHMM` (the regime prior, the dynamics prior, the
    SVI schedule and initialisation, NUTS), with their defaults there, less the AR-HMM-only ``_ARHMM_ONLY``; here
    ``noise_scale``/``noise_spread``/``noise`` describe the *process* noise Q_k and ``dtype`` defaults to float64. Plus

    obs_noise_scale, obs_noise_spread : LogNormal prior of the per-dimension sensor-noise sd r (median, log-sd)
    obs_noise_floor : sd added in quadrature to r
    s0_scale : prior sd of the first latent state (states are standardised)
    latent_dim : m, the latent dimension; 0 (default) means m = the observed dimension and C = I, d = 0. Otherwise
        y(t) = C s(t) + d + v with C (n x m) and d learned (prior N(0, emission_scale^2) element-wise, started from
        PCA of the states), so wide states (K+Z) get a small latent space
    filter : the SVI's marginal likelihood: ``"imm"`` (K Kalman updates per step, on time blocks) or ``"gpb2"``
        (K^2 per step, whole sequences; closer to exact, several times slower); regime posteriors always use GPB2
    svi_block, svi_burn_in : with ``filter="imm"``, the SVI sees every demo as blocks of ``svi_block`` frames, each
        filtered from ``svi_burn_in`` frames before it (which condition, and are counted in the block before), all
        blocks at once: the Python loop is ``svi_block + svi_burn_in`` steps long whatever the demo length, so a step
        costs time linear in the frames. Each block's first regime is drawn from beta (the regimes' base weights),
        a demo's first block from pi0 P. 0: whole sequences
    rest : the AR-HMM's pause regime (the last regime: A = I, b = 0, its *process* noise learned), here on the latent
        state. A stop between two motions (a dwell on a target, a grasp) then costs two switches of a cheap kind
        instead of being read as the next motion starting early. 0 (default): no pause regime

    Fitted attributes: as the AR-HMM's; ``params_`` also holds ``r_loc``/``r_scale`` (log sensor-noise sd).
    """

    name = "slds"

    param_specs = {  # the AR-HMM's, plus the sensor noise, the emission and the SVI filter
        "obs_noise_scale": Float(gt=0), "obs_noise_spread": Float(gt=0), "obs_noise_floor": Float(ge=0),
        "s0_scale": Float(gt=0), "latent_dim": Int(lo=0), "emission_scale": Float(gt=0),
        "filter": Choice("imm", "gpb2"), "svi_block": Int(lo=1), "svi_burn_in": Int(lo=0),
    }

    #: the AR-HMM keywords the SLDS does not take: its Kalman filters need Gaussian steps, a fixed stickiness and one
    #: dynamic per regime
    _ARHMM_ONLY = ("kappa_spread", "emission_df", "substates", "sub_alpha", "sub_kappa", "init_regime_dwell")

    @inherit_keywords(ARHMM, drop=_ARHMM_ONLY)
    def __init__(
        self,
        *,
        obs_noise_scale: float = 0.1,
        obs_noise_spread: float = 1.5,
        obs_noise_floor: float = 1e-3,
        s0_scale: float = 1.0,
        latent_dim: int = 0,
        emission_scale: float = 1.0,
        filter: str = "imm",
        svi_block: int = 10,
        svi_burn_in: int = 4,
        dtype: str = "float64",
        **arhmm,
    ):
        super().__init__(dtype=dtype, **arhmm)
        self.obs_noise_scale = obs_noise_scale
        self.obs_noise_spread = obs_noise_spread
        self.obs_noise_floor = obs_noise_floor
        self.s0_scale = s0_scale
        self.latent_dim = latent_dim
        self.emission_scale = emission_scale
        self.filter = filter
        self.svi_block = svi_block
        self.svi_burn_in = svi_burn_in

    # -- the model --------------------------------------------------------------------------------------------------
    def _noise_cov(self, sd, W):
        Q = torch.diag_embed(sd**2 + self.noise_floor**2)
        if W is not None:
            Q = Q + W @ W.transpose(-1, -2)
        return Q

    def _run_filter(self, which: str, y, frame_mask, pi0, P, A, b, sd, W, r, C=None, dvec=None):
        if which not in _FILTERS:
            raise OptionError("filter", which, f"one of {', '.join(_FILTERS)}", type(self).__name__)
        m = A.shape[-1]
        kw = dict(
            R=r**2 + self.obs_noise_floor**2,
            s0_mean=torch.zeros(m, dtype=A.dtype),
            s0_cov=self.s0_scale**2 * torch.eye(m, dtype=A.dtype),
        )
        run = gpb2_filter if which == "gpb2" else imm_filter
        return run(y, frame_mask, first_step_logits(pi0, P), _safe_log(P), A, b, self._noise_cov(sd, W), C=C, d=dvec,
                   **kw)

    _rest_takes_stops = False  # the pause starts unused, its process noise at the prior's centre

    def _rest_sd(self, init) -> float:
        """The pause's starting process-noise sd: the prior's centre (the sensor noise is apart here)."""
        return self.noise_scale

    def _latent(self, n: int) -> int:
        """m, the latent dimension, for n observed dimensions."""
        m = int(self.latent_dim or n)
        if m < 1 or m > n:
            raise OptionError("latent_dim", self.latent_dim, f"0 (the states' dimension) or 1..{n}", type(self).__name__)
        return m

    def _model(self, x_prev: torch.Tensor, x_next: torch.Tensor, mask: torch.Tensor):
        K, rank = self.n_regimes, self._rank
        n = x_prev.shape[-1]
        d = self._latent(n)  # the latent dimension m
        dt = x_prev.dtype
        with pyro.plate("sticks", K - 1):
            v = pyro.sample("v", dist.Beta(torch.ones((), dtype=dt), torch.tensor(float(self.gamma), dtype=dt)))
        base = (self.alpha * stick_breaking(v)).clamp_min(1e-4)
        pi0 = pyro.sample("pi0", dist.Dirichlet(base))
        with pyro.plate("regimes", K):
            P = pyro.sample("P", dist.Dirichlet(base + torch.as_tensor(self._stickiness(K), dtype=dt)))
            A = pyro.sample("A", dist.Normal(torch.eye(d, dtype=dt), self.a_scale).to_event(2))
            b = pyro.sample("b", dist.Normal(torch.zeros(d, dtype=dt), self.b_scale).to_event(1))
            loc = torch.full((d,), math.log(self.noise_scale), dtype=dt)
            sd = pyro.sample("sd", dist.LogNormal(loc, self.noise_spread).to_event(1))
            W = None
            if rank:
                W = pyro.sample("W", dist.Normal(torch.zeros(d, rank, dtype=dt), self.factor_scale).to_event(2))
        A, b = self._pin_rest(A, b)
        r_loc = torch.full((n,), math.log(self.obs_noise_scale), dtype=dt)
        r = pyro.sample("r_sd", dist.LogNormal(r_loc, self.obs_noise_spread).to_event(1))
        C = dvec = None
        if d < n:
            C = pyro.sample("C", dist.Normal(torch.zeros(n, d, dtype=dt), self.emission_scale).to_event(2))
            dvec = pyro.sample("d", dist.Normal(torch.zeros(n, dtype=dt), self.emission_scale).to_event(1))
        if self.filter == "imm" and self.svi_block > 0:
            yb, mb, start, count_from = self._blocks(x_prev, x_next, mask)
            first = first_step_logits(pi0, P)
            log_first = torch.where(start.unsqueeze(-1), first, _safe_log(stick_breaking(v)))
            f = imm_filter(yb, mb, log_first, _safe_log(P), A, b, self._noise_cov(sd, W), r**2 + self.obs_noise_floor**2,
                           C=C, d=dvec, s0_mean=torch.zeros(d, dtype=dt), s0_cov=self.s0_scale**2 * torch.eye(d, dtype=dt),
                           first_per_demo=True, count_from=count_from)
        else:
            y, frame_mask = frames_of(x_prev, x_next, mask)
            f = self._run_filter(self.filter, y, frame_mask, pi0, P, A, b, sd, W, r, C, dvec)
        pyro.factor("y", f.log_marginal.sum())

    def _blocks(self, x_prev: torch.Tensor, x_next: torch.Tensor, mask: torch.Tensor):
        """Every demo cut into blocks of ``svi_block`` counted frames, each with up to ``svi_burn_in`` frames before it.

        Returns (frames (B, L, d), mask (B, L), starts-a-demo (B,) bool, count_from (B,) long), L = block + burn-in.
        Cached during a fit (the SVI passes the same tensors every step).
        """
        key = (id(x_prev), x_prev.shape, int(self.svi_block), int(self.svi_burn_in))
        cached = self.__dict__.get("_block_cache")
        if cached is not None and cached[0] == key:
            return cached[1]
        y, frame_mask = frames_of(x_prev, x_next, mask)
        L, B = int(self.svi_block), max(0, int(self.svi_burn_in))
        n = frame_mask.sum(1).tolist()
        rows, masks, starts, counts = [], [], [], []
        for i, Ti in enumerate(n):
            for lo in range(0, int(Ti), L):
                first = max(0, lo - B)
                hi = min(int(Ti), lo + L)
                seg = y[i, first:hi]
                pad = L + B - len(seg)
                rows.append(torch.cat([seg, seg.new_zeros(pad, seg.shape[-1])]))
                masks.append(torch.arange(L + B) < len(seg))
                starts.append(lo == 0)
                counts.append(lo - first)
        out = (torch.stack(rows), torch.stack(masks), torch.tensor(starts), torch.tensor(counts))
        self._block_cache = (key, out)
        return out

    def fit(self, space: StateSpace) -> "SLDS":
        if self.filter not in _FILTERS:
            raise OptionError("filter", self.filter, f"one of {', '.join(_FILTERS)}", type(self).__name__)
        for name in ("kappa_spread", "emission_df"):  # the Kalman filters need Gaussian steps and a fixed prior here
            if getattr(self, name) > 0:
                raise OptionError(name, getattr(self, name), "0 for the slds (an arhmm option)", type(self).__name__)
        try:
            return super().fit(space)
        finally:
            self.__dict__.pop("_block_cache", None)  # data, not a fitted quantity

    def _guide(self, x_prev, x_next, mask):
        super()._guide(x_prev, x_next, mask)
        pyro.sample("r_sd", dist.LogNormal(self._loc("r"), pyro.param("r_scale")).to_event(1))
        if self._latent(x_prev.shape[-1]) < x_prev.shape[-1]:
            pyro.sample("C", dist.Normal(self._loc("C"), pyro.param("C_scale")).to_event(2))
            pyro.sample("d", dist.Normal(self._loc("d"), pyro.param("d_scale")).to_event(1))

    _WHITENED = ARHMM._WHITENED + ("r", "C", "d")
    _POSITIVE = ARHMM._POSITIVE + ("r_scale", "C_scale", "d_scale")

    # -- initialisation ---------------------------------------------------------------------------------------------
    #: the restarts' sensor-noise starts, as multiples of the second-difference bound (``_initial``)
    _R_START = (1.0, 0.3, 0.1)

    def _initial(self, space: StateSpace, seed: int, restart: int = 0):
        """The AR-HMM's initial regimes, plus a sensor-noise start ``init.r`` from the data's second differences.

        For a slowly varying latent path, y(t+1) - 2 y(t) + y(t-1) is dominated by the sensor noise, of variance
        6 r^2; a robust scale (median of squares / 0.455, the median of chi^2_1) keeps turns and jumps out. The
        second differences also hold the process noise (2 sd^2 of it), so this is an upper bound, far too high when
        the process noise is large (then the fit keeps r near its start and smooths short regimes away: the SBC's
        failing replicates, r 4-100x the truth). Restart k therefore starts r at ``_R_START[k % 3]`` times it
        (1, 0.3, 0.1; the process noise's start is the same), and the best ELBO is kept.
        """
        n, m = space.dim, self._latent(space.dim)
        sq = [np.diff(x, n=2, axis=0) ** 2 for x in space.states if len(x) >= 3]
        if sq:
            var2 = np.median(np.concatenate(sq), axis=0) / 0.455
            r = np.sqrt(np.maximum(var2 / 6.0, self.obs_noise_floor**2))
        else:
            r = np.full(n, self.obs_noise_scale)
        C = offset = None
        if m < n:  # PCA: s = U'(y - mu), y ~ U s + mu; the dimensions PCA drops are sensor noise to start with
            allx = np.concatenate(space.states)
            offset = allx.mean(0)
            _, _, Vt = np.linalg.svd(allx - offset, full_matrices=False)
            C = Vt[:m].T
            proj = [(x - offset) @ C for x in space.states]
            resid = np.concatenate([x - offset - p @ C.T for x, p in zip(space.states, proj)])
            r = np.sqrt(np.maximum(r**2, resid.var(0)))
            space = dataclasses.replace(space, states=proj, n_kin=m, n_vis=0, columns=[f"s{j + 1}" for j in range(m)],
                                        mean=np.zeros(m), scale=np.ones(m))
        init = super()._initial(space, seed, restart)  # with the pause regime: K - 1 motions, the pause unused
        init.r, init.C, init.offset = r, C, offset
        # the AR-HMM's residual sd holds the process noise plus about 2 r^2 of sensor noise
        r_lat = r if C is None else np.sqrt((C**2).T @ r**2)  # the sensor noise seen in latent coordinates
        init.sd = np.sqrt(np.maximum(init.sd**2 - 2.0 * r_lat[None, :] ** 2, (0.25 * init.sd) ** 2))
        init.r = np.maximum(r * self._R_START[restart % len(self._R_START)], self.obs_noise_floor)
        return init

    def _guide_init(self, init) -> dict[str, np.ndarray]:
        out = super()._guide_init(init)
        r = init.r
        if getattr(init, "C", None) is not None:
            out["C_loc"], out["C_scale"] = init.C, np.full(init.C.shape, 0.05)
            out["d_loc"], out["d_scale"] = init.offset, np.full(init.offset.shape, 0.05)
        n = max(1, sum(len(lab) for lab in init.labels))
        out["r_loc"] = np.log(np.maximum(r, self.obs_noise_floor))
        out["r_scale"] = np.full(r.shape, 1.0 / math.sqrt(2.0 * n + 1.0 / self.obs_noise_spread**2))
        return out

    # -- the globals ------------------------------------------------------------------------------------------------
    def _guide_sites(self):
        """The AR-HMM's guide sites, then the sensor-noise sd r (log-normal) and, with ``latent_dim``, the emission C
        and offset d (normal): draws, means and the NUTS start all read this one table."""
        return super()._guide_sites() + [("r_sd", "lognormal", ("r_loc", "r_scale")), ("C", "normal", ("C_loc", "C_scale")),
                                         ("d", "normal", ("d_loc", "d_scale"))]

    def _optional_sites(self):
        return ("W", "C", "d")

    def global_draws(self, n_draws: int = 100, seed: int | None = 0) -> dict[str, tuple[np.ndarray, tuple[str, ...]]]:
        """The AR-HMM's globals (``noise_sd`` is the process noise of the latent state) plus ``obs_noise_sd``
        (observed,), the sensor-noise sd r, and with ``latent_dim`` the emission C (observed, state) and offset d,
        from the same draws; ``state`` is then the latent dimension."""
        out = super().global_draws(n_draws, seed)
        g = self._draw_globals(n_draws, np.random.default_rng(seed))
        out["obs_noise_sd"] = (g["r_sd"].numpy(), ("observed",))
        if g.get("C") is not None:
            out["emission"] = (g["C"].numpy(), ("observed", "state"))
            out["emission_offset"] = (g["d"].numpy(), ("observed",))
        return out

    # -- the posterior over regime paths ----------------------------------------------------------------------------
    def _chain(self, g: dict, y, frame_mask):
        """The GPB2 regime chain of every draw in ``g`` as hmm.py inputs, and the filter's log marginals."""
        f = self._run_filter("gpb2", y, frame_mask, g["pi0"], g["P"], g["A"], g["b"], g["sd"], g.get("W"), g["r_sd"],
                             g.get("C"), g.get("d"))
        init, trans, ll = pairwise_chain(first_step_logits(g["pi0"], g["P"]), _safe_log(g["P"]), f.first, f.pairwise)
        if trans.shape[-3] == 0:  # one step per demo: no transition to carry
            trans = _safe_log(g["P"]).unsqueeze(-3).unsqueeze(-4)
        return init, trans, ll, f.log_marginal

    def posterior(self, space: StateSpace, n_draws: int = 1, seed: int | None = 0) -> RegimePosterior:
        """Regime posterior of these demos' states (the fitted ones or new ones), averaged over draws of the globals.

        Per draw: the GPB2 filter and its pairwise smoother give p(z_t | y) and p(z_t, z_{t+1} | y), and FFBS one
        path. ``marginals`` and ``p_transition`` average over draws; ``map_path`` is the Viterbi path under the
        posterior-mean globals. Frames as the AR-HMM's: frames = 1..T-1.
        """
        self._check_fitted()
        if space.dim != self.dim_:
            raise ValueError(f"the SLDS was fitted on {self.dim_}-d states, these are {space.dim}-d")
        S = max(1, int(n_draws))
        rng = np.random.default_rng(seed)
        steps = Steps.of(space, torch.float64)
        y, frame_mask = frames_of(steps.x_prev, steps.x_next, steps.mask)
        D, Tm, d = steps.x_prev.shape
        K = self.n_regimes
        draws = self._draw_globals(S, rng)  # first, as in global_draws: draw s of the export is the one behind path s
        gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        chunk = max(1, int(2e7 // max(1, D * Tm * K * K * max(1, d))))  # draws per pass, bounding memory
        smoothed = torch.zeros(D, Tm, K, dtype=torch.float64)
        stay = torch.zeros(D, max(Tm - 1, 0), dtype=torch.float64)
        paths, loglik = [], torch.zeros(D, dtype=torch.float64)
        with torch.no_grad():
            for lo in range(0, S, chunk):
                g = {k: (None if v is None else v[lo : lo + chunk]) for k, v in draws.items()}
                init, trans, ll, lm = self._chain(g, y, frame_mask)
                post = hmm_smoother(init, trans, ll, steps.mask)
                smoothed += post.smoothed.sum(0)
                stay += torch.diagonal(post.pairwise, dim1=-2, dim2=-1).sum(-1).sum(0)
                loglik += lm.sum(0)
                paths.append(hmm_sample_paths(init, trans, ll, 1, steps.mask, generator=gen).paths[0])
            smoothed /= S
            stay /= S
            paths_t = torch.cat(paths, dim=0)  # (S, D, Tm)
            mean = self._mean_globals()
            init, trans, ll, _ = self._chain(mean, y, frame_mask)
            best = hmm_viterbi(init[0], trans[0], ll[0], steps.mask)
        if not bool(torch.isfinite(smoothed).all()):
            raise FloatingPointError("the SLDS regime posterior has NaN/inf entries; refit with other settings")
        return self._as_posterior(steps.lengths, smoothed, stay, paths_t, best.path, loglik, S)
