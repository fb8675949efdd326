"""Property test: each Bayesian model, fitted on small awkward inputs, gives finite outputs or a clear error.

Awkward: constant columns, near-duplicate rows, a demo exactly as long as the window, huge and tiny scales.
Tiny fits (few SVI steps, one restart, few draws) keep it fast; what is checked is robustness, not accuracy.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from tscdl_bayes.changepoints.dpgmm import BayesDPGMM
from tscdl_bayes.changepoints.slds import SLDS
from tscdl_bayes.data.demo import Demonstration, DemoSet
from tscdl_bayes.errors import InputError
from tscdl_bayes.report.outputs import frames_table, transitions_table
from tscdl_bayes.segmenter import BayesianTSC, SLDSTSC
from tscdl_bayes.transitions.bayes_clustering import BayesNestedClusterer

WINDOW = 3


def _bayes_dpgmm():
    return BayesianTSC(
        changepoints=BayesDPGMM(num_steps=15, min_steps=5, restarts=1, jit=False, subsample_size=None),
        clusterer=BayesNestedClusterer(num_steps=15, min_steps=5, restarts=1, jit=False), n_draws=4, fit_draws=0,
        progress=False)


def _slds():
    return SLDSTSC(changepoints=SLDS(n_regimes=3, num_steps=15, min_steps=5, restarts=1, init_em_iters=1),
                   n_draws=4, progress=False)


def _arhmm():
    from tscdl_bayes.changepoints.arhmm import ARHMM
    from tscdl_bayes.segmenter import ARHMMTSC

    return ARHMMTSC(changepoints=ARHMM(n_regimes=3, num_steps=15, min_steps=5, restarts=1, init_em_iters=1),
                    n_draws=4, progress=False)


def _activity():
    from tscdl_bayes.changepoints.activity.segments import ContextSegments
    from tscdl_bayes.segmenter import Segmenter

    return Segmenter(changepoints=ContextSegments(), n_draws=4, rho=0.0, min_gap=3, progress=False)


MODELS = {"bayes-dpgmm": _bayes_dpgmm, "slds": _slds, "arhmm": _arhmm, "activity": _activity}


@st.composite
def demo_sets(draw):
    n_demos = draw(st.integers(3, 4))
    dim = draw(st.integers(1, 3))
    scale = draw(st.sampled_from([1e-8, 1.0, 1e8]))
    constant = draw(st.booleans())  # one column that never changes
    duplicates = draw(st.booleans())  # every row repeated with a 1e-9 perturbation
    seed = draw(st.integers(0, 2**16))
    rng = np.random.default_rng(seed)
    demos = []
    for i in range(n_demos):
        T = WINDOW if i == 0 else draw(st.integers(WINDOW, 14))  # the first demo is exactly one window long
        x = np.cumsum(rng.normal(size=(T, dim)), axis=0) * scale
        if duplicates:
            x = np.repeat(x, 2, axis=0)[:max(T, WINDOW)]
            x = x + 1e-9 * scale * rng.normal(size=x.shape)
        if constant:
            x[:, 0] = 3.0 * scale
        demos.append(Demonstration(id=f"d{i}", kinematics=x, columns=tuple(f"c{j}" for j in range(dim))))
    return DemoSet(demos)


def _finite(value, where):
    arr = np.asarray(value, dtype=float)
    assert np.all(np.isfinite(arr)), f"{where}: {arr}"


@pytest.mark.parametrize("model", list(MODELS))
@settings(max_examples=6, deadline=None, derandomize=True, database=None, phases=[Phase.explicit, Phase.generate],
          suppress_health_check=[HealthCheck.too_slow])
@given(demos=demo_sets())
def test_small_awkward_inputs_give_finite_outputs_or_a_clear_error(model, demos):
    seg = MODELS[model]()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = seg.fit(demos).result_
    except InputError as exc:  # a clear, one-line error naming the problem is an acceptable outcome
        assert "\n" not in str(exc) and str(exc)
        return
    tr = transitions_table(result)
    for col in ("frame", "p_exists", "t_mean", "t_lo", "t_hi"):
        _finite(tr[col], col)
    assert ((tr["p_exists"] >= 0) & (tr["p_exists"] <= 1)).all()
    assert (tr["t_lo"] <= tr["t_hi"]).all()
    for d, n in zip(result.demo_ids, result.n_frames):
        regime, p = result.regimes[d], result.p_transition[d]
        said = np.r_[(regime[:-1] >= 0) & (regime[1:] >= 0), False]  # NaN = "the model says nothing" (the edges)
        _finite(p[said], f"{d}: p_transition")
        assert np.all((p[said] >= 0) & (p[said] <= 1)) and np.all(np.isnan(p[~said]))
    assert len(frames_table(result)) == sum(result.n_frames)
    for c in result.clusters:
        _finite([c.coverage, c.coverage_lo, c.coverage_hi, c.p_survives, c.members], f"cluster {c.id}")
    for name, (arr, _) in result.draws.variables.items():
        if name != "transition_time":  # NaN there means "this draw has no such transition", by design
            _finite(arr, name)
    assert all(math.isfinite(v) for v in result.timings.values())
