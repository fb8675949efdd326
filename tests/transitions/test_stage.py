"""The transition stage fits its mixture on a subsample of draws and still assigns every candidate."""

from __future__ import annotations

import numpy as np
import pytest

from tscdl_bayes.errors import InputError
from tscdl_bayes.segmenter import BayesianTSC
from tscdl_bayes.transitions.candidates import Candidates
from tscdl_bayes.transitions.stage import _fit_rows


def _cand(n_draws: int, per_draw: int = 3) -> Candidates:
    draw = np.repeat(np.arange(n_draws), per_draw)
    m = len(draw)
    return Candidates(draw=draw, demo=np.zeros(m, int), frame=np.tile(np.arange(per_draw), n_draws),
                      kin=np.zeros((m, 2)), vis=np.zeros((m, 0)), weight=np.full(m, 1.0 / n_draws),
                      rel_time=np.zeros(m), n_draws=n_draws)


def test_fit_rows_keep_evenly_spaced_draws_and_their_weight():
    cand = _cand(100)
    rows, n_fit = _fit_rows(cand, 25)
    kept = np.unique(cand.draw[rows])
    assert n_fit == len(kept) == 25 and kept[0] == 0 and kept[-1] == 99
    assert len(rows) == 25 * 3  # every candidate of a kept draw
    # reweighted by S / n_fit, the fitted set weighs as much as the whole pool (one demonstration set)
    assert cand.weight[rows].sum() * cand.n_draws / n_fit == pytest.approx(cand.weight.sum())


@pytest.mark.parametrize("n_draws, fit_draws", [(10, 25), (25, 25), (100, 0)])
def test_fit_rows_keep_everything_when_there_are_few_draws_or_fit_draws_is_zero(n_draws, fit_draws):
    cand = _cand(n_draws)
    rows, n_fit = _fit_rows(cand, fit_draws)
    assert len(rows) == len(cand) and n_fit == n_draws


def test_draws_without_candidates_still_count_in_the_weight():
    full, keep = _cand(100), np.repeat(np.arange(100) % 2 == 0, 3)  # odd draws found no change point
    cand = Candidates(draw=full.draw[keep], demo=full.demo[keep], frame=full.frame[keep], kin=full.kin[keep],
                      vis=full.vis[keep], weight=full.weight[keep], rel_time=full.rel_time[keep], n_draws=100)
    rows, n_fit = _fit_rows(cand, 0)
    assert n_fit == 100  # weights stay 1/S: the draws without candidates are evidence too


def test_negative_fit_draws_is_an_error():
    with pytest.raises(InputError, match="fit_draws"):
        BayesianTSC(fit_draws=-1).check_params()
