"""The switching linear dynamical system: ``model.py`` (the Pyro model and its change-point class), ``inference.py``
(pure torch switching Kalman filters: GPB2, IMM, the GPB2 regime chain) and ``kalman.py`` (the Kalman steps of one
Gaussian, and the exact Kalman filter of one regime path).

The class lives in :mod:`tscdl_bayes.changepoints.slds.model` (its pickles name that module), so the old path
``tscdl_bayes.changepoints.slds.SLDS`` of AR-HMM fits saved before its rename (2026-12-16) stays unambiguous (see
``segmenter.load_fitted``).
"""

from tscdl_bayes.changepoints.slds.model import SLDS

__all__ = ["SLDS"]
