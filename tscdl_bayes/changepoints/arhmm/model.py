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

This module holds the model and its guide side by side; the start and the SVI / NUTS drivers are in
:mod:`~tscdl_bayes.changepoints.arhmm.fit`, the draws of the globals and the regime posterior in
:mod:`~tscdl_bayes.changepoints.arhmm.export` (both mixins of :class:`ARHMM`).
"""

from __future__ import annotations

import math

import numpy as np
import pyro
import pyro.distributions as dist
import torch

from tscdl_bayes.changepoints.arhmm.emission import _safe_log, slds_emission
from tscdl_bayes.changepoints.arhmm.export import ARHMMExport
from tscdl_bayes.changepoints.arhmm.fit import ARHMMFit
from tscdl_bayes.changepoints.arhmm.init import RegimeInit
from tscdl_bayes.changepoints.arhmm.substates import expand_chain, expand_initial
from tscdl_bayes.changepoints.base import ChangepointModel
from tscdl_bayes.errors import OptionError
from tscdl_bayes.inference.stickbreaking import stick_breaking_weights as stick_breaking
from tscdl_bayes.params import Bool, Choice, Float, Int, Optional

__all__ = ["ARHMM"]


class ARHMM(ARHMMFit, ARHMMExport, ChangepointModel):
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
        over-segmentation of real recordings (docs/benchmarks.md, "Real recorded signals")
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
    warm_start : a jackknife fold runs one SVI restart from the full fit's parameters (``warm_start_from``), mapped
        into the fold's standardisation, instead of ``restarts`` from its own initialisations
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

    #: with the pause regime, the start gives it the steps it explains at least as well as their own motion regime
    #: does (``arhmm.init.relabel_with_rest``); the SLDS's start leaves the pause unused
    _rest_takes_stops = True

    param_specs = {
        "substates": Int(lo=1), "sub_alpha": Float(gt=0), "sub_kappa": Float(ge=0), "init_regime_dwell": Float(gt=1),
        "rest": Float(ge=0), "kappa_spread": Float(ge=0), "emission_df": Float(ge=0),
        "n_regimes": Int(lo=2), "noise": Choice("diag", "lowrank"), "noise_rank": Int(lo=1), "gamma": Float(gt=0),
        "alpha": Float(gt=0), "kappa": Float(ge=0), "a_scale": Float(gt=0), "b_scale": Float(gt=0),
        "noise_scale": Float(gt=0), "noise_spread": Float(gt=0), "noise_floor": Float(ge=0), "factor_scale": Float(gt=0),
        "inference": Choice("svi", "nuts"), "num_steps": Int(lo=1), "lr": Float(gt=0), "lr_final": Float(gt=0),
        "min_steps": Int(lo=0), "rtol": Float(ge=0), "restarts": Int(lo=1), "warm_start": Bool(), "init_dwell": Float(gt=0),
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
        warm_start: bool = True,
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
        self.warm_start = warm_start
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

    def _register_params(self, init: RegimeInit | None, dtype, values: dict | None = None) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Put the initial variational parameters (``values``, else those at ``init``) in Pyro's param store; return
        the whitening references."""
        values = dict(self._guide_init(init) if values is None else values)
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

    _POSITIVE = ("v_c1", "v_c0", "pi0_conc", "P_conc", "R_conc", "e_conc", "A_scale", "b_scale", "sd_scale", "W_scale",
                 "kappa_scale")
