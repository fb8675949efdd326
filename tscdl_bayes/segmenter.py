"""Segmenters: one pipeline, interchangeable change-point models (Algorithm 1 end to end).

``Segmenter`` composes the stages — states (:mod:`states`), a change-point model (:mod:`changepoints`), the shared
transition-state stage (:mod:`transitions.stage`) and optionally the jackknife (:mod:`transitions.jackknife`). It
keeps the scikit-learn / ruptures estimator contract: explicit keyword parameters (one ``get_params``,
:class:`tscdl_bayes.params.Parameterised`), ``fit(demos)`` returns ``self`` with the :class:`SegmentationResult` on
``result_``, ``fit_predict(demos)`` returns the result, and ``predict(new_demos)`` segments demonstrations the fit
has not seen, without refitting (``tscdl segment``; ``save`` / :func:`load_fitted` keep a fit for it).

``TSCDL`` is the paper's point estimate with flat parameters; ``BayesianTSC``, ``ARHMMTSC`` and ``SLDSTSC`` put
the Pyro models in the change-point slot. Their defaults are the named models of :mod:`tscdl_bayes.catalog`, the
same table the presets of those names start from. Presets build segmenters; segmenters never read presets.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from tscdl_bayes.catalog import MODEL_DEFAULTS
from tscdl_bayes.changepoints.base import ChangepointModel
from tscdl_bayes.changepoints.point import PointDPGMM
from tscdl_bayes.data.demo import Demonstration, DemoSet
from tscdl_bayes.draws import posterior_draws
from tscdl_bayes.errors import InputError
from tscdl_bayes.fitfile import read_fit, write_fit
from tscdl_bayes.params import Anything, Bool, Choice, Float, Int, Optional, Parameterised, Str
from tscdl_bayes.result import SegmentationResult
from tscdl_bayes.states import build_states
from tscdl_bayes.transitions.candidates import collect_candidates
from tscdl_bayes.transitions.clustering import PointNestedClusterer, TransitionClusterer
from tscdl_bayes.transitions.jackknife import attach_windows, data_key, jackknife_windows, run_jackknife
from tscdl_bayes.transitions.stage import StageSettings, summarise, transition_stage

__all__ = ["Segmenter", "TSCDL", "BayesianTSC", "ARHMMTSC", "SLDSTSC", "load_fitted", "posterior_draws"]


def _with_seed(component: Any, seed: int | None, progress: bool | None = None) -> Any:
    """A fresh copy of ``component`` whose ``random_state`` is the segmenter's seed (when it has one), showing
    progress bars when the segmenter asks for them."""
    comp = component.clone() if hasattr(component, "clone") else copy.deepcopy(component)
    if hasattr(comp, "random_state"):
        comp.random_state = seed
    if progress is not None and hasattr(comp, "progress"):
        comp.progress = progress
    return comp


def _as_demoset(demos) -> DemoSet:
    if isinstance(demos, DemoSet):
        return demos
    if isinstance(demos, Demonstration):
        return DemoSet([demos])
    return DemoSet(list(demos))


class Segmenter(Parameterised):
    """TSC with any change-point model and transition clusterer (explicit keywords, as scikit-learn).

    Parameters
    ----------
    changepoints : ChangepointModel
        The change-point stage (``PointDPGMM``, ``BayesDPGMM``, ``ARHMM``, ``SLDS``).
    clusterer : TransitionClusterer
        The nested transition-state clustering (``PointNestedClusterer`` or ``BayesNestedClusterer``).
    modality : "K", "Z" or "K+Z"
    standardize : z-score every state dimension over all demos before modelling
    rho : pruning factor; a cluster reached by a weighted fraction <= rho of demos is pruned (Section IV-D)
    pruning_level : "inner" (the paper) or "outer" (the original code)
    weights : "auto" (demos.csv / skill weights, else equal), "equal", "skill" or "duration"
    n_draws : joint posterior draws of the regime paths (1 for a point estimate)
    interval : mass of the credible intervals of transition times (0.9 = 90%)
    min_p : Bayesian transitions with P(exists) below this are not reported
    event_method : how draws' times are grouped into events ("kmeans"; "exclusive", which also merges runs of
        neighbouring groups in which no draw has two; or "dpgmm"; see transitions/events.py)
    min_gap : change points of one draw closer than this many frames are one transition (the last of them);
        0 keeps the paper's raw rule (see transitions/candidates.py)
    fit_draws : the transition-state mixture is fitted on the candidates of this many evenly spaced draws (0: all)
    jackknife : also run the leave-one-out jackknife (Section IV-B)
    jackknife_method, alpha4 : temporal clustering of the jackknife's transitions (paper: DP-GMM, alpha4)
    random_state : one seed for every stage
    name : model name in reports (default: the change-point model's)
    progress : show progress bars (None: only on a terminal)
    """

    param_specs = {
        "changepoints": Anything(), "clusterer": Anything(), "modality": Choice("K", "Z", "K+Z"),
        "standardize": Bool(), "rho": Float(ge=0, lt=1), "pruning_level": Choice("inner", "outer"),
        "weights": Choice("auto", "equal", "skill", "duration"), "n_draws": Int(lo=1), "interval": Float(gt=0, lt=1),
        "min_p": Float(ge=0, le=1), "event_method": Choice("kmeans", "exclusive", "dpgmm"), "min_gap": Int(lo=0),
        "fit_draws": Int(lo=0), "jackknife": Bool(),
        "jackknife_method": Choice("dpgmm", "kmeans"), "alpha4": Float(gt=0), "random_state": Optional(Int(lo=0)),
        "name": Optional(Str()), "progress": Optional(Bool()),
    }

    def __init__(
        self,
        *,
        changepoints: ChangepointModel,
        clusterer: TransitionClusterer | None = None,
        modality: str = "K",
        standardize: bool = True,
        rho: float = 0.5,
        pruning_level: str = "inner",
        weights: str = "auto",
        n_draws: int = 1,
        interval: float = 0.9,
        min_p: float = 0.05,
        event_method: str = "kmeans",
        min_gap: int = 0,
        fit_draws: int = 25,
        jackknife: bool = False,
        jackknife_method: str = "dpgmm",
        alpha4: float = 1.0,
        random_state: int | None = 0,
        name: str | None = None,
        progress: bool | None = None,
    ):
        self.changepoints = changepoints
        self.clusterer = clusterer if clusterer is not None else PointNestedClusterer()
        self.modality = modality
        self.standardize = standardize
        self.rho = rho
        self.pruning_level = pruning_level
        self.weights = weights
        self.n_draws = n_draws
        self.interval = interval
        self.min_p = min_p
        self.event_method = event_method
        self.min_gap = min_gap
        self.fit_draws = fit_draws
        self.jackknife = jackknife
        self.jackknife_method = jackknife_method
        self.alpha4 = alpha4
        self.random_state = random_state
        self.name = name
        self.progress = progress

    # -- parameters -------------------------------------------------------------------------------------------------
    def settings(self) -> dict[str, Any]:
        """Every setting, components included, as plain data (what summary.json records)."""
        return self.get_params(deep=True)

    @property
    def model_name(self) -> str:
        return self.name or getattr(self.changepoints, "name", type(self.changepoints).__name__)

    def _stage_settings(self) -> StageSettings:
        return StageSettings(
            rho=self.rho, level=self.pruning_level, interval=self.interval, min_p=self.min_p,
            event_method=self.event_method, min_gap=self.min_gap,
            fit_draws=self.fit_draws,
        )

    # -- fitting ------------------------------------------------------------------------------------------------------
    def _fit_core(self, demos: DemoSet, warm: ChangepointModel | None = None) -> tuple[SegmentationResult, dict[str, Any]]:
        t0 = time.perf_counter()
        space = build_states(demos, self.modality, standardize=self.standardize)
        weights = demos.weights(self.weights)
        t1 = time.perf_counter()
        cp = _with_seed(self.changepoints, self.random_state, self.progress)
        if warm is not None and hasattr(cp, "warm_start_from"):  # a jackknife fold starts from the full fit
            cp.warm_start_from(warm)
        cp.fit(space)
        posterior = cp.posterior(space, n_draws=int(self.n_draws), seed=self.random_state)
        t2 = time.perf_counter()
        clusterer = _with_seed(self.clusterer, self.random_state, self.progress)
        stage = transition_stage(posterior, space, clusterer, weights, self._stage_settings(), seed=self.random_state)
        t3 = time.perf_counter()
        result = SegmentationResult(
            model=self.model_name,
            settings=self.settings(),
            seed=self.random_state,
            demo_ids=list(demos.ids),
            n_frames=[int(n) for n in demos.n_frames],
            transitions=stage.transitions,
            clusters=stage.clusters,
            p_transition={d: posterior.frame_p_transition(i, n) for i, (d, n) in enumerate(zip(demos.ids, demos.n_frames))},
            regimes={d: posterior.frame_regimes(i, n) for i, (d, n) in enumerate(zip(demos.ids, demos.n_frames))},
            n_draws=posterior.n_draws,
            diagnostics={
                "changepoints": getattr(cp, "diagnostics_", {}),
                "transitions": stage.diagnostics,
                "n_regimes_used": int(len(np.unique(np.concatenate(posterior.map_path)))),
            },
            timings={"states": t1 - t0, "changepoints": t2 - t1, "transitions": t3 - t2},
        )
        fitted = {"space": space, "changepoints": cp, "clusterer": clusterer, "posterior": posterior, "stage": stage,
                  "weights": weights}
        return result, fitted

    def fit(self, demos, *, checkpoint_dir: str | Path | None = None) -> "Segmenter":
        """Segment ``demos`` (a DemoSet or a list of Demonstrations); returns ``self``, the SegmentationResult is
        ``self.result_``.

        With ``jackknife=True`` the leave-one-out runs are saved under ``checkpoint_dir`` as they finish.
        """
        self.check_params()
        demos = _as_demoset(demos)
        start = time.perf_counter()
        result, fitted = self._fit_core(demos)
        self.space_ = fitted["space"]
        self.changepoints_ = fitted["changepoints"]
        self.clusterer_ = fitted["clusterer"]
        self.posterior_ = fitted["posterior"]
        self.stage_ = fitted["stage"]
        self.survivors_ = {c.id for c in result.clusters if c.survives}
        self.columns_ = tuple(demos.columns)
        self.n_visual_ = demos.n_visual
        if result.is_bayesian:
            result.draws = posterior_draws(fitted, result.n_draws, seed=self.random_state or 0)
        if self.jackknife:
            if len(demos) < 3:
                raise InputError(demos.root or "demos", f"the jackknife needs at least 3 demos, got {len(demos)}",
                                 "add demos or run without --jackknife")
            t = time.perf_counter()
            # progress bars change nothing that a leave-one-out run computes, so they are not part of the key
            key = data_key(demos, {k: v for k, v in self.settings().items() if k != "progress"})
            full = self.changepoints_
            runs = run_jackknife(demos, lambda ds: self._fit_core(ds, warm=full)[0], checkpoint_dir=checkpoint_dir, key=key,
                                 progress=self.progress)
            windows = jackknife_windows(demos, runs, method=self.jackknife_method, alpha4=self.alpha4,
                                        seed=self.random_state or 0)
            attach_windows(result.transitions, windows)
            result.jackknife = windows
            result.timings["jackknife"] = time.perf_counter() - t
        result.timings["total"] = time.perf_counter() - start
        self.result_ = result
        return self

    def fit_predict(self, demos, *, checkpoint_dir: str | Path | None = None) -> SegmentationResult:
        """``fit(demos)`` and return its SegmentationResult."""
        return self.fit(demos, checkpoint_dir=checkpoint_dir).result_

    # -- new demonstrations ------------------------------------------------------------------------------------------
    def predict(self, demos) -> SegmentationResult:
        """Segment demonstrations that were not in the fit with the fitted model (no refitting).

        Regimes and transition probabilities come from the fitted change-point model; transition states are
        assigned to the fitted clusters and kept when that cluster survived pruning in the fit.
        """
        if not hasattr(self, "changepoints_"):
            raise RuntimeError("predict() needs a fitted segmenter; call fit() first")
        demos = _as_demoset(demos)
        if "K" in self.modality and tuple(demos.columns) != self.columns_:
            fit_cols, new_cols = list(self.columns_), list(demos.columns)
            missing = [c for c in fit_cols if c not in new_cols]
            extra = [c for c in new_cols if c not in fit_cols]
            detail = "; ".join(
                part for part in (f"missing {missing[:8]}" if missing else "", f"unexpected {extra[:8]}" if extra else "",
                                  "same names in another order" if not missing and not extra else "") if part
            )
            raise InputError(demos.root or "demos", f"kinematic columns differ from the fit ({detail})",
                             "segment demos recorded with the same columns as the fitted ones")
        if "Z" in self.modality and demos.n_visual != self.n_visual_:
            raise InputError(demos.root or "demos",
                             f"visual features have {demos.n_visual} dimensions, the fit used {self.n_visual_}",
                             "extract features the same way as for the fit")
        start = time.perf_counter()
        space = self.space_.transform(demos)
        posterior = self.changepoints_.posterior(space, n_draws=int(self.n_draws), seed=self.random_state)
        cand = collect_candidates(posterior, space, self.min_gap)
        labels = (np.asarray(self.clusterer_.assign(cand.kin, cand.vis, draw=cand.draw, seed=self.random_state)).astype(str)
                  if len(cand) else np.zeros(0, dtype=str))
        stage = summarise(cand, labels, space, demos.weights(self.weights), self._stage_settings(),
                          survivors=self.survivors_)
        return SegmentationResult(
            model=self.model_name,
            settings={**self.settings(), "segmented_with_fit": True},
            seed=self.random_state,
            demo_ids=list(demos.ids),
            n_frames=[int(n) for n in demos.n_frames],
            transitions=stage.transitions,
            clusters=stage.clusters,
            p_transition={d: posterior.frame_p_transition(i, n) for i, (d, n) in enumerate(zip(demos.ids, demos.n_frames))},
            regimes={d: posterior.frame_regimes(i, n) for i, (d, n) in enumerate(zip(demos.ids, demos.n_frames))},
            n_draws=posterior.n_draws,
            diagnostics={"transitions": stage.diagnostics},
            timings={"total": time.perf_counter() - start},
        )

    # -- persistence -------------------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the fitted segmenter to ``path`` (parameters, fitted models and scaler; no training data) in the
        fit format of :mod:`tscdl_bayes.fitfile`."""
        state = {k: v for k, v in self.__dict__.items() if k not in ("posterior_", "stage_", "result_")}
        if "space_" in state:  # keep the modality and standardisation (for transform), not the training states
            state["space_"] = dataclasses.replace(state["space_"], states=[], ids=[])
        saved = object.__new__(type(self))
        saved.__dict__.update(state)
        return write_fit(path, saved)


def load_fitted(path: str | Path) -> Segmenter:
    """A segmenter saved by :meth:`Segmenter.save` (``OUT/fit.pkl`` of ``tscdl run``, or the folder OUT); a fit of
    an older version, or any other file, is an InputError that asks for a new ``tscdl run``."""
    return read_fit(path, Segmenter)


# -- the named models ------------------------------------------------------------------------------------------------
_POINT = MODEL_DEFAULTS["tscdl-point"]
_POINT_CP = {**PointDPGMM.param_defaults(), **_POINT.changepoint_params}
_POINT_TS = {**PointNestedClusterer.param_defaults(), **_POINT.clusterer_params}
_POINT_SEG = {**Segmenter.param_defaults(), **_POINT.segmenter_params}


class TSCDL(Segmenter):
    """The paper's TSC-DL as a point estimate (Algorithm 1 with scikit-learn DP-GMMs), flat parameters.

    Change points: DP-GMM over stacked windows (``window``, ``window_mode``, ``truncation``, ``alpha0``,
    ``covariance_type`` and the pruning priors ``dof_extra``, ``cov_prior_scale``). Transition states: nested DP-GMM
    (``alpha1`` outer, ``alpha2`` inner, ``order``), pruned at ``rho``. Jackknife: ``jackknife``, ``alpha4``.
    Defaults: the ``tscdl-point`` model of :mod:`tscdl_bayes.catalog` over PointDPGMM's and PointNestedClusterer's.
    """

    param_specs = {
        "window": Int(lo=1), "window_mode": Choice("centred", "forward"), "basis": Choice("difference", "raw"),
        "truncation": Int(lo=1), "alpha0": Float(gt=0), "covariance_type": Choice("full", "diag", "tied", "spherical"),
        "dof_extra": Float(gt=-1), "cov_prior_scale": Float(gt=0), "reg_covar": Float(ge=0), "alpha1": Float(gt=0),
        "alpha2": Float(gt=0), "ts_truncation": Int(lo=2), "order": Choice("kinematic-first", "visual-first"),
    }

    def __init__(
        self,
        *,
        modality: str = _POINT_SEG["modality"],
        window: int = _POINT_CP["window"],
        window_mode: str = _POINT_CP["window_mode"],
        basis: str = _POINT_CP["basis"],
        truncation: int = _POINT_CP["truncation"],
        alpha0: float = _POINT_CP["alpha"],
        covariance_type: str = _POINT_CP["covariance_type"],
        dof_extra: float = _POINT_CP["dof_extra"],
        cov_prior_scale: float = _POINT_CP["cov_prior_scale"],
        reg_covar: float = _POINT_CP["reg_covar"],
        alpha1: float = _POINT_TS["alpha1"],
        alpha2: float = _POINT_TS["alpha2"],
        ts_truncation: int = _POINT_TS["truncation1"],
        order: str = _POINT_TS["order"],
        rho: float = _POINT_SEG["rho"],
        pruning_level: str = _POINT_SEG["pruning_level"],
        weights: str = _POINT_SEG["weights"],
        min_gap: int = _POINT_SEG["min_gap"],
        jackknife: bool = _POINT_SEG["jackknife"],
        alpha4: float = _POINT_SEG["alpha4"],
        standardize: bool = _POINT_SEG["standardize"],
        random_state: int | None = _POINT_SEG["random_state"],
        progress: bool | None = _POINT_SEG["progress"],
    ):
        self.window, self.window_mode, self.truncation, self.alpha0 = window, window_mode, truncation, alpha0
        self.basis = basis
        self.covariance_type, self.dof_extra, self.cov_prior_scale = covariance_type, dof_extra, cov_prior_scale
        self.reg_covar = reg_covar
        self.alpha1, self.alpha2, self.ts_truncation, self.order = alpha1, alpha2, ts_truncation, order
        super().__init__(
            changepoints=PointDPGMM(**{
                **_POINT.changepoint_params, "window": window, "window_mode": window_mode, "basis": basis,
                "truncation": truncation, "alpha": alpha0, "covariance_type": covariance_type, "dof_extra": dof_extra,
                "cov_prior_scale": cov_prior_scale, "reg_covar": reg_covar,
            }),
            clusterer=PointNestedClusterer(**{
                **_POINT.clusterer_params, "order": order, "alpha1": alpha1, "alpha2": alpha2,
                "truncation1": ts_truncation, "truncation2": max(2, ts_truncation // 2),
            }),
            modality=modality, standardize=standardize, rho=rho, pruning_level=pruning_level, weights=weights,
            n_draws=_POINT_SEG["n_draws"], min_gap=min_gap, jackknife=jackknife, alpha4=alpha4,
            random_state=random_state, name="tscdl-point", progress=progress,
        )


class _NamedSegmenter(Segmenter):
    """A Segmenter whose every keyword defaults to the named model ``named_model`` of :mod:`tscdl_bayes.catalog`:
    ``changepoints`` / ``clusterer`` to that model's classes with its settings, the rest to its Segmenter settings
    (else the Segmenter's), ``name`` to the model's name. A subclass names the model; its ``__init__`` is made here,
    with the Segmenter's keywords and these defaults, so ``get_params`` and ``help()`` show them."""

    named_model: ClassVar[str]

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        named = MODEL_DEFAULTS[cls.named_model]
        defaults = {**Segmenter.param_defaults(), **named.segmenter_params, "name": cls.named_model,
                    "changepoints": None, "clusterer": None}
        base = inspect.signature(Segmenter.__init__)
        signature = base.replace(parameters=[p.replace(default=defaults[p.name]) if p.name in defaults else p
                                             for p in base.parameters.values()])

        def __init__(self, **keywords):
            bound = signature.bind(self, **keywords)  # a TypeError for a keyword the Segmenter does not take
            bound.apply_defaults()
            params = {k: v for k, v in bound.arguments.items() if k != "self"}
            if params["changepoints"] is None:
                params["changepoints"] = named.changepoint_class()(**named.changepoint_params)
            if params["clusterer"] is None:
                params["clusterer"] = named.clusterer_class()(**named.clusterer_params)
            Segmenter.__init__(self, **params)

        __init__.__signature__ = signature
        __init__.__qualname__ = f"{cls.__qualname__}.__init__"
        cls.__init__ = __init__


class BayesianTSC(_NamedSegmenter):
    """TSC with the Pyro DP mixture over stacked windows and the Pyro nested transition-state mixture (the
    ``bayes-dpgmm`` model); every keyword is a Segmenter's."""

    named_model = "bayes-dpgmm"


class ARHMMTSC(_NamedSegmenter):
    """TSC with the autoregressive HMM (a switching VAR(1) on the recorded states) as its change-point model (the
    ``arhmm`` model); every keyword is a Segmenter's."""

    named_model = "arhmm"


class SLDSTSC(_NamedSegmenter):
    """TSC with the latent-state switching linear dynamical system as its change-point model (the ``slds`` model);
    every keyword is a Segmenter's."""

    named_model = "slds"
