"""Segmenters: one pipeline, interchangeable change-point models (Algorithm 1 end to end).

``Segmenter`` composes the stages — states (:mod:`states`), a change-point model (:mod:`changepoints`), the shared
transition-state stage (:mod:`transitions.stage`) and optionally the jackknife (:mod:`transitions.jackknife`) — and
returns a :class:`SegmentationResult`. ``TSCDL`` is the paper's point estimate with scikit-learn-style flat
parameters; ``BayesianTSC`` and ``SLDSTSC`` put the Pyro models in the change-point slot. ``segment`` applies a
fitted segmenter to new demonstrations without refitting (``tscdl segment``).
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import pickle
import time
from pathlib import Path
from typing import Any

import numpy as np

from tscdl_bayes.changepoints.base import ChangepointModel
from tscdl_bayes.data.demo import DemoSet, Demonstration
from tscdl_bayes.errors import InputError
from tscdl_bayes.result import SegmentationResult
from tscdl_bayes.states import build_states
from tscdl_bayes.transitions.candidates import collect_candidates
from tscdl_bayes.transitions.clustering import PointNestedClusterer, TransitionClusterer
from tscdl_bayes.transitions.jackknife import attach_windows, data_key, jackknife_windows, run_jackknife
from tscdl_bayes.transitions.stage import StageSettings, summarise, transition_stage

__all__ = ["Segmenter", "TSCDL", "BayesianTSC", "SLDSTSC", "load_fitted"]

FIT_FILE = "fit.pkl"


def _params_of(obj: Any) -> dict[str, Any]:
    if hasattr(obj, "get_params"):
        try:
            return {k: _params_of(v) if hasattr(v, "get_params") else v for k, v in obj.get_params().items()}
        except TypeError:
            pass
    sig = inspect.signature(type(obj).__init__)
    return {p: getattr(obj, p) for p in sig.parameters if p != "self" and hasattr(obj, p)}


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


class Segmenter:
    """TSC with any change-point model and transition clusterer (explicit keywords, as scikit-learn).

    Parameters
    ----------
    changepoints : ChangepointModel
        The change-point stage (``PointDPGMM``, ``BayesDPGMM``, ``SLDS``).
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
    event_method : how draws' times are grouped into events ("kmeans" or "dpgmm")
    min_gap : change points of one draw closer than this many frames are one transition (the last of them);
        0 keeps the paper's raw rule (see transitions/candidates.py)
    fit_draws : the transition-state mixture is fitted on the candidates of this many evenly spaced draws (0: all)
    jackknife : also run the leave-one-out jackknife (Section IV-B)
    jackknife_method, alpha4 : temporal clustering of the jackknife's transitions (paper: DP-GMM, alpha4)
    random_state : one seed for every stage
    name : model name in reports (default: the change-point model's)
    progress : show progress bars (None: only on a terminal)
    """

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
    def get_params(self) -> dict[str, Any]:
        sig = inspect.signature(type(self).__init__)
        if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
            sig = inspect.signature(Segmenter.__init__)
        return {p: getattr(self, p) for p in sig.parameters if p != "self"}

    def settings(self) -> dict[str, Any]:
        """Every setting, components included, as plain data (what summary.json records)."""
        out = {}
        for k, v in self.get_params().items():
            out[k] = {"class": type(v).__name__, **_params_of(v)} if hasattr(v, "__dict__") and not isinstance(
                v, (str, int, float, bool)) else v
        return out

    @property
    def model_name(self) -> str:
        return self.name or getattr(self.changepoints, "name", type(self.changepoints).__name__)

    def _stage_settings(self) -> StageSettings:
        return StageSettings(
            rho=self.rho, level=self.pruning_level, interval=self.interval, min_p=self.min_p,
            event_method=self.event_method, min_gap=self.min_gap,
            fit_draws=self.fit_draws,
        )

    def _validate(self) -> None:
        if not 0 < self.interval < 1:
            raise InputError("interval", f"credible mass {self.interval} must be in (0, 1)", "use e.g. 0.9")
        if int(self.n_draws) < 1:
            raise InputError("n_draws", f"n_draws = {self.n_draws} must be at least 1")
        if int(self.fit_draws) < 0:
            raise InputError("fit_draws", f"fit_draws = {self.fit_draws} must be 0 (all draws) or more",
                             "use e.g. 25")

    # -- fitting ------------------------------------------------------------------------------------------------------
    def _fit_core(self, demos: DemoSet) -> tuple[SegmentationResult, dict[str, Any]]:
        t0 = time.perf_counter()
        space = build_states(demos, self.modality, standardize=self.standardize)
        weights = demos.weights(self.weights)
        t1 = time.perf_counter()
        cp = _with_seed(self.changepoints, self.random_state, self.progress)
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

    def fit(self, demos, *, checkpoint_dir: str | Path | None = None) -> SegmentationResult:
        """Segment ``demos`` (a DemoSet or a list of Demonstrations); returns the SegmentationResult.

        With ``jackknife=True`` the leave-one-out runs are saved under ``checkpoint_dir`` as they finish.
        """
        self._validate()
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
        if self.jackknife:
            if len(demos) < 3:
                raise InputError(demos.root or "demos", f"the jackknife needs at least 3 demos, got {len(demos)}",
                                 "add demos or run without --jackknife")
            t = time.perf_counter()
            # progress bars change nothing that a leave-one-out run computes, so they are not part of the key
            key = data_key(demos, {k: v for k, v in self.settings().items() if k != "progress"})
            runs = run_jackknife(demos, lambda ds: self._fit_core(ds)[0], checkpoint_dir=checkpoint_dir, key=key,
                                 progress=self.progress)
            windows = jackknife_windows(demos, runs, method=self.jackknife_method, alpha4=self.alpha4,
                                        seed=self.random_state or 0)
            attach_windows(result.transitions, windows)
            result.jackknife = windows
            result.timings["jackknife"] = time.perf_counter() - t
        result.timings["total"] = time.perf_counter() - start
        self.result_ = result
        return result

    # -- new demonstrations ------------------------------------------------------------------------------------------
    def segment(self, demos) -> SegmentationResult:
        """Apply the fitted model to demonstrations that were not in the fit (no refitting).

        Regimes and transition probabilities come from the fitted change-point model; transition states are
        assigned to the fitted clusters and kept when that cluster survived pruning in the fit.
        """
        if not hasattr(self, "changepoints_"):
            raise RuntimeError("segment() needs a fitted segmenter; call fit() first")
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
        """Pickle the fitted segmenter (parameters, fitted models and scaler; no training data)."""
        from tscdl_bayes.fileio import atomic_file

        state = {k: v for k, v in self.__dict__.items() if k not in ("posterior_", "stage_", "result_")}
        if "space_" in state:  # keep the modality and standardisation (for transform), not the training states
            state["space_"] = dataclasses.replace(state["space_"], states=[], ids=[])
        with atomic_file(path, "wb") as fh:
            pickle.dump({"format": 1, "class": type(self).__name__, "state": state}, fh)
        return Path(path)


def load_fitted(path: str | Path) -> Segmenter:
    """Load a segmenter saved by :meth:`Segmenter.save` (``OUT/fit.pkl`` of ``tscdl run``)."""
    path = Path(path)
    if path.is_dir():
        path = path / FIT_FILE
    if not path.exists():
        raise InputError(path, "no saved fit here", "pass the --out folder of a finished 'tscdl run'")
    try:
        with open(path, "rb") as fh:
            saved = pickle.load(fh)
    except Exception as exc:  # corrupt or foreign file
        raise InputError(path, f"cannot read the saved fit ({type(exc).__name__})", "rerun 'tscdl run'") from None
    if not isinstance(saved, dict) or saved.get("format") != 1:
        raise InputError(path, "is not a tscdl fit file", "pass the --out folder of a finished 'tscdl run'")
    cls = {c.__name__: c for c in (Segmenter, TSCDL, BayesianTSC, SLDSTSC)}.get(saved["class"], Segmenter)
    obj = cls.__new__(cls)
    obj.__dict__.update(saved["state"])
    return obj


class TSCDL(Segmenter):
    """The paper's TSC-DL as a point estimate (Algorithm 1 with scikit-learn DP-GMMs), flat parameters.

    Change points: DP-GMM over stacked windows (``window``, ``window_mode``, ``truncation``, ``alpha0``,
    ``covariance_type`` and the pruning priors ``dof_extra``, ``cov_prior_scale``). Transition states: nested DP-GMM
    (``alpha1`` outer, ``alpha2`` inner, ``order``), pruned at ``rho``. Jackknife: ``jackknife``, ``alpha4``.
    """

    def __init__(
        self,
        *,
        modality: str = "K",
        window: int = 3,
        window_mode: str = "centred",
        basis: str = "difference",
        truncation: int = 10,
        alpha0: float = 1.0,
        covariance_type: str = "full",
        dof_extra: float = 0.0,
        cov_prior_scale: float = 0.1,
        reg_covar: float = 1e-4,
        alpha1: float = 1.0,
        alpha2: float = 1.0,
        ts_truncation: int = 10,
        order: str = "kinematic-first",
        rho: float = 0.5,
        pruning_level: str = "inner",
        weights: str = "auto",
        min_gap: int = 3,
        jackknife: bool = False,
        alpha4: float = 1.0,
        standardize: bool = True,
        random_state: int | None = 0,
        progress: bool | None = None,
    ):
        from tscdl_bayes.changepoints.point import PointDPGMM

        self.window, self.window_mode, self.truncation, self.alpha0 = window, window_mode, truncation, alpha0
        self.basis = basis
        self.covariance_type, self.dof_extra, self.cov_prior_scale = covariance_type, dof_extra, cov_prior_scale
        self.reg_covar = reg_covar
        self.alpha1, self.alpha2, self.ts_truncation, self.order = alpha1, alpha2, ts_truncation, order
        super().__init__(
            changepoints=PointDPGMM(
                window=window, window_mode=window_mode, basis=basis, truncation=truncation, alpha=alpha0,
                covariance_type=covariance_type, dof_extra=dof_extra, cov_prior_scale=cov_prior_scale,
                reg_covar=reg_covar,
            ),
            clusterer=PointNestedClusterer(
                order=order, alpha1=alpha1, alpha2=alpha2, truncation1=ts_truncation,
                truncation2=max(2, ts_truncation // 2),
            ),
            modality=modality, standardize=standardize, rho=rho, pruning_level=pruning_level, weights=weights,
            n_draws=1, min_gap=min_gap, jackknife=jackknife, alpha4=alpha4, random_state=random_state,
            name="tscdl-point",
            progress=progress,
        )


class _PresetSegmenter(Segmenter):
    """A Segmenter whose defaults are those of a preset in models/ (so Python and the CLI agree)."""

    preset: str = ""

    def __init__(self, **params):
        from tscdl_bayes.config import load_model

        defaults = load_model(self.preset).build().get_params()
        unknown = set(params) - set(defaults)
        if unknown:
            raise TypeError(f"{type(self).__name__} got unexpected parameters {sorted(unknown)}")
        super().__init__(**{**defaults, **params})


class BayesianTSC(_PresetSegmenter):
    """TSC with the Pyro DP mixture over stacked windows and the Pyro nested transition-state mixture
    (the ``bayes-dpgmm`` preset's settings; any Segmenter keyword overrides them)."""

    preset = "bayes-dpgmm"


class SLDSTSC(_PresetSegmenter):
    """TSC with the explicit switching linear dynamical system as its change-point model (the ``slds`` preset's
    settings; any Segmenter keyword overrides them)."""

    preset = "slds"
