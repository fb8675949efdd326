"""tscdl-bayes: TSC-DL (Murali, Garg, Krishnan et al., ICRA 2016) as a point estimate and as Bayesian models in Pyro.

Data flows one way: demonstrations -> states -> change-point model -> transition-state stage -> result -> outputs.

Public API (imported lazily so that ``import tscdl_bayes`` and the CLI start fast)::

    load_demos, Demonstration, DemoSet       where data enters (tscdl_bayes.data)
    synthesize, write_demo_folder            the paper's synthetic task and the demo-folder writer
    SegmentationResult                       the one result type every segmenter returns
    TSCDL, BayesianTSC, ARHMMTSC, SLDSTSC    the segmenters (point estimate, Pyro DP mixture, Pyro AR-HMM and SLDS)
    load_model                               a preset from models/*.toml, by name or path
    fit_default                              the default model (tscdl run without --model), chosen from the data
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_LAZY = {
    "Demonstration": "tscdl_bayes.data.demo",
    "DemoSet": "tscdl_bayes.data.demo",
    "load_demos": "tscdl_bayes.data.load",
    "write_demo_folder": "tscdl_bayes.data.folder",
    "synthesize": "tscdl_bayes.data.synthetic",
    "SegmentationResult": "tscdl_bayes.result",
    "TSCDL": "tscdl_bayes.segmenter",
    "BayesianTSC": "tscdl_bayes.segmenter",
    "ARHMMTSC": "tscdl_bayes.segmenter",
    "SLDSTSC": "tscdl_bayes.segmenter",
    "Segmenter": "tscdl_bayes.segmenter",
    "load_model": "tscdl_bayes.config",
    "fit_default": "tscdl_bayes.choice",
    "InputError": "tscdl_bayes.errors",
}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'tscdl_bayes' has no attribute {name!r}")
