"""The activity models: a regime is a sustained activity, seen through context statistics over about one repetition
period rather than through single steps (real recordings repeat fast motions within one step).

- ``context``       the context statistics, the dominant period and the context width, and ``ContextStatistics``,
                    what the three models share (standardised statistics, frame placement of each change)
- ``segments``      ``ContextSegments``: exact change points per demo, each demo its own number of segments (the
                    ``activity`` preset)
- ``shared_steps``  ``SharedSteps``: the same, with one number of segments for all demos (``activity-steps``)
- ``hsmm``          ``ActivityHSMM``: regimes shared by all demos in a minimum-duration semi-Markov chain
                    (``activity-hsmm``); ``hsmm_gibbs`` its blocked Gibbs sampler

The classes are exported here too: fits of ``ActivityHSMM`` saved when it lived in ``changepoints/activity.py``
name this path.
"""

from tscdl_bayes.changepoints.activity.hsmm import ActivityHSMM
from tscdl_bayes.changepoints.activity.segments import ContextSegments
from tscdl_bayes.changepoints.activity.shared_steps import SharedSteps

__all__ = ["ActivityHSMM", "ContextSegments", "SharedSteps"]
