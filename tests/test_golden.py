"""Golden outputs: each shipped preset's transitions on the built-in task (3 demos, seed 0) match the stored ones.

A refactor must change no result. When a change alters results on purpose, regenerate the stored outputs in the
same commit, and say why in its message::

    make golden        # = TSCDL_REGEN_GOLDEN=1 python -m pytest tests/test_golden.py -q

Compared: the demos and clusters of every row exactly, the reported frame exactly, and p_exists and the interval
(t_mean, t_lo, t_hi) within 0.02. One exception for the frame: a posterior that really is split between two
adjacent frames, where one draw decides which of the two is reported, and SVI's floating-point sums, which differ
in the last bits between machines and thread counts, may tip it (on 2026-12-21 a fresh machine moved
``bayes-dpgmm``'s demo01 transition from 9 to 10, mean 9.503 against the stored 9.497). See :func:`_split`. Every
stored ``bayes-dpgmm`` row is such a posterior by construction: with the centred window of 3, a draw's transition
time is its change point c or c + 1 in equal shares (the straddle, ``transitions/stage.py``), so a change point the
draws agree on gives the interval [c, c + 1] and a mean of c + 0.5. A wider posterior's frame must match.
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


def _split(got_frame: np.ndarray, want: pd.DataFrame) -> np.ndarray:
    """Rows whose frame may differ from the stored one: the stored posterior is split between two adjacent frames,
    i.e. its interval is at most one frame wide (``t_hi - t_lo <= 1``), its mean lies within 0.1 of the midpoint of
    the two frames, and the new and stored frames are those two frames. A wide posterior (an activity model's
    12-frame interval, say) has a well-defined reported frame however close its mean is to a midpoint."""
    stored = want["frame"].to_numpy(int)
    lo, hi = np.minimum(got_frame, stored), np.maximum(got_frame, stored)
    t_mean, t_lo, t_hi = (want[c].to_numpy(float) for c in ("t_mean", "t_lo", "t_hi"))
    return ((hi - lo == 1) & (t_hi - t_lo <= 1) & (lo >= t_lo) & (hi <= t_hi)
            & (np.abs(t_mean - (lo + 0.5)) <= 0.1))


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
        moved &= ~_split(got["frame"].to_numpy(int), want)
    assert not moved.any(), f"frames differ: {got[moved].to_dict('records')} against {want[moved].to_dict('records')}"
    for col in ("p_exists", "t_mean", "t_lo", "t_hi"):
        if col in want:
            np.testing.assert_allclose(got[col].to_numpy(float), want[col].to_numpy(float), atol=0.02, rtol=0,
                                       err_msg=col)


def test_every_preset_has_stored_outputs():
    presets = sorted(p.stem for p in (Path(__file__).resolve().parents[1] / "models").glob("*.toml"))
    missing = sorted(set(presets) - set(MODELS))
    assert not missing, f"run 'make golden' to store the outputs of {missing}"


def test_only_a_posterior_split_between_two_adjacent_frames_may_move():
    want = pd.DataFrame({"frame": [9, 24, 9], "t_mean": [9.497, 23.48, 9.62], "t_lo": [9, 17, 9],
                         "t_hi": [10, 29, 10]})
    # a one-frame interval with its mean at the midpoint: either frame; a 12-frame interval: no move allowed
    assert _split(np.array([10, 23, 9]), want).tolist() == [True, False, False]
    # 8 lies outside the stored [9, 10]; 9.62 is more than 0.1 from the midpoint
    assert _split(np.array([8, 25, 10]), want).tolist() == [False, False, False]
