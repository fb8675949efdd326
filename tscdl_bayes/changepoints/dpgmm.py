"""The paper's change-point mixture as a Pyro model: a truncated DP Gaussian mixture over stacked windows.

Algorithm 1, steps 4-8, with every quantity a posterior rather than a point:

1. stack x_bar(t) = (x(t+1), x(t), x(t-1)) per demo (``states.stack_windows``; windows never cross demos), in the
   ``difference`` basis by default (x(t), x(t)-x(t-1), x(t+1)-x(t); ``states.window_basis``), columns standardised;
2. a DP prior by truncated stick-breaking: beta_k ~ Beta(1, alpha), pi = SB(beta) (alpha fixed, or ~ Gamma);
3. K Gaussian components, mean mu_k ~ N(0, mean_scale^2 I) and covariance (``covariance``)

   - ``lowrank`` (default): W_k W_k^T + diag(sigma_k^2), W_k (d x r) ~ N(0, factor_scale^2), which keeps the
     x(t+1)-x(t) cross-covariance (the linear dynamics, Moldovan's duality, Section III-A) along r directions at a
     cost linear in d;
   - ``diagonal``: diag(sigma_k^2);  ``full``: diag(sigma_k) L_k L_k^T diag(sigma_k), L_k ~ LKJCholesky;

   with sigma_kj ~ LogNormal(log noise_scale, noise_sd) per column; ``noise = "shared"`` gives every component the
   same sigma_j (one site outside the component plate: one sensor noise for all regimes), so no component can
   widen its own diagonal to cover several segments;
4. z_n ~ Categorical(pi), x_bar_n ~ N(mu_{z_n}, Sigma_{z_n}); z is enumerated and summed out exactly
   (``config_enumerate`` + ``TraceEnum_ELBO``); the globals get a mean-field Normal guide (``AutoNormal`` on the
   model with z hidden by ``poutine.block``), or a point (``AutoDelta``, ``guide="map"``);
5. change points: t where z(t) != z(t+1) within a demo (step 8).

Tempering. Each frame appears in ``window`` overlapping rows, so the product of the rows' likelihoods counts its
evidence ``window`` times. The fit raises each row's marginal likelihood sum_k pi_k N(x_n | k) to the power
tau = 1/window (``tempering``), so N rows weigh as much as the N frames they are built from. The model this
defines per row is p(z_n | x_n, globals) p(x_n | globals)^tau: its marginal is what the fit uses, and its
conditional is the ordinary Bayes rule, so given a draw of the globals the regime posterior is
p_s(z_n = k | x_bar_n) = pi_k N(x_n | k) / sum_j pi_j N(x_n | j), untempered. The power is a statement about how
much evidence the rows hold about the globals, fixed by the window length, not a calibration knob. Which frame a
change point between two windows stands for is a separate question (the straddle term of
``transitions/stage.py``; ``RegimePosterior.straddle``).

Resolution and pooled noise. On noise-free rows a constant-velocity reach lies on a line (rank 1), so a component
with its own sigma_k can shrink it to the jitter: each row's log-likelihood grows like -log sigma_k without bound
and the ELBO never settles. The few windows at a transition that lie off every line (on the synthetic task three:
the short landing step, the dwell, the departure) then cost ~1/sigma_k^2 in any tight regime, and one broad
component with a large sigma takes all of them: each transition is entered and left, two change points three
frames apart, which ``posterior.min_gap`` (3) does not merge. Two options act on it (both off by default):

- ``noise_floor``: an sd added in quadrature to every sigma_k, so a regime's likelihood is bounded and the
  noise-free fit settles (0.1 is a tenth of each standardised column's spread, the width tscdl-point's covariance
  prior gives its components, ``cov_prior_scale``); the broad component still wins some transitions;
- ``noise = "pooled"``: sigma_kj ~ LogNormal(log sigma_pool_j, pool_sd), sigma_pool ~ the noise prior, so the
  components' sds vary around one level and no component is free to be many times broader than the regimes: the
  off-line windows join a neighbouring regime. Like ``shared`` it costs F1 under control and sensor noise.

Neither removes the other optimum that makes the step count a budget: under sensor noise a fit run longer
collapses to two components with a higher ELBO, with or without the floor. Measured on the tuning seeds
(benchmarks/dpgmm_tuning.py, docs/experiments-dpgmm.md).

Defaults, chosen on the tuning seeds of ``benchmarks/synthetic_conditions.py`` (``TUNING_SEEDS``; the benchmarks
report only the held-out seeds): rank 1 (a line per regime: constant-velocity segments; rank 2 lets one component
span two segments that meet at a corner), sigma ~ LogNormal(log 0.17, 1.5). With the narrower noise_sd 0.5, sensor
noise (d2 = 0.25) lets one broad component explain all four reaches better than four narrow ones: on tuning seeds
3 and 8 the collapsed fit had the best ELBO of the restarts (-812 against -826 and -840) and a start from the true
segmentation scored worse (-856), so more restarts or a better ranking of them could not help; the prior was the
cause (narrow sigma is cheap only when noise is small). 3 restarts of at most 400 steps, k-means start at the DP
prior's expected number of clusters.

Given a draw of the globals the z's are conditionally independent, so the posterior over regime paths is exact
per draw: p_s(z_n = k | x_bar_n) by Bayes' rule, and a path draw is one categorical draw per row (vectorised and
exact; what ``infer_discrete`` at temperature 1 samples, without the Pyro round trip). ``p_transition`` averages
1 - sum_k p_s(z_t = k) p_s(z_{t+1} = k) over the draws of the globals: exact per draw given the globals, averaged
over the mean-field posterior of the globals.

The Pyro model itself and one restart of its fit are in :mod:`tscdl_bayes.changepoints.dpgmm_model`; its building
blocks (component priors, the vectorised component log-likelihoods, initialisation from labels) in
:mod:`tscdl_bayes.inference.mixture_components`, shared with the nested transition-state mixture
(``transitions/nested_mixture.py``).
"""

