"""An autoregressive HMM (a switching VAR(1) on the recorded states) behind the change-point contract.

- ``model.py``     the sticky HDP-HMM prior and the mean-field guide (class ``ARHMM``)
- ``fit.py``       where the fit starts, SVI with restarts, NUTS (a mixin of ``ARHMM``)
- ``export.py``    draws and means of the globals, the ArviZ export's arrays, the regime posterior (a mixin)
- ``emission.py``  one step's emission law and the padded steps (shared with the latent-state SLDS)
- ``posterior.py`` the regime posterior as a pure function of draws of the globals and the steps
- ``init.py``      k-means + least squares + sticky hard EM + evidence merges: where the fit starts
- ``substates.py`` the two-level chain (``substates=M``): M sub-dynamics a regime, expanded into one K·M chain
"""

from tscdl_bayes.changepoints.arhmm.emission import Steps, _safe_log, first_step_logits, slds_emission
from tscdl_bayes.changepoints.arhmm.model import ARHMM
from tscdl_bayes.changepoints.arhmm.posterior import ARPosterior, regime_posterior

__all__ = ["ARHMM", "Steps", "slds_emission", "first_step_logits", "ARPosterior", "regime_posterior"]
