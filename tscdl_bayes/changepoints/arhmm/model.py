"""An autoregressive HMM (a switching VAR(1) on the recorded states) with a sticky HDP-HMM prior, in Pyro (paper III-A).

The paper defines transitions through a switched linear system x(t+1) = A_i x(t) + W(t) and finds them with a DP-GMM
over stacked windows (Moldovan's duality). This model writes the switched system down on the recorded states themselves
(no latent state, no sensor noise: :mod:`tscdl_bayes.changepoints.slds` adds both) and sums the regimes out exactly::

    beta ~ GEM(gamma), truncated at K            stick-breaking weights of the regimes (weak-limit HDP)
    pi0 ~ Dir(alpha beta)                         regime "before" the first step (Pyro's DiscreteHMM convention)
    P_k ~ Dir(alpha beta + kappa e_k)             sticky transition rows, k = 1..K; P is ordered (old, new)
    A_k ~ N(I, a_scale^2)   b_k ~ N(0, b_scale^2)   element-wise: slow dynamics by default
    sd_k ~ LogNormal(log noise_scale, noise_spread)  per dimension; Q_k = diag(sd_k^2 + floor^2) [+ W_k W_k']
    W_k ~ N(0, factor_scale^2)                    (d x r) low-rank noise factors, when noise="lowrank"

    z_0 ~ Cat(pi0 P),  z_{t+1} ~ Cat(P_{z_t})     one chain law shared by all demos
    x(t+1) | x(t), z_t = k  ~  N(A_k x(t) + b_k, Q_k)          t = 0..T-2, each demo

With ``rest`` = c > 0 (an option; the ``slds`` preset's c = 1) the last regime is a pause: A = I and b = 0, pinned (its noise learned);
every other row is P_k ~ Dir(alpha beta + kappa e_k + c e_rest) and the pause's own Dir(alpha beta + c e_rest). A
stop (a dwell on a target, a grasp, the final hold) is then a cheap visit to one shared regime, not a motion regime
of its own or the tail of the motion before it; the start gives the pause the steps it explains at least as well as
their own regime does (``arhmm.init.relabel_with_rest``).

      z_0 ----> z_1 ----> z_2 ---->  ...
       |         |         |
    x(0) -> x(1) ---> x(2) ---> x(3) ...        (z_t drives the step x(t) -> x(t+1))

The chain is marginalised by ``pyro.distributions.DiscreteHMM`` (time-varying emissions of batch shape
(demo, T-1, K); demos of different lengths are padded and the padded steps masked out of the emissions, which leaves
the marginal likelihood unchanged). The globals are fitted by SVI with a mean-field guide (TraceMeanField_ELBO:
analytic KL terms), started from k-means + per-cluster least squares + sticky hard EM + evidence merges
(:mod:`tscdl_bayes.changepoints.arhmm.init`), with restarts and a decaying learning rate
(:mod:`tscdl_bayes.inference.svi`); the guide's Gaussian locations are learned in whitened units around that start
(one Adam step moves each by about ``lr`` posterior sds, whatever the data size or dimension). Or, for small problems,
by NUTS (``inference="nuts"``), started at the same point, to validate the SVI posterior.

Frame convention. Step j of a demo is x(j) -> x(j+1), driven by z_j. It is attributed to frame j+1, the state it
produces, so a demo of T frames yields ``frames = 1..T-1`` and ``paths[:, j] = z_j``. A change between positions j and
j+1 (z_j != z_{j+1}) then has transition state x(frames[j]) = x(j+1): the last state produced by the old regime and
the first the new regime acts on. With A(t) the matrix that produced x(t), that is the state with A(t) != A(t+1), the
paper's "last state before the regime changes" (III-A). It is also the frame the synthetic tasks call the truth
(:mod:`tscdl_bayes.data.synthetic`: the dwell frame on a target, last frame of a reach;
:mod:`tscdl_bayes.data.synthetic_slds`: last frame labelled with the old regime). Attributing step j to frame j
instead would put every transition state one frame early. Frame 0 gets no regime (no step produces it).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pyro
import pyro.distributions as dist
import torch
from pyro.infer import MCMC, NUTS, TraceMeanField_ELBO
from pyro.infer.autoguide.initialization import init_to_value

from tscdl_bayes.changepoints.arhmm.emission import Steps, _safe_log, slds_emission
from tscdl_bayes.changepoints.arhmm.init import RegimeInit, initial_regimes, relabel_with_rest, with_rest
from tscdl_bayes.changepoints.arhmm.posterior import regime_posterior
from tscdl_bayes.changepoints.arhmm.substates import expand_chain, expand_initial, initial_substates
from tscdl_bayes.changepoints.base import ChangepointModel, RegimePosterior
from tscdl_bayes.errors import OptionError
from tscdl_bayes.inference.families import family_draws, family_mean, family_start
from tscdl_bayes.inference.stickbreaking import stick_breaking_weights as stick_breaking
from tscdl_bayes.inference.svi import SVIFit, best_of, run_svi, seed_everything
from tscdl_bayes.params import Bool, Choice, Float, Int, Optional
from tscdl_bayes.states import StateSpace, stack_windows

__all__ = ["ARHMM"]


def _fit_restart(r: int, seed: int, est: "ARHMM", space: StateSpace, steps: Steps) -> SVIFit:
    """Restart ``r`` of the SVI fit, a job of its own (``inference.svi.best_of``): the initialisation from this
    restart's seed, then SVI; keeps the fitted parameters (plain locations) and the initialisation in ``state``."""
    seed_everything(seed)
    init = est._initial(space, seed % (2**31), restart=r)
    ref = est._register_params(init, est._torch_dtype())
    try:
        fit = run_svi(
            est._model,
            est._guide,
            steps.x_prev,
            steps.x_next,
            steps.mask,
            loss=TraceMeanField_ELBO(),
            num_steps=est.num_steps,
            lr=est.lr,
            lr_final=est.lr_final,
            min_steps=est.min_steps,
            rtol=est.rtol,
            desc="SLDS SVI",
            progress=est.progress,
            warn=False,
            seed=seed,
        )
    finally:
        est.__dict__.pop("_ref", None)
    fit.state = (est._unwhiten(fit.params, ref), init)
    fit.params = {}
    return fit


