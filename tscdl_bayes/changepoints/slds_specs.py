"""What each keyword of the switching linear dynamical system (``changepoints/slds.py``, class ``SLDS``) accepts.

Kept beside the model rather than in it while ``slds.py`` is being reworked; registered by class name
(:func:`tscdl_bayes.params.register_specs`) when :mod:`tscdl_bayes.changepoints` is imported, so the preset
checks in ``config`` and ``SLDS.check_params`` see them. Move them into the class as ``param_specs`` when convenient.
"""

from tscdl_bayes.params import Bool, Choice, Float, Int, Optional, register_specs

SLDS_SPECS = {
    "n_regimes": Int(lo=2), "noise": Choice("diag", "lowrank"), "noise_rank": Int(lo=1), "gamma": Float(gt=0),
    "alpha": Float(gt=0), "kappa": Float(ge=0), "a_scale": Float(gt=0), "b_scale": Float(gt=0),
    "noise_scale": Float(gt=0), "noise_spread": Float(gt=0), "noise_floor": Float(ge=0), "factor_scale": Float(gt=0),
    "inference": Choice("svi", "nuts"), "num_steps": Int(lo=1), "lr": Float(gt=0), "lr_final": Float(gt=0),
    "min_steps": Int(lo=0), "rtol": Float(ge=0), "restarts": Int(lo=1), "init_dwell": Float(gt=0),
    "init_em_iters": Int(lo=0), "init_merge": Bool(), "nuts_samples": Int(lo=1), "nuts_warmup": Int(lo=0),
    "nuts_max_tree_depth": Int(lo=1), "dtype": Choice("float32", "float64"), "progress": Optional(Bool()),
    "random_state": Optional(Int(lo=0)),
}

register_specs("tscdl_bayes.changepoints.slds:SLDS", SLDS_SPECS)
