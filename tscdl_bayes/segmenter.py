"""Segmenters: one pipeline, interchangeable change-point models (Algorithm 1 end to end).

``Segmenter`` composes the stages — states (:mod:`states`), a change-point model (:mod:`changepoints`), the shared
transition-state stage (:mod:`transitions.stage`) and optionally the jackknife (:mod:`transitions.jackknife`). It
keeps the scikit-learn / ruptures estimator contract: explicit keyword parameters (one ``get_params``,
:class:`tscdl_bayes.params.Parameterised`), ``fit(demos)`` returns ``self`` with the :class:`SegmentationResult` on
``result_``, ``fit_predict(demos)`` returns the result, and ``predict(new_demos)`` segments demonstrations the fit
has not seen, without refitting (``tscdl segment``). ``TSCDL`` is the paper's point estimate with flat parameters;
``BayesianTSC``, ``ARHMMTSC`` and ``SLDSTSC`` put the Pyro models in the change-point slot, with the defaults of
the ``bayes-dpgmm``, ``arhmm`` and ``slds`` presets. Presets build segmenters; segmenters never read presets.
"""

from __future__ import annotations

import copy
import dataclasses
import pickle
import time
from pathlib import Path
from typing import Any

import numpy as np

from tscdl_bayes.changepoints.base import ChangepointModel
from tscdl_bayes.data.demo import DemoSet, Demonstration
from tscdl_bayes.errors import InputError
from tscdl_bayes.params import Anything, Bool, Choice, Float, Int, Optional, Parameterised, Str
from tscdl_bayes.result import PosteriorDraws, SegmentationResult
from tscdl_bayes.states import build_states
from tscdl_bayes.transitions.candidates import collect_candidates
from tscdl_bayes.transitions.clustering import PointNestedClusterer, TransitionClusterer
from tscdl_bayes.transitions.jackknife import attach_windows, data_key, jackknife_windows, run_jackknife
from tscdl_bayes.transitions.stage import StageSettings, summarise, transition_stage

__all__ = ["Segmenter", "TSCDL", "BayesianTSC", "ARHMMTSC", "SLDSTSC", "load_fitted", "posterior_draws"]

FIT_FILE = "fit.pkl"


def _with_seed(component: Any, seed: int | None, progress: bool | None = None) -> Any:
    """A fresh copy of ``component`` whose ``random_state`` is the segmenter's seed (when it has one), showing
    progress bars when the segmenter asks for them."""
    comp = component.clone() if hasattr(component, "clone") else copy.deepcopy(component)
    if hasattr(comp, "random_state"):
        comp.random_state = seed
    if progress is not None and hasattr(comp, "progress"):
        comp.progress = progress
    return comp


def posterior_draws(fitted: dict[str, Any], n_draws: int, seed: int = 0) -> PosteriorDraws:
    """The joint draws of a fit as plain arrays (the result carries them; ``posterior.nc`` is written from them):
    S draws of both mixtures' globals, each cluster's survival and coverage in each draw, and each reported
    transition's frame in the draws that have it."""
    S = int(n_draws)
    variables: dict[str, tuple[np.ndarray, tuple[str, ...]]] = {}
    cp, ts, stage, space = fitted["changepoints"], fitted["clusterer"], fitted["stage"], fitted["space"]
    if hasattr(cp, "global_draws"):
        variables.update(cp.global_draws(S, seed))
    if hasattr(ts, "global_draws"):
        for name, (arr, dims) in ts.global_draws(S, seed).items():
            variables[f"ts_{name}"] = (arr, tuple(f"ts_{d}" for d in dims))
    pr = stage.pruning
    variables["cluster_survives"] = (pr.survives.astype(np.int8), ("cluster",))
    variables["cluster_coverage"] = (pr.coverage.astype(float), ("cluster",))
    times = np.full((S, len(stage.transitions)), np.nan)
    for j, (draws, t) in enumerate(stage.event_draws):
        times[draws, j] = t + 1.0
    variables["transition_time"] = (times, ("transition_id",))
    variables["transition_exists"] = (np.isfinite(times).astype(np.int8), ("transition_id",))
    coords = {
        "cluster": list(pr.clusters),
        "transition_id": [f"{t.demo}:{t.cluster}@{t.frame + 1}" for t in stage.transitions],
        "transition_demo": ("transition_id", [t.demo for t in stage.transitions]),
    }
    return PosteriorDraws(
        variables=variables,
        coords=coords,
        states=np.vstack(space.states),
        state_columns=list(space.columns),
        state_demo=np.concatenate([[d] * len(s) for d, s in zip(space.ids, space.states)]),
        state_frame=np.concatenate([np.arange(1, len(s) + 1) for s in space.states]),
    )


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
            saved = _FitUnpickler(fh).load()
    except _StaleFit as exc:
        raise InputError(path, f"was saved by an older tscdl-bayes ({exc})", "refit it with 'tscdl run'") from None
    except Exception as exc:  # corrupt or foreign file
        raise InputError(path, f"cannot read the saved fit ({type(exc).__name__})", "rerun 'tscdl run'") from None
    if not isinstance(saved, dict) or saved.get("format") != 1:
        raise InputError(path, "is not a tscdl fit file", "pass the --out folder of a finished 'tscdl run'")
    state = saved["state"]
    name = saved["class"]
    if type(state.get("changepoints_")).__name__ == "ARHMM":  # an AR-HMM fit saved when it was called "slds"
        name = "ARHMMTSC" if name == "SLDSTSC" else name
        if state.get("name") == "slds":
            state["name"] = "arhmm"
    cls = {c.__name__: c for c in (Segmenter, TSCDL, BayesianTSC, ARHMMTSC, SLDSTSC)}.get(name, Segmenter)
    obj = cls.__new__(cls)
    obj.__dict__.update(state)
    return obj