class ARHMM(ChangepointModel):
    """Sticky HDP-HMM switching linear dynamical system (module docstring) behind the change-point contract.

    Parameters
    ----------
    n_regimes : K, the truncation of the stick-breaking prior (regimes actually used are learned)
    noise : ``"diag"`` (Q_k diagonal) or ``"lowrank"`` (diagonal plus ``noise_rank`` factors)
    noise_rank : r, the number of low-rank factors
    gamma : GEM concentration of the regime weights beta (smaller: fewer regimes)
    alpha : concentration of the transition rows around beta
    kappa : self-transition bonus of the sticky prior (pseudo-counts on P_kk)
    kappa_spread : 0 (default): kappa fixed. s > 0: kappa is learned, kappa ~ LogNormal(log kappa, s) with a
        log-normal factor in the guide (a posterior over the stickiness, Fox et al.'s sticky HDP-HMM; exported as
        ``kappa``); AR-HMM only
    emission_df : 0 (default): Gaussian step noise. nu > 0: Student-t noise with nu degrees of freedom per
        coordinate (diagonal noise only; AR-HMM only), heavier-tailed steps. Neither option reduced the
        over-segmentation of real recordings (README, "Real recorded signals")
    substates : M, the sub-states of every regime (``arhmm/substates.py``): each regime is a small AR-HMM of its own
        (M dynamics, an M x M transition matrix, an entry law), regimes switch rarely (the sticky prior above), and
        the K·M pairs form one chain, still summed out exactly; transitions are regime switches only. 1 (default):
        one dynamic per regime
    sub_alpha, sub_kappa : Dirichlet prior of each row of a regime's sub-state transitions, sub_alpha 1 +
        sub_kappa e_m (and of its entry law, sub_alpha 1); only with substates > 1
    rest : with a value c > 0, the last regime is a pause: A = I and b = 0 (pinned; its noise learned) that every
        other regime can enter, with c pseudo-counts on it in every transition row and c instead of kappa on its own
        stay. A stop between two motions (a dwell on a target, a grasp, the final hold) is then a cheap visit to the
        pause, not a motion that starts early or ends late. 0 (default): no pause; one dynamic per regime only
    init_regime_dwell : with substates > 1, the start groups fine dynamics that switch more often than once per
        this many steps into one regime, and its two-level hard EM expects a regime switch this often
    a_scale, b_scale : prior sd of the entries of A_k - I and of b_k (states are standardised)
    noise_scale, noise_spread : LogNormal prior of the per-dimension noise sd (median, log-sd)
    noise_floor : sd added in quadrature to every noise sd (exact, noise-free data would otherwise diverge)
    factor_scale : prior sd of the low-rank noise factors
    inference : ``"svi"`` or ``"nuts"`` (small problems; validates the SVI posterior)
    num_steps, lr, lr_final, min_steps, rtol : SVI schedule and convergence check (``run_svi``)
    restarts : SVI restarts (each from its own k-means seed); the best final ELBO is kept
    init_dwell, init_em_iters, init_merge : the initialisation's sticky hard EM and merges (``arhmm/init.py``)
    init_start : where the initialisation starts: ``"kmeans"`` (k-means on positions), ``"temporal"`` (bottom-up
        merges of single steps in time, ``arhmm.init.temporal_labels``) or ``"mixed"`` (restarts cycle through
        k-means, temporal from single steps, temporal from pairs); one regime's model only (sub-states always start
        from k-means)
    nuts_samples, nuts_warmup, nuts_max_tree_depth : NUTS settings
    dtype : ``"float32"`` (SVI speed) or ``"float64"``; posteriors are always computed in float64
    progress : show progress bars (None: when interactive)
    random_state : seed of the fit

    Fitted attributes: ``params_`` (variational parameters, SVI; None after NUTS) or ``samples_`` (NUTS draws;
    None after SVI), ``init_`` (the RegimeInit the kept fit started from), ``dim_``, ``diagnostics_``.
    """

    name = "arhmm"

    #: fits pickled before the option existed (and the SLDS, which inherits it) have one dynamic per regime, and
    #: read the sub-state keywords' defaults (``get_params`` of an old fit.pkl names them all)
    substates = 1
    sub_alpha = 1.0
    sub_kappa = 0.0
    init_regime_dwell = 30.0
    init_start = "kmeans"  # (likewise for the start, stop 17)
    rest = 0.0  # (and for the pause regime, stop 18 for the SLDS, stop 19 here)
    kappa_spread = 0.0  # (and for the learned stickiness and the Student-t steps, stop 21)
    emission_df = 0.0
    #: with the pause regime, the start gives it the steps it explains at least as well as their own motion regime
    #: does (``arhmm.init.relabel_with_rest``); the SLDS keeps its stop-18 start, the pause unused at first
    _rest_takes_stops = True

    param_specs = {
        "substates": Int(lo=1), "sub_alpha": Float(gt=0), "sub_kappa": Float(ge=0), "init_regime_dwell": Float(gt=1),
        "rest": Float(ge=0), "kappa_spread": Float(ge=0), "emission_df": Float(ge=0),
        "n_regimes": Int(lo=2), "noise": Choice("diag", "lowrank"), "noise_rank": Int(lo=1), "gamma": Float(gt=0),
        "alpha": Float(gt=0), "kappa": Float(ge=0), "a_scale": Float(gt=0), "b_scale": Float(gt=0),
        "noise_scale": Float(gt=0), "noise_spread": Float(gt=0), "noise_floor": Float(ge=0), "factor_scale": Float(gt=0),
        "inference": Choice("svi", "nuts"), "num_steps": Int(lo=1), "lr": Float(gt=0), "lr_final": Float(gt=0),
        "min_steps": Int(lo=0), "rtol": Float(ge=0), "restarts": Int(lo=1), "init_dwell": Float(gt=0),
        "init_em_iters": Int(lo=0), "init_merge": Bool(),
        "init_start": Choice("kmeans", "temporal", "mixed"), "nuts_samples": Int(lo=1), "nuts_warmup": Int(lo=0),
        "nuts_max_tree_depth": Int(lo=1), "dtype": Choice("float32", "float64"), "progress": Optional(Bool()),
        "random_state": Optional(Int(lo=0)),
    }

    def __init__(
        self,
        *,
        n_regimes: int = 10,
        noise: str = "diag",
        noise_rank: int = 2,
        gamma: float = 2.0,
        alpha: float = 5.0,
        kappa: float = 50.0,
        kappa_spread: float = 0.0,
        emission_df: float = 0.0,
        substates: int = 1,
        sub_alpha: float = 1.0,
        sub_kappa: float = 0.0,
        init_regime_dwell: float = 30.0,
        rest: float = 0.0,
        a_scale: float = 0.05,
        b_scale: float = 1.0,
        noise_scale: float = 0.1,
        noise_spread: float = 1.5,
        noise_floor: float = 1e-3,
        factor_scale: float = 0.1,
        inference: str = "svi",
        num_steps: int = 1000,
        lr: float = 0.05,
        lr_final: float = 0.005,
        min_steps: int = 200,
        rtol: float = 1e-4,
        restarts: int = 3,
        init_dwell: float = 10.0,
        init_em_iters: int = 5,
        init_merge: bool = True,
        init_start: str = "kmeans",
        nuts_samples: int = 200,
        nuts_warmup: int = 200,
        nuts_max_tree_depth: int = 8,
        dtype: str = "float32",
        progress: bool | None = None,
        random_state: int | None = 0,
    ):
        self.n_regimes = n_regimes
        self.noise = noise
        self.noise_rank = noise_rank
        self.gamma = gamma
        self.alpha = alpha
        self.kappa = kappa
        self.kappa_spread = kappa_spread
        self.emission_df = emission_df
        self.substates = substates
        self.sub_alpha = sub_alpha
        self.sub_kappa = sub_kappa
        self.init_regime_dwell = init_regime_dwell
        self.rest = rest
        self.a_scale = a_scale
        self.b_scale = b_scale
        self.noise_scale = noise_scale
        self.noise_spread = noise_spread
        self.noise_floor = noise_floor
        self.factor_scale = factor_scale
        self.inference = inference
        self.num_steps = num_steps
        self.lr = lr
        self.lr_final = lr_final
        self.min_steps = min_steps
        self.rtol = rtol
        self.restarts = restarts
        self.init_dwell = init_dwell
        self.init_em_iters = init_em_iters
        self.init_merge = init_merge
        self.init_start = init_start
        self.nuts_samples = nuts_samples
        self.nuts_warmup = nuts_warmup
        self.nuts_max_tree_depth = nuts_max_tree_depth
        self.dtype = dtype
        self.progress = progress
        self.random_state = random_state

    # -- the model --------------------------------------------------------------------------------------------------
    @property
    def _rank(self) -> int:
        if self.noise == "diag":
            return 0
        if self.noise == "lowrank":
            return int(self.noise_rank)
        raise OptionError("noise", self.noise, "one of diag, lowrank", type(self).__name__)

    @property
    def _M(self) -> int:
        """M, the sub-states per regime (1: the one-level model)."""
        M = int(self.substates)
        if M < 1:
            raise OptionError("substates", self.substates, "an integer >= 1", type(self).__name__)
        return M

    def _dynamics(self, d: int, r: int, dt):
        """Sample A, b, sd (and W) inside the enclosing plate (regimes, or the K·M sub-states)."""
        A = pyro.sample("A", dist.Normal(torch.eye(d, dtype=dt), self.a_scale).to_event(2))
        b = pyro.sample("b", dist.Normal(torch.zeros(d, dtype=dt), self.b_scale).to_event(1))
        loc = torch.full((d,), math.log(self.noise_scale), dtype=dt)
        sd = pyro.sample("sd", dist.LogNormal(loc, self.noise_spread).to_event(1))
        W = None
        if r:
            W = pyro.sample("W", dist.Normal(torch.zeros(d, r, dtype=dt), self.factor_scale).to_event(2))
        return A, b, sd, W

    def _stickiness(self, K: int, kappa=None):
        """The pseudo-counts the transition rows get beyond alpha beta: kappa on the diagonal (the sticky prior).

        With ``rest`` = c > 0 every other row also gets c on the last regime (a pause can follow any motion) and the
        pause's row gets c instead of kappa on its own stay: no stickiness, so one-frame stops are cheap, but not the
        near-zero pseudo-count of the last stick either, which would forbid a long hold (how long pauses last comes
        from the data). ``kappa``: a sampled stickiness (a torch scalar, ``kappa_spread`` > 0) in place of the
        option's value; then a (K, K) tensor."""
        eye, extra = np.eye(K), np.zeros((K, K))
        if self._has_rest:
            eye[-1, -1] = 0.0
            extra[:-1, -1] = self.rest
            extra[-1, -1] = self.rest
        if torch.is_tensor(kappa):
            dt = kappa.dtype
            return kappa[..., None, None] * torch.as_tensor(eye, dtype=dt) + torch.as_tensor(extra, dtype=dt)
        return (self.kappa if kappa is None else float(kappa)) * eye + extra

    @property
    def _learns_kappa(self) -> bool:
        return self.kappa_spread > 0

    def _kappa(self, dt) -> torch.Tensor:
        """The stickiness in the model: the option's kappa, or a draw of kappa ~ LogNormal(log kappa, kappa_spread)."""
        if not self._learns_kappa:
            return torch.tensor(float(self.kappa), dtype=dt)
        if not self.kappa > 0:
            raise OptionError("kappa", self.kappa, "> 0 with kappa_spread > 0 (the prior median)", type(self).__name__)
        loc = torch.tensor(math.log(self.kappa), dtype=dt)
        return pyro.sample("kappa", dist.LogNormal(loc, torch.tensor(float(self.kappa_spread), dtype=dt)))

    # -- the pause regime -------------------------------------------------------------------------------------------
    @property
    def _has_rest(self) -> bool:
        if not self.rest > 0:
            return False
        if self._M > 1:
            raise OptionError("rest", self.rest, "0 with substates > 1 (the pause is one dynamic)", type(self).__name__)
        return True

    def _rest_sd(self, init: RegimeInit) -> np.ndarray:
        """The pause's starting noise sd: the motions' median (per dimension) over the regimes the start uses, so it
        starts as noisy as the data's steps (``relabel_with_rest`` then sets it from the stops it takes)."""
        used = init.sd[init.used] if init.used.any() else init.sd
        return np.median(used, axis=0)

    def _pin_rest(self, A: torch.Tensor | None, b: torch.Tensor | None):
        """With ``rest`` > 0 the last regime is a pause, x(t+1) = x(t) + w: A = I and b = 0 there (regime axis -3 of
        A, -2 of b); its noise stays learned. Otherwise A and b unchanged."""
        if A is None or not self._has_rest:
            return A, b
        m = A.shape[-1]
        eye = torch.eye(m, dtype=A.dtype).expand(A.shape[:-3] + (1, m, m))
        A = torch.cat([A[..., :-1, :, :], eye], dim=-3)
        b = torch.cat([b[..., :-1, :], torch.zeros_like(b[..., -1:, :])], dim=-2)
        return A, b

    def _sub_prior(self, dt) -> tuple[torch.Tensor, torch.Tensor]:
        """Dirichlet concentrations of every regime's sub-state rows (K, M, M) and entry law (K, M)."""
        K, M = self.n_regimes, self._M
        rows = self.sub_alpha * torch.ones(K, M, M, dtype=dt) + self.sub_kappa * torch.eye(M, dtype=dt)
        return rows, torch.full((K, M), float(self.sub_alpha), dtype=dt)

    def _chain(self, g: dict) -> tuple[torch.Tensor, torch.Tensor]:
        """(pi0, transition matrix) of the chain the emissions index: the regimes', or the expanded K·M one."""
        if self._M == 1:
            return g["pi0"], g["P"]
        return expand_initial(g["pi0"], g["e"]), expand_chain(g["P"], g["R"], g["e"])

    def _model(self, x_prev: torch.Tensor, x_next: torch.Tensor, mask: torch.Tensor):
        K, r, M = self.n_regimes, self._rank, self._M
        D, _, d = x_prev.shape
        dt = x_prev.dtype
        with pyro.plate("sticks", K - 1):
            v = pyro.sample("v", dist.Beta(torch.ones((), dtype=dt), torch.tensor(float(self.gamma), dtype=dt)))
        base = (self.alpha * stick_breaking(v)).clamp_min(1e-4)
        pi0 = pyro.sample("pi0", dist.Dirichlet(base))
        sticky = self._stickiness(K, self._kappa(dt))
        with pyro.plate("regimes", K):
            P = pyro.sample("P", dist.Dirichlet(base + sticky))
            if M == 1:
                A, b, sd, W = self._dynamics(d, r, dt)
                A, b = self._pin_rest(A, b)
            else:
                rows, entry = self._sub_prior(dt)
                R = pyro.sample("R", dist.Dirichlet(rows).to_event(1))
                e = pyro.sample("e", dist.Dirichlet(entry))
        if M > 1:
            with pyro.plate("substates", K * M):
                A, b, sd, W = self._dynamics(d, r, dt)
            pi0, P = self._chain({"pi0": pi0, "P": P, "R": R, "e": e})
        obs = slds_emission(x_prev, A, b, sd, W, self.noise_floor, self.emission_df).mask(mask.unsqueeze(-1))
        with pyro.plate("demos", D):
            pyro.sample("x", dist.DiscreteHMM(_safe_log(pi0), _safe_log(P), obs), obs=x_next)

    def _guide_sites(self) -> list[tuple[str, str, tuple[str, ...]]]:
        """(site, family, its variational parameters) of the mean-field guide, in a fixed order: the one
        description of the guide that the draws, the posterior means and the NUTS start read (:data:`FAMILIES`)."""
        sites = [("v", "beta", ("v_c1", "v_c0")), ("pi0", "dirichlet", ("pi0_conc",)), ("P", "dirichlet", ("P_conc",)),
                 ("A", "normal", ("A_loc", "A_scale")), ("b", "normal", ("b_loc", "b_scale")),
                 ("sd", "lognormal", ("sd_loc", "sd_scale"))]
        if self._M > 1:
            sites[3:3] = [("R", "dirichlet", ("R_conc",)), ("e", "dirichlet", ("e_conc",))]
        if self._rank:
            sites.append(("W", "normal", ("W_loc", "W_scale")))
        if self._learns_kappa:
            sites.append(("kappa", "lognormal", ("kappa_loc", "kappa_scale")))
        return sites

    def _optional_sites(self) -> tuple[str, ...]:
        """Sites that are None when the model has no such part (low-rank factors)."""
        return ("W",)

    def _guide(self, x_prev, x_next, mask):
        K = self.n_regimes
        with pyro.plate("sticks", K - 1):
            pyro.sample("v", dist.Beta(pyro.param("v_c1"), pyro.param("v_c0")))
        pyro.sample("pi0", dist.Dirichlet(pyro.param("pi0_conc")))
        if self._learns_kappa:
            pyro.sample("kappa", dist.LogNormal(pyro.param("kappa_loc"), pyro.param("kappa_scale")))
        M = self._M
        with pyro.plate("regimes", K):
            pyro.sample("P", dist.Dirichlet(pyro.param("P_conc")))
            if M == 1:
                self._guide_dynamics()
            else:
                pyro.sample("R", dist.Dirichlet(pyro.param("R_conc")).to_event(1))
                pyro.sample("e", dist.Dirichlet(pyro.param("e_conc")))
        if M > 1:
            with pyro.plate("substates", K * M):
                self._guide_dynamics()

    def _guide_dynamics(self):
        pyro.sample("A", dist.Normal(self._loc("A"), pyro.param("A_scale")).to_event(2))
        pyro.sample("b", dist.Normal(self._loc("b"), pyro.param("b_scale")).to_event(1))
        pyro.sample("sd", dist.LogNormal(self._loc("sd"), pyro.param("sd_scale")).to_event(1))
        if self._rank:
            pyro.sample("W", dist.Normal(self._loc("W"), pyro.param("W_scale")).to_event(2))

    # The Gaussian locations are learned in whitened units around the initialisation, loc = loc0 + scale0 * shift
    # (scale0: the initial guide scale, about one posterior sd), so that one Adam step moves every location by about
    # ``lr`` posterior sds whatever the data size, dimension or units; the fitted ``params_`` hold plain locations.
    _WHITENED = ("A", "b", "sd", "W")

    def _loc(self, site: str) -> torch.Tensor:
        loc0, scale0 = self._ref[site]
        return loc0 + scale0 * pyro.param(f"{site}_shift")

    def _register_params(self, init: RegimeInit, dtype) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Put the initial variational parameters in Pyro's param store; return the whitening references."""
        values = self._guide_init(init)
        ref = {}
        for site in self._WHITENED:
            if f"{site}_loc" in values:
                loc0 = torch.as_tensor(values.pop(f"{site}_loc"), dtype=dtype)
                ref[site] = (loc0, torch.as_tensor(values[f"{site}_scale"], dtype=dtype))
                pyro.param(f"{site}_shift", torch.zeros_like(loc0))
        for name, value in values.items():
            constraint = dist.constraints.positive if name in self._POSITIVE else dist.constraints.real
            pyro.param(name, torch.as_tensor(value, dtype=dtype), constraint=constraint)
        self._ref = ref
        return ref

    @staticmethod
    def _unwhiten(params: dict[str, torch.Tensor], ref) -> dict[str, torch.Tensor]:
        out = {k: v.detach().to(torch.float64).clone() for k, v in params.items() if not k.endswith("_shift")}
        for site, (loc0, scale0) in ref.items():
            out[f"{site}_loc"] = (loc0 + scale0 * params[f"{site}_shift"]).detach().to(torch.float64)
        return out

    # -- initialisation ---------------------------------------------------------------------------------------------
    def _start_of(self, restart: int) -> tuple[str, int]:
        """(start, piece length) of restart ``restart``: ``init_start`` (temporal pieces of one step), or with
        "mixed" the cycle k-means, temporal from single steps, temporal from pairs of steps (the best ELBO over the
        restarts is kept, so more kinds of start can only raise it)."""
        if self.init_start not in ("kmeans", "temporal", "mixed"):
            raise OptionError("init_start", self.init_start, "one of kmeans, temporal, mixed", type(self).__name__)
        if self.init_start == "mixed":
            return (("kmeans", 1), ("temporal", 1), ("temporal", 2))[restart % 3]
        return self.init_start, 1

    def _initial(self, space: StateSpace, seed: int, restart: int = 0) -> RegimeInit:
        """The start of restart ``restart`` over all K regimes; with the pause regime the motions get K - 1, the pause
        is appended, and it takes the stops among them (``_rest_takes_stops``)."""
        start, chunk = self._start_of(restart)
        win = stack_windows(space, 2, "forward")  # row t of demo i: the step x(t) -> x(t+1)
        bounds = []
        for i in range(len(space.states)):
            rows = win.rows(i)
            bounds.append((int(rows[0]), int(rows[-1]) + 1))
        rest = self._has_rest
        K = self.n_regimes - 1 if rest else self.n_regimes
        if self._M > 1:
            return initial_substates(
                win.X, bounds, space.dim, n_regimes=K, substates=self._M,
                regime_dwell=self.init_regime_dwell, a_scale=self.a_scale, b_scale=self.b_scale,
                noise_floor=self.noise_floor, noise_rank=self._rank, dwell=self.init_dwell, em_iters=self.init_em_iters,
                merge=self.init_merge, seed=seed,
            )
        init = initial_regimes(
            win.X,
            bounds,
            space.dim,
            n_regimes=K,
            a_scale=self.a_scale,
            b_scale=self.b_scale,
            noise_floor=self.noise_floor,
            noise_rank=self._rank,
            dwell=self.init_dwell,
            em_iters=self.init_em_iters,
            merge=self.init_merge,
            seed=seed,
            start=start,
            chunk=chunk,
        )
        if not rest:
            return init
        init = with_rest(init, self._rest_sd(init))
        if self._rest_takes_stops:
            init = relabel_with_rest(init, win.X, bounds, space.dim, dwell=self.init_dwell, a_scale=self.a_scale,
                                     b_scale=self.b_scale, noise_floor=self.noise_floor, noise_rank=self._rank)
        return init

    def _guide_init(self, init: RegimeInit) -> dict[str, np.ndarray]:
        """Variational parameters at the initial regimes; unused regimes at their prior. With sub-states, the
        regime part reads the regime labels (s // M) and the dynamics part every sub-state."""
        M = self._M
        S, d = init.A.shape[:2]
        K = S // M
        if M == 1:
            first, trans, usage = init.counts(K)
            reg_used = init.used
        else:
            reg = RegimeInit(init.A, init.b, init.sd, init.W, init.used, [lab // M for lab in init.labels])
            first, trans, _ = reg.counts(K)
            _, _, usage = init.counts(S)
            reg_used = init.used.reshape(K, M).any(1)
        entries = first + trans.sum(0) - np.diag(trans) + reg_used  # how often each regime is entered
        later = np.cumsum(entries[::-1])[::-1]
        v_c1 = 1.0 + entries[:-1]
        v_c0 = self.gamma + later[1:]
        beta = stick_breaking(torch.as_tensor(v_c1 / (v_c1 + v_c0))).numpy()
        base = np.maximum(self.alpha * beta, 1e-4)
        used = init.used
        n = np.maximum(usage, 1.0)
        out = {
            "v_c1": v_c1,
            "v_c0": v_c0,
            "pi0_conc": base + first,
            "P_conc": base[None, :] + self._stickiness(K) + trans,
            "A_loc": init.A,
            "A_scale": np.where(used[:, None, None], np.clip(init.A_sd, 1e-5, self.a_scale), self.a_scale),
            "b_loc": init.b,
            "b_scale": np.where(used[:, None], np.clip(init.b_sd, 1e-5, self.b_scale), self.b_scale),
            "sd_loc": np.where(used[:, None], np.log(np.maximum(init.sd, self.noise_floor)), math.log(self.noise_scale)),
            # log sd given n steps: curvature 2n of the likelihood plus the prior's
            "sd_scale": np.where(
                used[:, None], 1.0 / np.sqrt(2.0 * n[:, None] + 1.0 / self.noise_spread**2), self.noise_spread
            )
            * np.ones((S, d)),
        }
        if M > 1:
            rows, entry = (t.numpy() for t in self._sub_prior(torch.float64))
            for lab in init.labels:
                k, m = lab // M, lab % M
                same = k[:-1] == k[1:]
                np.add.at(rows, (k[:-1][same], m[:-1][same], m[1:][same]), 1.0)
                enter = np.r_[True, ~same]
                np.add.at(entry, (k[enter], m[enter]), 1.0)
            out["R_conc"], out["e_conc"] = rows, entry
        if self._rank:
            out["W_loc"] = init.W
            out["W_scale"] = np.full(init.W.shape, self.factor_scale) * np.where(used[:, None, None], 0.1, 1.0)
        if self._learns_kappa:  # the prior's median and spread (P_conc above starts at the prior's kappa too)
            out["kappa_loc"] = np.array(math.log(self.kappa))
            out["kappa_scale"] = np.array(float(self.kappa_spread))
        return out

    _POSITIVE = ("v_c1", "v_c0", "pi0_conc", "P_conc", "R_conc", "e_conc", "A_scale", "b_scale", "sd_scale", "W_scale",
                 "kappa_scale")

    # -- fitting ----------------------------------------------------------------------------------------------------
    def _torch_dtype(self):
        if self.dtype not in ("float32", "float64"):
            raise OptionError("dtype", self.dtype, "one of float32, float64", type(self).__name__)
        return getattr(torch, self.dtype)

    def fit(self, space: StateSpace) -> "ARHMM":
        if self.n_regimes < 2:
            raise OptionError("n_regimes", self.n_regimes, "an integer >= 2", type(self).__name__)
        if self.emission_df > 0 and self._rank:
            raise OptionError("emission_df", self.emission_df, '0 with noise = "lowrank" (Student-t steps are '
                              "diagonal)", type(self).__name__)
        start = time.perf_counter()
        self.dim_ = space.dim
        self.params_, self.samples_ = None, None
        if self.inference == "svi":
            self._fit_svi(space)
        elif self.inference == "nuts":
            self._fit_nuts(space)
        else:
            raise OptionError("inference", self.inference, "one of svi, nuts", type(self).__name__)
        self.diagnostics_["seconds"] = time.perf_counter() - start
        usage = np.bincount(np.concatenate(self.init_.labels) // self._M, minlength=self.n_regimes)
        self.diagnostics_["n_regimes_init"] = int((usage > 0).sum())
        return self

    def _fit_svi(self, space: StateSpace) -> None:
        steps = Steps.of(space, self._torch_dtype())
        best, fits = best_of(_fit_restart, self.restarts, self.random_state, desc="SLDS SVI", args=(self, space, steps))
        self.params_, self.init_ = best.state
        self.diagnostics_ = {
            "inference": "svi",
            "elbo": [[-v for v in f.losses] for f in fits],
            "final_elbo": [-f.final_loss for f in fits],
            "best_restart": fits.index(best),
            "converged": bool(best.converged),
            "steps": int(best.steps),
            "svi_seconds": float(best.seconds),
            "ms_per_step": 1000.0 * best.seconds / max(best.steps, 1),
        }

    def _fit_nuts(self, space: StateSpace) -> None:
        steps = Steps.of(space, torch.float64)
        seed = int(np.random.SeedSequence(self.random_state).generate_state(1)[0])  # random when random_state is None
        seed_everything(seed)
        init = self._initial(space, seed)
        g = {k: torch.as_tensor(v, dtype=torch.float64) for k, v in self._guide_init(init).items()}
        values = {site: family_start(family, tuple(g[n] for n in names))
                  for site, family, names in self._guide_sites() if all(n in g for n in names)}
        kernel = NUTS(
            self._model,
            init_strategy=init_to_value(values=values),
            max_tree_depth=self.nuts_max_tree_depth,
            target_accept_prob=0.8,
        )
        mcmc = MCMC(
            kernel,
            num_samples=self.nuts_samples,
            warmup_steps=self.nuts_warmup,
            disable_progbar=not bool(self.progress),
        )
        start = time.perf_counter()
        mcmc.run(steps.x_prev, steps.x_next, steps.mask)
        seconds = time.perf_counter() - start
        self.samples_ = {k: v.detach().to(torch.float64).clone() for k, v in mcmc.get_samples().items()}
        self.init_ = init
        diag = mcmc.diagnostics()
        divergences = diag.get("divergences", {})
        n_div = int(sum(len(v) for v in divergences.values())) if isinstance(divergences, dict) else 0
        r_hat = [float(np.nanmax(np.asarray(d["r_hat"]))) for k, d in diag.items() if isinstance(d, dict) and "r_hat" in d]
        self.diagnostics_ = {
            "inference": "nuts",
            "converged": bool(r_hat and max(r_hat) < 1.1),
            "max_r_hat": max(r_hat) if r_hat else float("nan"),
            "divergences": n_div,
            "samples": int(self.nuts_samples),
            "warmup": int(self.nuts_warmup),
            "nuts_seconds": seconds,
        }

    # -- the globals ------------------------------------------------------------------------------------------------
    def _check_fitted(self):
        if getattr(self, "params_", None) is None and getattr(self, "samples_", None) is None:
            raise RuntimeError("SLDS is not fitted: call fit(space) first")

    def _draw_globals(self, n_draws: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """S draws of the globals (float64, leading draw axis) from the guide or the NUTS samples, without Pyro."""
        self._check_fitted()
        S = int(n_draws)
        if self.samples_ is not None:
            total = next(iter(self.samples_.values())).shape[0]
            idx = rng.choice(total, size=S, replace=S > total)
            idx = torch.as_tensor(np.sort(idx))
            keys = {site for site, _, _ in self._guide_sites()} | set(self._optional_sites())
            out = {k: v[idx] for k, v in self.samples_.items() if k in keys}
            for site in self._optional_sites():
                out.setdefault(site, None)
            return out
        p = {k: v.numpy() for k, v in self.params_.items()}
        out = {site: (family_draws(family, tuple(p[n] for n in names), S, rng) if all(n in p for n in names) else None)
               for site, family, names in self._guide_sites()}
        for site in self._optional_sites():
            out.setdefault(site, None)
        out["A"], out["b"] = self._pin_rest(out["A"], out["b"])
        return out

    def _mean_globals(self) -> dict[str, torch.Tensor] | None:
        """Posterior means of the globals, each with a leading draw axis of 1."""
        if getattr(self, "samples_", None) is not None:
            out = {k: v.mean(0, keepdim=True) for k, v in self.samples_.items()}
            out |= {site: None for site in self._optional_sites() if site not in out}
            out["A"], out["b"] = self._pin_rest(out["A"], out["b"])
            return out
        if getattr(self, "params_", None) is None:
            return None
        p = self.params_
        out = {site: family_mean(family, tuple(p[n] for n in names))
               for site, family, names in self._guide_sites() if all(n in p for n in names)}
        for site in self._optional_sites():
            out.setdefault(site, None)
        out = {k: (None if v is None else v.unsqueeze(0)) for k, v in out.items()}
        out["A"], out["b"] = self._pin_rest(out["A"], out["b"])
        return out

    def global_draws(self, n_draws: int = 100, seed: int | None = 0) -> dict[str, tuple[np.ndarray, tuple[str, ...]]]:
        """Draws of the globals for the ArviZ export: name -> (array (S, ...), names of the non-draw dims).

        A (regime, state, state_in), b and noise_sd (regime, state), noise_factor (regime, state, rank) when low
        rank (with ``substates`` M > 1: per sub-state, dim ``substate`` of size K M, plus sub_transition
        (regime, sub, sub_to), sub_entry (regime, sub) and substate_radius (substate)), transition (regime, regime_to), pi0 and stick_weights (regime), and per-regime summaries:
        spectral_radius (max |eig A_k|) and dwell_time (expected steps in a visit, 1 / (1 - P_kk)). ``pi0`` is the
        distribution of the regime one step before the first (DiscreteHMM's convention); the first step's regime is
        distributed as pi0 P. Draws come from the mean-field guide (SVI) or from the NUTS samples.
        """
        g = self._draw_globals(n_draws, np.random.default_rng(seed))
        beta = stick_breaking(g["v"])
        eig = torch.linalg.eigvals(g["A"]).abs().amax(-1)
        stay = torch.diagonal(g["P"], dim1=-2, dim2=-1)
        out = {
            "A": (g["A"].numpy(), ("regime", "state", "state_in")),
            "b": (g["b"].numpy(), ("regime", "state")),
            "noise_sd": (g["sd"].numpy(), ("regime", "state")),
            "transition": (g["P"].numpy(), ("regime", "regime_to")),
            "pi0": (g["pi0"].numpy(), ("regime",)),
            "stick_weights": (beta.numpy(), ("regime",)),
            "spectral_radius": (eig.numpy(), ("regime",)),
            "dwell_time": ((1.0 / (1.0 - stay).clamp_min(1e-12)).numpy(), ("regime",)),
        }
        if g.get("W") is not None:
            out["noise_factor"] = (g["W"].numpy(), ("regime", "state", "rank"))
        if g.get("kappa") is not None:
            out["kappa"] = (g["kappa"].numpy(), ())
        M = self._M
        if M > 1:  # the dynamics belong to the K·M sub-states; the per-regime summaries stay per regime
            for name in ("A", "b", "noise_sd", "noise_factor"):
                if name in out:
                    out[name] = (out[name][0], ("substate",) + out[name][1][1:])
            out["spectral_radius"] = (eig.unflatten(-1, (self.n_regimes, M)).amax(-1).numpy(), ("regime",))
            out["substate_radius"] = (eig.numpy(), ("substate",))
            out["sub_transition"] = (g["R"].numpy(), ("regime", "sub", "sub_to"))
            out["sub_entry"] = (g["e"].numpy(), ("regime", "sub"))
        return out

    # -- the posterior over regime paths ----------------------------------------------------------------------------
    def _loglik(self, g: dict, steps: Steps) -> torch.Tensor:
        obs = slds_emission(steps.x_prev, g["A"], g["b"], g["sd"], g.get("W"), self.noise_floor, self.emission_df)
        return obs.log_prob(steps.x_next.unsqueeze(-2))  # (S, D, Tm, K)

    def posterior(self, space: StateSpace, n_draws: int = 1, seed: int | None = 0) -> RegimePosterior:
        """Regime posterior of these demos' states (the fitted ones or new ones), averaged over draws of the globals.

        For each of ``n_draws`` draws of the globals: forward-backward per demo (exact marginals p(z_t | x) and
        p(z_t, z_{t+1} | x)) and one forward-filtering backward-sampling path. ``marginals`` and ``p_transition``
        (1 - sum_k p(z_t = k, z_{t+1} = k | x)) average over the draws; ``map_path`` is the Viterbi path under the
        posterior-mean globals. Frames follow the module docstring's convention: frames = 1..T-1.
        """
        self._check_fitted()
        if space.dim != self.dim_:
            raise ValueError(f"the SLDS was fitted on {self.dim_}-d states, these are {space.dim}-d")
        S = max(1, int(n_draws))
        rng = np.random.default_rng(seed)
        draws = self._draw_globals(S, rng)  # first, as in global_draws: draw s of the export is the one behind path s
        gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        steps = Steps.of(space, torch.float64)
        K = self.n_regimes
        post = regime_posterior(draws, self._mean_globals(), steps, self._loglik, gen, chain=self._chain,
                                substates=self._M)
        smoothed, stay, paths_t, best = post.smoothed, post.stay, post.paths, post.viterbi
        loglik = post.log_likelihood * S  # summed over draws, as the diagnostics below divide by S
        frames, out_paths, p_trans, map_path, marginals = [], [], [], [], []
        for i, n in enumerate(steps.lengths):
            frames.append(np.arange(1, n + 1))
            out_paths.append(paths_t[:, i, :n].numpy())
            p_trans.append((1.0 - stay[i, : n - 1]).clamp(0.0, 1.0).numpy())
            map_path.append(best[i, :n].numpy())
            marginals.append(smoothed[i, :n].numpy())
        diagnostics = {
            "model": self.name,
            "log_likelihood": (loglik / S).numpy(),
            "n_draws": S,
            "regimes_used_map": int(len(np.unique(np.concatenate(map_path)))),
        }
        return RegimePosterior(
            frames=frames,
            paths=out_paths,
            p_transition=p_trans,
            map_path=map_path,
            n_regimes=K,
            marginals=marginals,
            diagnostics=diagnostics,
        )
