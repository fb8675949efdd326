"""The paper's change points as a point estimate: a scikit-learn DP-GMM over stacked windows.

Algorithm 1, steps 4-8: stack x_bar(t) = (x(t+1), x(t), x(t-1)) for every demo into N, fit a DP-GMM to N (full
covariance by default: the x(t+1)-x(t) cross-covariance is what encodes the linear dynamics, Moldovan's duality,
Section III-A), and call t a change point when the component of N(t) differs from that of N(t+1) within the same
demo. Windows never cross demos (the original code's loop did; that bug is not reproduced).
"""

from __future__ import annotations

import time

import numpy as np

from tscdl_bayes.changepoints.base import ChangepointModel, RegimePosterior
from tscdl_bayes.inference.point_dpgmm import DPGMMSettings, fit_dpgmm
from tscdl_bayes.params import Bool, Choice, Float, Int, Optional
from tscdl_bayes.states import ColumnScaler, StateSpace, stack_windows, window_basis

__all__ = ["PointDPGMM"]


class PointDPGMM(ChangepointModel):
    """DP-GMM change points by ``BayesianGaussianMixture`` (the priors: :mod:`tscdl_bayes.inference.point_dpgmm`).

    Parameters
    ----------
    window, window_mode : the stacked window (paper: 3, ``centred``; original code: ``forward``)
    basis : ``difference`` (default) fits the mixture to (x(t), x(t)-x(t-1), x(t+1)-x(t)), ``raw`` to the stacked
        states as Algorithm 1 writes them; the same model family, but see ``states.window_basis`` for why the
        priors behave far better in the difference basis. Columns are standardised in either case.
    truncation : upper bound on the number of components (the original code used mean demo length / 45)
    alpha : DP concentration alpha0
    covariance_type : ``full`` (default), ``diag`` (the original code), ``tied`` or ``spherical``
    dof_extra, cov_prior_scale, mean_precision_prior : priors of the mixture (``inference/point_dpgmm.py``)
    reg_covar : variance added to every component's diagonal (in standardised units); it must stay below the
        squared step-to-step change that separates regimes, or the dynamics become invisible
    max_iter, n_init : variational EM iterations and restarts
    warm_start : a jackknife fold starts from the full fit's mixture (``warm_start_from``), mapped into the
        fold's own standardisation, instead of k-means++: its windows start with the responsibilities the full fit
        gave them, and the leave-one-out data differ from the full data by one demo, so the EM starts near its
        fixed point and needs a few iterations where a cold fit needs many (benchmarks/point_scale.py). It can only pull a fold towards the full fit, so the jackknife can look more
        stable than a cold one; ``False`` gives the paper's cold folds
    random_state : seed
    """

    name = "tscdl-point"
    param_specs = {
        "window": Int(lo=1), "window_mode": Choice("centred", "forward"), "basis": Choice("difference", "raw"),
        "truncation": Int(lo=1), "alpha": Float(gt=0), "covariance_type": Choice("full", "diag", "tied", "spherical"),
        "dof_extra": Float(gt=-1), "cov_prior_scale": Float(gt=0), "mean_precision_prior": Float(gt=0),
        "reg_covar": Float(ge=0), "max_iter": Int(lo=1), "n_init": Int(lo=1), "warm_start": Bool(),
        "random_state": Optional(Int(lo=0)),
    }

    def __init__(
        self,
        *,
        window: int = 3,
        window_mode: str = "centred",
        basis: str = "difference",
        truncation: int = 10,
        alpha: float = 1.0,
        covariance_type: str = "full",
        dof_extra: float = 0.0,
        cov_prior_scale: float = 0.1,
        mean_precision_prior: float = 1.0,
        reg_covar: float = 1e-4,
        max_iter: int = 500,
        n_init: int = 1,
        warm_start: bool = True,
        random_state: int | None = 0,
    ):
        self.window = window
        self.window_mode = window_mode
        self.basis = basis
        self.truncation = truncation
        self.alpha = alpha
        self.covariance_type = covariance_type
        self.dof_extra = dof_extra
        self.cov_prior_scale = cov_prior_scale
        self.mean_precision_prior = mean_precision_prior
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.n_init = n_init
        self.warm_start = warm_start
        self.random_state = random_state
        self._warm = None

    def _settings(self) -> DPGMMSettings:
        return DPGMMSettings(
            truncation=self.truncation,
            alpha=self.alpha,
            covariance_type=self.covariance_type,
            dof_extra=self.dof_extra,
            cov_prior_scale=self.cov_prior_scale,
            mean_precision_prior=self.mean_precision_prior,
            reg_covar=self.reg_covar,
            max_iter=self.max_iter,
            n_init=self.n_init,
        )

    def warm_start_from(self, fitted: "PointDPGMM") -> "PointDPGMM":
        """Start the next ``fit`` from ``fitted``'s mixture (a jackknife fold from the full fit), when
        ``warm_start`` is on; the fold still standardises and fits its own data."""
        if self.warm_start and getattr(fitted, "mixture_", None) is not None \
                and getattr(fitted, "window_stats_", None) is not None:
            self._warm = fitted
        return self

    def _warm_mixture(self, full: "PointDPGMM", space: StateSpace, win, Xs: np.ndarray):
        """``full``'s mixture in this fit's standardisation, or None when a demo is new to it or has another
        number of windows. The windows of one frame differ between the two fits by a per-column affine map (each
        fit standardises states and windows on its own demos), read off the shared frames' means and sds
        (``window_stats_``); under it, the first E-step gives every window the responsibilities the full fit
        gave it (``point_dpgmm.rescale_mixture``)."""
        from tscdl_bayes.inference.point_dpgmm import rescale_mixture

        stats = getattr(full, "window_stats_", None) or {}
        n, s1, s2 = 0, 0.0, 0.0
        for i, demo_id in enumerate(space.ids):
            if demo_id not in stats or stats[demo_id][0] != len(win.rows(i)):
                return None
            n, s1, s2 = n + stats[demo_id][0], s1 + stats[demo_id][1], s2 + stats[demo_id][2]
        if n == 0 or np.shape(s1) != (Xs.shape[1],):
            return None
        mean_g = s1 / n  # the full fit's standardised windows of these frames: their mean and sd per column
        sd_g = np.sqrt(np.maximum(s2 / n - mean_g**2, 0.0))
        sd_s = Xs.std(axis=0)
        scale = np.where((sd_g > 1e-9) & (sd_s > 1e-9), sd_s / np.maximum(sd_g, 1e-300), 1.0)
        shift = Xs.mean(axis=0) - scale * mean_g
        return rescale_mixture(full.mixture_, scale, shift)

    def fit(self, space: StateSpace) -> "PointDPGMM":
        start = time.perf_counter()
        win = stack_windows(space, self.window, self.window_mode)
        X = window_basis(win, self.basis)
        self.scaler_ = ColumnScaler.fit(X)
        warm, self._warm = self._warm, None
        Xs = self.scaler_.transform(X)
        init = None if warm is None else self._warm_mixture(warm, space, win, Xs)
        labels, gm, converged = fit_dpgmm(Xs, self._settings(), self.random_state, init=init)
        self.mixture_ = gm
        self.labels_ = labels
        # per demo: count, sum and sum of squares of its standardised windows (a fold's warm start reads the
        # standardisation of its frames off these; kept when the training data is not)
        self.window_stats_ = {}
        for i, demo_id in enumerate(space.ids):
            rows = Xs[win.rows(i)]
            self.window_stats_[demo_id] = (len(rows), rows.sum(axis=0), np.einsum("ij,ij->j", rows, rows))
        self.n_used_ = int(len(np.unique(labels)))
        self.converged_ = converged
        self.diagnostics_ = {
            "converged": converged,
            "n_components_used": self.n_used_,
            "truncation": min(self.truncation, len(win.X)),
            "n_iter": None if gm is None else int(gm.n_iter_),
            "lower_bound": None if gm is None else float(gm.lower_bound_),
            "warm_started": init is not None,
            "seconds": time.perf_counter() - start,
        }
        self._fit_windows = win
        return self

    def _labels_for(self, space: StateSpace):
        win = stack_windows(space, self.window, self.window_mode)
        same = self._fit_windows is not None and win.X.shape == self._fit_windows.X.shape and np.array_equal(
            win.X, self._fit_windows.X
        )
        if same:
            return win, self.labels_
        if self.mixture_ is None:
            return win, np.zeros(len(win.X), dtype=int)
        return win, self.mixture_.predict(self.scaler_.transform(window_basis(win, self.basis))).astype(int)

    def posterior(self, space: StateSpace, n_draws: int = 1, seed: int | None = 0) -> RegimePosterior:
        """The one-draw case: the hard assignment path per demo (``n_draws`` is ignored)."""
        win, labels = self._labels_for(space)
        frames, paths = [], []
        for i in range(len(space.states)):
            rows = win.rows(i)
            frames.append(win.t[rows])
            paths.append(labels[rows])
        return RegimePosterior.from_point_paths(
            frames, paths, n_regimes=self.truncation, diagnostics=dict(self.diagnostics_)
        )

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_fit_windows"] = None  # the training data is not part of the model
        return state