from __future__ import annotations

import time

import numpy as np
import torch

from tscdl_bayes.changepoints.base import ChangepointModel, RegimePosterior
from tscdl_bayes.changepoints.dpgmm_model import fit_restart
from tscdl_bayes.errors import InputError
from tscdl_bayes.inference.mixture_components import COVARIANCES, DTYPE, ComponentPrior, component_log_prob, fast_float
from tscdl_bayes.inference.stickbreaking import (
    dp_expected_clusters,
    expected_occupied_components,
    stick_breaking_log_weights,
)
from tscdl_bayes.inference.svi import GuidePosterior, best_of
from tscdl_bayes.params import Bool, Choice, Float, Int, OneOf, Optional, Pair
from tscdl_bayes.states import ColumnScaler, StateSpace, stack_windows, window_basis

__all__ = ["BayesDPGMM"]


#: What a fit that stopped at ``num_steps`` means for this model (measured: docs/models.md, "The SVI step count is a
#: budget"). On the synthetic task's tuning seeds a fit run to 1000 steps reaches a higher ELBO than the preset's 400 and segments
#: sensor-noise data worse (F1 0.98 -> 0.79, worst decile 0.96 -> 0.31): the step count is part of the estimator.
_BUDGET_NOTE = ("for bayes-dpgmm the step count is a budget, not a settled fit: longer fits reach a higher ELBO but "
                "segment noisy data worse (docs/models.md, 'The SVI step count is a budget'); raise num_steps to check "
                "a fit, not by default")


