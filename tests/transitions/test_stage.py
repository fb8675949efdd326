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


def _one_event(n_draws: int, frame: int, straddle: tuple[int, ...]):
    from tscdl_bayes.data.synthetic import synthesize
    from tscdl_bayes.states import build_states
    from tscdl_bayes.transitions.stage import StageSettings, summarise

    demos = synthesize(1, seed=0).demos
    space = build_states(demos, "K")
    cand = Candidates(draw=np.arange(n_draws), demo=np.zeros(n_draws, int), frame=np.full(n_draws, frame),
                      kin=np.zeros((n_draws, space.dim)), vis=np.zeros((n_draws, 0)),
                      weight=np.full(n_draws, 1.0 / n_draws), rel_time=np.zeros(n_draws), n_draws=n_draws,
                      straddle=straddle)
    labels = np.full(n_draws, "K1")
    return summarise(cand, labels, space, demos.weights("auto"), StageSettings(interval=0.9))


def test_straddle_offsets_are_balanced_over_the_draws_and_seeded():
    from tscdl_bayes.transitions.stage import straddle_offsets

    u = straddle_offsets((0, 1), np.arange(200), 200, (0, 0))
    assert np.bincount(u.astype(int)).tolist() == [100, 100]
    assert np.array_equal(u, straddle_offsets((0, 1), np.arange(200), 200, (0, 0)))
    assert not np.array_equal(u, straddle_offsets((0, 1), np.arange(200), 200, (0, 1)))  # events vary independently
    assert np.all(straddle_offsets((0,), np.arange(5), 5, (0, 0)) == 0)


def test_a_window_change_point_is_a_change_at_either_straddled_frame():
    """Every draw puts the change point at row 20 of a centred window of 3: the change is at frame 20 or 21 with
    no preference, so the 90% interval is [20, 21], the mean 20.5, and the export's times are those frames."""
    out = _one_event(200, 20, (0, 1))
    (t,) = out.transitions
    assert (t.t_lo, t.t_hi) == (20.0, 21.0) and t.t_mean == pytest.approx(20.5) and t.frame in (20, 21)
    draws, times = out.event_draws[0]
    assert sorted(set(times.tolist())) == [20.0, 21.0] and len(draws) == 200


def test_a_single_step_model_has_zero_width_when_every_draw_agrees():
    """No fixed padding: with straddle (0,) and every draw on frame 20, the interval is [20, 20] (width 0)."""
    (t,) = _one_event(50, 20, (0,)).transitions
    assert (t.t_lo, t.t_hi, t.frame) == (20.0, 20.0, 20)