class _StaleFit(Exception):
    """A saved fit refers to a class this version no longer has."""


class _FitUnpickler(pickle.Unpickler):
    """Reads fit.pkl files of this and earlier versions.

    Before the latent-state SLDS existed, the autoregressive HMM was shipped as ``slds``: its fits refer to
    ``tscdl_bayes.changepoints.slds.SLDS`` (and ``slds_init``). Those names now load as the AR-HMM they are; the
    new SLDS lives in ``tscdl_bayes.changepoints.slds.model``, so the old module path is unambiguous.
    """

    _MOVED = {"tscdl_bayes.changepoints.slds": "tscdl_bayes.changepoints.arhmm",
              "tscdl_bayes.changepoints.slds_init": "tscdl_bayes.changepoints.arhmm.init",
              "tscdl_bayes.changepoints.arhmm_init": "tscdl_bayes.changepoints.arhmm.init"}
    _RENAMED = {("tscdl_bayes.changepoints.arhmm", "SLDS"): "ARHMM"}

    def find_class(self, module: str, name: str):
        module = self._MOVED.get(module, module)
        name = self._RENAMED.get((module, name), name)
        try:
            return super().find_class(module, name)
        except (ImportError, AttributeError) as exc:
            if module.startswith("tscdl_bayes"):
                raise _StaleFit(f"no {module}.{name}") from None
            raise exc


