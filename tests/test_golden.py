"""Golden outputs: each shipped preset's transitions on the built-in task (3 demos, seed 0) match the stored ones.

A refactor must change no result. When a change alters results on purpose, regenerate the stored outputs in the
same commit, and say why in its message::

    make golden        # = TSCDL_REGEN_GOLDEN=1 python -m pytest tests/test_golden.py -q

Clusters must match exactly, and frames too, except where the stored posterior is split about evenly between two
neighbouring frames (its mean within 0.1 of their midpoint): there one draw decides the reported frame, and SVI's
floating-point sums differ in the last bits between machines and thread counts (on 2026-12-21 a fresh machine moved
``bayes-dpgmm``'s demo01 transition from 9 to 10, mean 9.497 against 9.503, every other figure within 0.01). p_exists
and the interval bounds within a small tolerance.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tscdl_bayes.config import load_model
from tscdl_bayes.data.synthetic import synthesize
from tscdl_bayes.report.outputs import transitions_table

GOLDEN = Path(__file__).resolve().parent / "golden"
MODELS = sorted(p.stem for p in GOLDEN.glob("*.csv")) or ["tscdl-point", "bayes-dpgmm", "slds"]
REGENERATE = os.environ.get("TSCDL_REGEN_GOLDEN") == "1"


def _transitions(model: str) -> pd.DataFrame:
    task = synthesize(3, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = load_model(model).build(random_state=0, progress=False).fit_predict(task.demos)
    return transitions_table(result)


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_transitions_match_the_stored_outputs(model):
    got = _transitions(model)
    path = GOLDEN / f"{model}.csv"
    if REGENERATE:
        got.to_csv(path, index=False, float_format="%.6g")
        pytest.skip(f"regenerated {path.name}")
    assert path.exists(), f"no stored outputs for {model}; run 'make golden' and commit tests/golden/{model}.csv"
    want = pd.read_csv(path)
    assert list(got.columns) == list(want.columns)
    assert got[["demo", "cluster"]].astype(str).values.tolist() == want[["demo", "cluster"]].astype(str).values.tolist()
    moved = got["frame"].to_numpy(int) != want["frame"].to_numpy(int)
    if "t_mean" in want:
        lo, hi = np.minimum(got["frame"], want["frame"]), np.maximum(got["frame"], want["frame"])
        split = (hi - lo == 1) & (np.abs(want["t_mean"] - (lo + 0.5)) <= 0.1)
        moved &= ~split.to_numpy(bool)
    assert not moved.any(), f"frames differ: {got[moved].to_dict('records')} against {want[moved].to_dict('records')}"
    for col in ("p_exists", "t_mean", "t_lo", "t_hi"):
        if col in want:
            np.testing.assert_allclose(got[col].to_numpy(float), want[col].to_numpy(float), atol=0.02, rtol=0,
                                       err_msg=col)


def test_every_preset_has_stored_outputs():
    presets = sorted(p.stem for p in (Path(__file__).resolve().parents[1] / "models").glob("*.toml"))
    missing = sorted(set(presets) - set(MODELS))
    assert not missing, f"run 'make golden' to store the outputs of {missing}"
