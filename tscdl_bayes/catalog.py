"""The named parts of a segmenter and the defaults of the named models, defined once.

``CHANGEPOINT_MODELS`` and ``CLUSTERERS`` map the names a preset uses (``[changepoints] model = "arhmm"``) to their
classes. ``MODEL_DEFAULTS`` says what each named model is: which change-point model and transition clusterer it
uses, and the settings in which it departs from those classes' own defaults and from the Segmenter's. The classes
``TSCDL``, ``BayesianTSC``, ``ARHMMTSC`` and ``SLDSTSC`` (:mod:`tscdl_bayes.segmenter`) take their defaults from
here, and so does the preset of the same name (:mod:`tscdl_bayes.config`), whose file overrides them.

Pure data: this module imports nothing of the package, so the segmenters and the presets can both read it.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping

__all__ = ["CHANGEPOINT_MODELS", "CLUSTERERS", "MODEL_DEFAULTS", "ModelDefaults", "load_class"]

#: [changepoints] model = ... -> class
CHANGEPOINT_MODELS = {
    "point": "tscdl_bayes.changepoints.point:PointDPGMM",
    "dpgmm": "tscdl_bayes.changepoints.dpgmm:BayesDPGMM",
    "arhmm": "tscdl_bayes.changepoints.arhmm:ARHMM",
    "slds": "tscdl_bayes.changepoints.slds.model:SLDS",
    "segments": "tscdl_bayes.changepoints.activity.segments:ContextSegments",
    "activity-steps": "tscdl_bayes.changepoints.activity.shared_steps:SharedSteps",
    "activity-hsmm": "tscdl_bayes.changepoints.activity.hsmm:ActivityHSMM",
}
#: [transitions] clusterer = ... -> class
CLUSTERERS = {
    "point": "tscdl_bayes.transitions.clustering:PointNestedClusterer",
    "bayes": "tscdl_bayes.transitions.bayes_clustering:BayesNestedClusterer",
}


def load_class(spec: str) -> type:
    """The class named by ``"package.module:Class"`` (imported on first use: the Pyro models pull in torch)."""
    module, name = spec.split(":")
    return getattr(importlib.import_module(module), name)


def _frozen(d: Mapping[str, Any] | None = None) -> Mapping[str, Any]:
    return MappingProxyType(dict(d or {}))


@dataclass(frozen=True)
class ModelDefaults:
    """One named model: its parts and where its settings differ from theirs.

    ``changepoints`` / ``clusterer`` are keys of ``CHANGEPOINT_MODELS`` / ``CLUSTERERS``; ``changepoint_params`` and
    ``clusterer_params`` are keywords of those classes, ``segmenter_params`` keywords of the Segmenter; anything
    not named keeps its class's default."""

    changepoints: str
    clusterer: str = "point"
    changepoint_params: Mapping[str, Any] = field(default_factory=_frozen)
    clusterer_params: Mapping[str, Any] = field(default_factory=_frozen)
    segmenter_params: Mapping[str, Any] = field(default_factory=_frozen)

    def changepoint_class(self) -> type:
        return load_class(CHANGEPOINT_MODELS[self.changepoints])

    def clusterer_class(self) -> type:
        return load_class(CLUSTERERS[self.clusterer])


#: the Bayesian models' posterior settings: 200 joint draws; change points of one draw closer than 3 frames are one
#: transition (a one-frame dwell is a regime of its own for a switching model)
_POSTERIOR = {"n_draws": 200, "min_gap": 3}

#: name -> the named model (each is also a preset, models/<name>.toml, and a class of tscdl_bayes.segmenter)
MODEL_DEFAULTS: Mapping[str, ModelDefaults] = MappingProxyType({
    # the paper's TSC-DL (Algorithm 1): scikit-learn DP-GMMs; change points closer than the window are one
    "tscdl-point": ModelDefaults("point", "point", segmenter_params=_frozen({"min_gap": 3})),
    # the same mixtures in Pyro; the nested mixture's learning rate decays over 600 steps
    "bayes-dpgmm": ModelDefaults("dpgmm", "bayes", clusterer_params=_frozen({"num_steps": 600}),
                                 segmenter_params=_frozen(_POSTERIOR)),
    # the AR-HMM: the best ELBO of six restarts that cycle k-means and temporal starts
    "arhmm": ModelDefaults("arhmm", "point", changepoint_params=_frozen({"restarts": 6, "init_start": "mixed"}),
                           segmenter_params=_frozen(_POSTERIOR)),
    # the latent-state SLDS: dynamics near the identity, a pause regime, the AR-HMM's starts
    "slds": ModelDefaults("slds", "point",
                          changepoint_params=_frozen({"a_scale": 0.01, "init_start": "mixed", "rest": 1.0}),
                          segmenter_params=_frozen(_POSTERIOR)),
})