class TSCDL(Segmenter):
    """The paper's TSC-DL as a point estimate (Algorithm 1 with scikit-learn DP-GMMs), flat parameters.

    Change points: DP-GMM over stacked windows (``window``, ``window_mode``, ``truncation``, ``alpha0``,
    ``covariance_type`` and the pruning priors ``dof_extra``, ``cov_prior_scale``). Transition states: nested DP-GMM
    (``alpha1`` outer, ``alpha2`` inner, ``order``), pruned at ``rho``. Jackknife: ``jackknife``, ``alpha4``.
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


class BayesianTSC(Segmenter):
    """TSC with the Pyro DP mixture over stacked windows and the Pyro nested transition-state mixture: the
    ``bayes-dpgmm`` preset (tests/test_config.py keeps the two equal). ``changepoints`` / ``clusterer`` default to
    the preset's ``BayesDPGMM`` / ``BayesNestedClusterer``; every other keyword is a Segmenter's."""

    def __init__(
        self,
        *,
        changepoints: ChangepointModel | None = None,
        clusterer: TransitionClusterer | None = None,
        modality: str = "K",
        standardize: bool = True,
        rho: float = 0.5,
        pruning_level: str = "inner",
        weights: str = "auto",
        n_draws: int = 200,
        interval: float = 0.9,
        min_p: float = 0.05,
        event_method: str = "kmeans",
        min_gap: int = 3,
        fit_draws: int = 25,
        jackknife: bool = False,
        jackknife_method: str = "dpgmm",
        alpha4: float = 1.0,
        random_state: int | None = 0,
        name: str | None = "bayes-dpgmm",
        progress: bool | None = None,
    ):
        from tscdl_bayes.changepoints.dpgmm import BayesDPGMM
        from tscdl_bayes.transitions.bayes_clustering import BayesNestedClusterer

        super().__init__(
            changepoints=changepoints if changepoints is not None else BayesDPGMM(
                window=3, window_mode="centred", basis="difference", truncation=10, alpha=1.0, covariance="lowrank",
                rank=1, guide="normal", restarts=3),
            clusterer=clusterer if clusterer is not None else BayesNestedClusterer(
                order="kinematic-first", alpha1=1.0, alpha2=1.0, num_steps=600),
            modality=modality, standardize=standardize, rho=rho, pruning_level=pruning_level, weights=weights,
            n_draws=n_draws, interval=interval, min_p=min_p, event_method=event_method, min_gap=min_gap,
            fit_draws=fit_draws, jackknife=jackknife, jackknife_method=jackknife_method,
            alpha4=alpha4, random_state=random_state, name=name, progress=progress,
        )


class ARHMMTSC(Segmenter):
    """TSC with the autoregressive HMM (a switching VAR(1) on the recorded states) as its change-point model: the
    ``arhmm`` preset (tests/test_config.py keeps the two equal). ``changepoints`` / ``clusterer`` default to the
    preset's ``ARHMM`` /
    ``PointNestedClusterer``; every other keyword is a Segmenter's."""

    def __init__(
        self,
        *,
        changepoints: ChangepointModel | None = None,
        clusterer: TransitionClusterer | None = None,
        modality: str = "K",
        standardize: bool = True,
        rho: float = 0.5,
        pruning_level: str = "inner",
        weights: str = "auto",
        n_draws: int = 200,
        interval: float = 0.9,
        min_p: float = 0.05,
        event_method: str = "kmeans",
        min_gap: int = 3,
        fit_draws: int = 25,
        jackknife: bool = False,
        jackknife_method: str = "dpgmm",
        alpha4: float = 1.0,
        random_state: int | None = 0,
        name: str | None = "arhmm",
        progress: bool | None = None,
    ):
        from tscdl_bayes.changepoints.arhmm import ARHMM

        super().__init__(
            changepoints=changepoints if changepoints is not None else ARHMM(
                n_regimes=10, noise="diag", gamma=2.0, alpha=5.0, kappa=50.0, a_scale=0.05, num_steps=1000,
                restarts=6, init_start="mixed"),
            clusterer=clusterer if clusterer is not None else PointNestedClusterer(),
            modality=modality, standardize=standardize, rho=rho, pruning_level=pruning_level, weights=weights,
            n_draws=n_draws, interval=interval, min_p=min_p, event_method=event_method, min_gap=min_gap,
            fit_draws=fit_draws, jackknife=jackknife, jackknife_method=jackknife_method,
            alpha4=alpha4, random_state=random_state, name=name, progress=progress,
        )


class SLDSTSC(Segmenter):
    """TSC with the latent-state switching linear dynamical system as its change-point model: the ``slds`` preset
    (tests/test_config.py keeps the two equal). ``changepoints`` / ``clusterer`` default to the preset's ``SLDS`` /
    ``PointNestedClusterer``; every other keyword is a Segmenter's."""

    def __init__(
        self,
        *,
        changepoints: ChangepointModel | None = None,
        clusterer: TransitionClusterer | None = None,
        modality: str = "K",
        standardize: bool = True,
        rho: float = 0.5,
        pruning_level: str = "inner",
        weights: str = "auto",
        n_draws: int = 200,
        interval: float = 0.9,
        min_p: float = 0.05,
        event_method: str = "kmeans",
        min_gap: int = 3,
        fit_draws: int = 25,
        jackknife: bool = False,
        jackknife_method: str = "dpgmm",
        alpha4: float = 1.0,
        random_state: int | None = 0,
        name: str | None = "slds",
        progress: bool | None = None,
    ):
        from tscdl_bayes.changepoints.slds.model import SLDS

        super().__init__(
            changepoints=changepoints if changepoints is not None else SLDS(
                n_regimes=10, noise="diag", obs_noise_scale=0.1, filter="imm", gamma=2.0, alpha=5.0, kappa=50.0,
                a_scale=0.01, num_steps=1000, restarts=3, init_start="mixed", rest=1.0),
            clusterer=clusterer if clusterer is not None else PointNestedClusterer(),
            modality=modality, standardize=standardize, rho=rho, pruning_level=pruning_level, weights=weights,
            n_draws=n_draws, interval=interval, min_p=min_p, event_method=event_method, min_gap=min_gap,
            fit_draws=fit_draws, jackknife=jackknife, jackknife_method=jackknife_method,
            alpha4=alpha4, random_state=random_state, name=name, progress=progress,
        )
