"""Change-point models: one module per model, one contract (:class:`RegimePosterior`).

- ``point``  the paper's DP-GMM over stacked windows, by scikit-learn (the point estimate)
- ``dpgmm``  the same mixture as a Pyro model fitted by SVI, with enumerated assignments
- ``slds``   an explicit switching linear dynamical system (sticky HDP-HMM prior), exact regime marginals
"""

from tscdl_bayes.changepoints import slds_specs as _slds_specs  # noqa: F401 (registers SLDS's param specs)
from tscdl_bayes.changepoints.base import ChangepointModel, RegimePosterior

__all__ = ["ChangepointModel", "RegimePosterior"]
