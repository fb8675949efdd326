"""Change-point models: one module per model, one contract (:class:`RegimePosterior`).

- ``point``  the paper's DP-GMM over stacked windows, by scikit-learn (the point estimate)
- ``dpgmm``  the same mixture as a Pyro model fitted by SVI, with enumerated assignments
- ``arhmm``  an autoregressive HMM: switching linear dynamics on the recorded states (sticky HDP-HMM prior), exact
             regime marginals
- ``slds``   a switching linear dynamical system: a latent state seen through sensor noise, moment-matched (GPB2)
             regime marginals
- ``activity``  sustained activities on real recordings, over context statistics: exact per-demo change points
             (``segments``; ``shared_steps`` with one number of steps for all demos), or regimes shared by all demos in
             a minimum-duration semi-Markov chain (``hsmm``)
"""

from tscdl_bayes.changepoints.base import ChangepointModel, RegimePosterior

__all__ = ["ChangepointModel", "RegimePosterior"]