class BayesDPGMM(ChangepointModel):
    """Pyro DP Gaussian mixture over stacked windows (Algorithm 1, steps 4-8; see the module docstring).

    Parameters
    ----------
    window, window_mode, basis : the stacked window (paper: 3, ``centred``) and the coordinates it is fitted in
        (``difference`` or ``raw``, ``states.window_basis``); columns are standardised either way
    truncation : K, the number of stick-breaking components (an upper bound; unused ones keep ~zero weight)
    alpha : DP concentration alpha0 (fixed), or the starting point when ``alpha_prior`` is given
    alpha_prior : (shape, rate) of a Gamma prior on alpha; ``None`` keeps alpha fixed
    covariance, rank : ``lowrank`` with ``rank`` factors (default), ``diagonal`` or ``full``
    mean_scale, noise_scale, noise_sd, factor_scale, lkj : component priors (``ComponentPrior``), standardised units
    noise : ``component`` (default: sigma_k per component) or ``shared`` (one sigma for all components; its fit
        settles where the default's keeps climbing, docs/experiments.md "bayes-dpgmm at its optimum") or
        ``pooled`` (sigma_kj ~ LogNormal(log sigma_pool_j, pool_sd), sigma_pool ~ the noise prior: components'
        sds vary around a common level, so no component is much broader or tighter than the others)
    noise_floor : an sd added in quadrature to every component's residual sd (variance sigma^2 + noise_floor^2),
        standardised units: the resolution of the model (module docstring, "Resolution and pooled noise"); 0 (the
        default) lets sigma shrink to ``jitter``
    tempering : power tau of each row's marginal likelihood sum_k pi_k N(x_n | k) in the fit (``poutine.scale`` on
        the data plate); ``"window"`` (default) = 1/window, since each frame appears in ``window`` overlapping rows
        and the product over rows counts its evidence that many times (module docstring, "Tempering"); ``None`` = 1.
        The regime posterior given the globals is the exact Bayes rule, p_s(z_n = k) proportional to
        pi_k N(x_n | k): the tempered model is p(z_n | x_n, globals) p(x_n | globals)^tau, whose marginal is what the
        fit uses and whose conditional is that rule, so one model gives both
    guide : ``normal`` (AutoNormal, mean field) or ``map`` (AutoDelta)
    init : ``kmeans`` (k-means++ on the rows) or ``sklearn`` (the point-estimate DP-GMM's labels)
    init_components : clusters of the k-means start; ``None``: the DP prior's expected count for N rows, varied by
        +1, -1, +2, ... over the restarts
    num_steps, lr, lr_final, tol, min_steps : the SVI run (``inference.svi.run_svi``)
    restarts : independent initialisations; the best final ELBO is kept (``inference.svi.best_of``)
    subsample_size : rows per SVI step (the data plate is subsampled and rescaled); ``None`` uses all rows
    init_scale : initial sd of the mean-field guide (unconstrained space)
    jitter : variance floor added to every component's diagonal (standardised units)
    scale_rows : z-score the rows' columns before the priors apply (default: the priors are in standardised units);
        ``False`` fits the rows as given, for data already in the priors' units (simulation-based calibration draws
        its data sets from these priors, and z-scoring them would fit under other priors than they came from)
    jit : compile the ELBO (``JitTraceEnum_ELBO``; several times faster per step on small data)
    progress : progress bars (``None``: only on a terminal)
    random_state : seed of the fit
    """

    name = "bayes-dpgmm"
    param_specs = {
        "window": Int(lo=1), "window_mode": Choice("centred", "forward"), "basis": Choice("difference", "raw"),
        "truncation": Int(lo=1), "alpha": Float(gt=0), "alpha_prior": Optional(Pair(Float(gt=0))),
        "covariance": Choice(*COVARIANCES), "rank": Int(lo=1), "mean_scale": Float(gt=0), "noise_scale": Float(gt=0),
        "noise_sd": Float(gt=0), "noise": Choice("component", "shared", "pooled"),
        "pool_sd": Float(gt=0), "noise_floor": Float(ge=0),
        "factor_scale": Float(gt=0),
        "lkj": Float(gt=0), "tempering": Optional(OneOf(Float(gt=0, le=1), Choice("window"))),
        "guide": Choice("normal", "map"), "init": Choice("kmeans", "sklearn"), "init_components": Optional(Int(lo=1)),
        "num_steps": Int(lo=1), "lr": Float(gt=0), "lr_final": Float(gt=0), "tol": Float(ge=0), "min_steps": Int(lo=0),
        "restarts": Int(lo=1), "subsample_size": Optional(Int(lo=0)), "init_scale": Float(gt=0), "jitter": Float(ge=0),
        "scale_rows": Bool(), "jit": Bool(), "progress": Optional(Bool()), "random_state": Optional(Int(lo=0)),
    }

    def __init__(
        self,
        *,
        window: int = 3,
        window_mode: str = "centred",
        basis: str = "difference",
        truncation: int = 10,
        alpha: float = 1.0,
        alpha_prior: tuple[float, float] | None = None,
        covariance: str = "lowrank",
        rank: int = 1,
        mean_scale: float = 1.0,
        noise_scale: float = 0.17,
        noise_sd: float = 1.5,
        noise: str = "component",
        pool_sd: float = 0.3,
        noise_floor: float = 0.0,
        factor_scale: float = 1.0,
        lkj: float = 1.0,
        tempering: float | str | None = "window",
        guide: str = "normal",
        init: str = "kmeans",
        init_components: int | None = None,
        num_steps: int = 400,
        lr: float = 0.05,
        lr_final: float = 0.005,
        tol: float = 1e-3,
        min_steps: int = 100,
        restarts: int = 3,
        subsample_size: int | None = 2048,
        init_scale: float = 0.01,
        jitter: float = 1e-6,
        scale_rows: bool = True,
        jit: bool = True,
        progress: bool | None = False,
        random_state: int | None = 0,
    ):
        self.window = window
        self.window_mode = window_mode
        self.basis = basis
        self.truncation = truncation
        self.alpha = alpha
        self.alpha_prior = alpha_prior
        self.covariance = covariance
        self.rank = rank
        self.mean_scale = mean_scale
        self.noise_scale = noise_scale
        self.noise_sd = noise_sd
        self.noise = noise
        self.pool_sd = pool_sd
        self.noise_floor = noise_floor
        self.factor_scale = factor_scale
        self.lkj = lkj
        self.tempering = tempering
        self.guide = guide
        self.init = init
        self.init_components = init_components
        self.num_steps = num_steps
        self.lr = lr
        self.lr_final = lr_final
        self.tol = tol
        self.min_steps = min_steps
        self.restarts = restarts
        self.subsample_size = subsample_size
        self.init_scale = init_scale
        self.jitter = jitter
        self.scale_rows = scale_rows
        self.jit = jit
        self.progress = progress
        self.random_state = random_state

    # -- data ----------------------------------------------------------------------------------------------------------
    def _rows(self, space: StateSpace):
        win = stack_windows(space, self.window, self.window_mode)
        return win, window_basis(win, self.basis)

    def _power(self, name: str) -> float:
        value = getattr(self, name)
        if value is None:
            return 1.0
        if value == "window":
            return 1.0 / float(self.window)
        value = float(value)
        if not 0.0 < value <= 1.0:
            raise InputError(name, f"must be in (0, 1], 'window' or None, got {getattr(self, name)!r}")
        return value

    def _tempering(self) -> float:
        return self._power("tempering")

    def _check(self):
        if self.guide not in ("normal", "map"):
            raise InputError("guide", f"unknown guide {self.guide!r}", "use normal or map")
        if self.noise not in ("component", "shared", "pooled"):
            raise InputError("noise", f"unknown noise {self.noise!r}", "use component, shared or pooled")
        if not float(self.noise_floor) >= 0.0:
            raise InputError("noise_floor", f"must be >= 0, got {self.noise_floor}", "0 turns the floor off")
        if self.init not in ("kmeans", "sklearn"):
            raise InputError("init", f"unknown init {self.init!r}", "use kmeans or sklearn")
        if int(self.truncation) < 1:
            raise InputError("truncation", f"must be at least 1, got {self.truncation}")

    # -- fit -----------------------------------------------------------------------------------------------------------
    def fit(self, space: StateSpace) -> "BayesDPGMM":
        """Fit the globals by SVI (best of ``restarts``); keeps a self-contained copy of the guide in ``guide_``."""
        self._check()
        start = time.perf_counter()
        win, X = self._rows(space)
        N, d = X.shape
        self.scaler_ = ColumnScaler.fit(X) if self.scale_rows else ColumnScaler(np.zeros(d), np.ones(d))
        Xs = self.scaler_.transform(X)
        K = int(max(1, min(self.truncation, N)))
        self.truncation_ = K
        self.n_features_ = d
        self.prior_ = ComponentPrior(
            dim=d, covariance=self.covariance, rank=self.rank, mean_scale=self.mean_scale,
            noise_scale=self.noise_scale, noise_sd=self.noise_sd, factor_scale=self.factor_scale, lkj=self.lkj,
            noise_floor=self.noise_floor, jitter=self.jitter,
        )
        sub = self.subsample_size if self.subsample_size and self.subsample_size < N else None
        tau = self._tempering()
        alpha_prior = tuple(self.alpha_prior) if self.alpha_prior is not None else None
        k0 = self.init_components or int(np.clip(round(dp_expected_clusters(self.alpha, N)), 2, K))
        sk_labels = self._sklearn_labels(Xs) if self.init == "sklearn" else None
        best, fits = best_of(fit_restart, self.restarts, self.random_state, desc="bayes-dpgmm",
                             hint=_BUDGET_NOTE, args=(self, Xs, K, k0, sk_labels, sub, tau, alpha_prior))
        guides: dict[int, GuidePosterior] = {f.seed: f.state for f in fits}
        Xt = torch.as_tensor(Xs, dtype=DTYPE)
        self.guide_ = guides[best.seed]
        self.converged_ = bool(best.converged)
        med = self.guide_.median()
        self.weights_ = torch.exp(self._log_weights(med)).numpy()
        resp = torch.exp(self._log_resp(Xt, med))
        self.n_components_used_ = float(expected_occupied_components(resp))
        self.diagnostics_ = {
            "elbo": [[-float(v) for v in f.losses] for f in fits],
            "converged": self.converged_,
            "steps": int(best.steps),
            "seconds": time.perf_counter() - start,
            "restart": int(next(i for i, f in enumerate(fits) if f is best)),
            "restart_seconds": [float(f.seconds) for f in fits],
            "final_elbo": -float(best.final_loss),
            "n_rows": int(N),
            "n_features": int(d),
            "truncation": K,
            "n_components_used": self.n_components_used_,
            "weights": self.weights_.tolist(),
            "tempering": tau,
            "subsample_size": sub,
        }
        if not self.converged_:
            self.diagnostics_["convergence_note"] = _BUDGET_NOTE
        if len(fits) > 1:  # agreement between restarts: ARI of their MAP assignments (shown by report/inspect.py)
            from sklearn.metrics import adjusted_rand_score

            with torch.no_grad():
                maps = [self._log_resp(Xt, guides[f.seed].median()).argmax(-1).numpy() for f in fits]
            self.diagnostics_["restart_ari"] = [[float(adjusted_rand_score(a, b)) for b in maps] for a in maps]
            self.diagnostics_["restart_change_f1"] = self._change_agreement(win, maps, len(space.states))
        return self

    def _change_agreement(self, win, maps: list[np.ndarray], n_demos: int) -> list[list[float]]:
        """Boundary F1 (within +-window frames) between the restarts' MAP change points: restarts that label the
        same segments differently (two reaches with one velocity in one component or two) agree here and not in
        the ARI."""
        from tscdl_bayes.metrics import boundary_scores_many

        def changes(m):
            out = []
            for i in range(n_demos):
                rows = win.rows(i)
                out.append(win.t[rows][:-1][m[rows][:-1] != m[rows][1:]])
            return out

        cps = [changes(m) for m in maps]
        return [[float(boundary_scores_many(a, b, int(self.window)).f1) for b in cps] for a in cps]

    def _sklearn_labels(self, Xs: np.ndarray) -> np.ndarray:
        from tscdl_bayes.inference.point_dpgmm import DPGMMSettings, fit_dpgmm

        settings = DPGMMSettings(truncation=self.truncation, alpha=self.alpha, covariance_type="diag", dof_extra=0.0)
        labels, _, _ = fit_dpgmm(Xs, settings, self.random_state)
        return labels

    # -- posterior -----------------------------------------------------------------------------------------------------
    def _log_weights(self, g: dict[str, torch.Tensor]) -> torch.Tensor:
        if self.truncation_ == 1:
            return torch.zeros(g["mu"].shape[:-2] + (1,), dtype=DTYPE)
        return stick_breaking_log_weights(g["beta"])  # (*B, K)

    def _log_resp(self, X: torch.Tensor, g: dict[str, torch.Tensor]) -> torch.Tensor:
        """log p(z_n = k | x_n, globals) for a batch of draws of the globals (leading axes B, possibly none):
        (*B, N, K). The draws share one (N x d)(d x B K r) product, so a chunk of draws costs about one."""
        comps = {k: g[k] for k in ("mu", "sigma", "W", "L") if k in g}
        if self.noise == "shared":  # (*B, d) -> (*B, K, d)
            comps["sigma"] = comps["sigma"][..., None, :].expand(g["mu"].shape)
        ll = component_log_prob(X, comps, self.prior_)  # (*B, K, N)
        ll = ll.transpose(-1, -2) + self._log_weights(g)[..., None, :]
        return torch.log_softmax(ll, dim=-1)

    def _require_fit(self):
        if not hasattr(self, "guide_"):
            raise RuntimeError("BayesDPGMM.posterior() needs fit() first")

    def posterior(self, space: StateSpace, n_draws: int = 1, seed: int | None = 0) -> RegimePosterior:
        """Regime posterior for these demos' states (the fitted ones or new ones), ``n_draws`` draws of the globals.

        For draw s of the globals: p_s(z_n = k) exactly, one sampled path (a categorical draw per row, independent
        given the globals), and 1 - sum_k p_s(z_t = k) p_s(z_{t+1} = k) per consecutive pair; ``p_transition`` and
        ``marginals`` average over draws, ``map_path`` is the argmax of the averaged marginals.
        """
        self._require_fit()
        win, X = self._rows(space)
        if X.shape[1] != self.n_features_:
            raise InputError(
                "states", f"the model was fitted on {self.n_features_} window columns, these demos give {X.shape[1]}"
            )
        Xt = torch.as_tensor(self.scaler_.transform(X), dtype=DTYPE)
        S = max(1, int(n_draws))
        gen = torch.Generator().manual_seed(int(np.random.SeedSequence(seed).generate_state(1)[0]))
        draws = self.guide_.sample(S, generator=gen)
        N, K = Xt.shape[0], self.truncation_
        same_demo = torch.as_tensor(win.demo[:-1] == win.demo[1:])
        marg = torch.zeros(N, K, dtype=DTYPE)
        p_tr = torch.zeros(N - 1, dtype=DTYPE)
        paths = np.zeros((S, N), dtype=np.int64)
        chunk = int(max(1, min(S, 8_000_000 // max(1, K * N))))  # draws per batched product (~64 MB each)
        with fast_float():
            for s0 in range(0, S, chunk):
                p_chunk = torch.exp(self._log_resp(Xt, {k: v[s0 : s0 + chunk] for k, v in draws.items()}))
                for j, p in enumerate(p_chunk):
                    marg += p
                    p_tr += 1.0 - (p[:-1] * p[1:]).sum(-1)
                    paths[s0 + j] = torch.multinomial(p, 1, replacement=True, generator=gen)[:, 0].numpy()
        marg = (marg / S).numpy()
        p_tr = (p_tr / S).clamp(0.0, 1.0).numpy()
        frames, path_list, ptr_list, map_list, marg_list = [], [], [], [], []
        for i in range(len(space.states)):
            rows = win.rows(i)
            frames.append(win.t[rows])
            path_list.append(paths[:, rows])
            inner = rows[:-1]
            ptr_list.append(np.where(same_demo.numpy()[inner], p_tr[inner], 0.0) if len(rows) > 1 else np.zeros(0))
            map_list.append(np.argmax(marg[rows], axis=1))
            marg_list.append(marg[rows])
        diag = dict(self.diagnostics_)
        diag["n_draws"] = S
        diag["path_sampler"] = "exact categorical per row given each draw of the globals"
        offsets = win.offsets
        return RegimePosterior(
            frames=frames, paths=path_list, p_transition=ptr_list, map_path=map_list, n_regimes=K,
            marginals=marg_list, diagnostics=diag,
            straddle=tuple(range(int(offsets.min()) + 1, int(offsets.max()) + 1)) or (0,),
        )

    def global_draws(self, n_draws: int = 100, seed: int | None = 0) -> dict[str, tuple[np.ndarray, tuple[str, ...]]]:
        """Draws of the globals for ArviZ, in the standardised window coordinates the mixture is fitted in.

        ``weights`` (component), ``beta`` (stick), ``mu`` / ``sigma`` (component, feature), ``W`` (component, feature,
        rank) or ``L`` (component, feature, feature2), and ``alpha`` when it is learned. ``feature_mean`` /
        ``feature_scale`` in ``scaler_`` map the features back to the window basis.
        """
        self._require_fit()
        gen = torch.Generator().manual_seed(int(np.random.SeedSequence(seed).generate_state(1)[0]))
        draws = self.guide_.sample(max(1, int(n_draws)), generator=gen)
        out = {"weights": (torch.exp(self._log_weights(draws)).numpy(), ("component",))}
        dims = {
            "beta": ("stick",), "mu": ("component", "feature"), "sigma": ("component", "feature"),
            "W": ("component", "feature", "rank"), "L": ("component", "feature", "feature2"), "alpha": (),
        }
        if self.noise == "shared":
            dims["sigma"] = ("feature",)
        dims["sigma_pool"] = ("feature",)
        for name, value in draws.items():
            out[name] = (value.numpy(), dims[name])
        return out
